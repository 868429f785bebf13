"""Real plays of I-PHYRE's ``support`` game written as train / within split files, for training tests."""
import numpy as np

from nff_vision.domains.iphyre.data import save, stack
from nff_vision.domains.iphyre.simulate import play


def support_splits(d, seed: int, n_train: int, n_within: int):
    """``d`` with ``train.npz`` (``n_train`` plays) and ``within.npz`` (``n_within``) of ``support``, both blocks
    removed at random times in [0.2, 3.0] s (seeded)."""
    rng = np.random.default_rng(seed)
    eps = [play("support", np.round(rng.uniform(0.2, 3.0, 2), 1)) for _ in range(n_train + n_within)]
    save(d / "train.npz", stack(eps[:n_train]))
    save(d / "within.npz", stack(eps[n_train:]))
    return d
