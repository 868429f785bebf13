"""Training-time augmentations, registered by the domains that know which symmetries their physics has.

The trainer knows no physics: ``TrainConfig.augment`` names a registered ``fn(batch, gen) -> batch`` and
``fit`` applies it to every training batch (never to validation), with a generator seeded by (seed, epoch,
step) so that a resumed run draws the same transforms.
"""
from __future__ import annotations

from typing import Callable

import torch

from .data import Trajectories

Augment = Callable[[Trajectories, torch.Generator], Trajectories]
_AUGMENTS: dict[str, Augment] = {}


def register_augment(name: str) -> Callable[[Augment], Augment]:
    def deco(fn: Augment) -> Augment:
        if name in _AUGMENTS:
            raise ValueError(f"augmentation {name!r} registered twice")
        _AUGMENTS[name] = fn
        return fn

    return deco


def get_augment(name: str) -> Augment:
    from .registry import load_registered

    load_registered()
    if name not in _AUGMENTS:
        raise KeyError(f"train.augment={name!r} is not a registered augmentation; known: {sorted(_AUGMENTS)}")
    return _AUGMENTS[name]


def random_rotations(n: int, dims: int, gen: torch.Generator) -> torch.Tensor:
    """``[n, dims, dims]`` rotations drawn uniformly (Haar) from SO(dims): QR of a Gaussian, signs fixed."""
    a = torch.randn(n, dims, dims, generator=gen, dtype=torch.float64)
    qm, r = torch.linalg.qr(a)
    qm = qm * torch.sign(torch.diagonal(r, dim1=-2, dim2=-1))[:, None, :]
    flip = torch.linalg.det(qm) < 0  # reflect one axis to land in SO(dims)
    qm[flip, :, 0] = -qm[flip, :, 0]
    return qm.float()
