"""N-body trajectory files: the on-disk format, its validation, and conversion to core ``Trajectories``.

Format (one ``.npz`` per split, written atomically; bring your own trajectories in the same layout):

=========  ===============  =======================================================================
field      shape / dtype    meaning
=========  ===============  =======================================================================
pos        [S, T, N, 3] f   positions (G = 1 units); padding objects and frames are 0
vel        [S, T, N, 3] f   velocities
mass       [S, N] f         masses; 0 marks a padding object
n_bodies   [S] int          real objects per trajectory (they come first)
length     [S] int          valid frames per trajectory (1 <= length <= T)
dt         [] f             time between frames (paper: 0.1)
case       [S] str          system type, e.g. ``planetary-3`` (informational)
=========  ===============  =======================================================================
"""
from __future__ import annotations

import os

import numpy as np
import torch

from ...core.data import Trajectories
from ...io import DataFileError, atomic_path, check_arrays, read_npz

FIELDS = ("pos", "vel", "mass", "n_bodies", "length", "dt", "case")


def save_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    validate(arrays, str(path))
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, **arrays)


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Reads and validates an N-body file; raises ``DataFileError`` naming the file and field."""
    arrays = read_npz(path)
    validate(arrays, str(path))
    return arrays


def validate(a: dict[str, np.ndarray], where: str) -> None:
    check_arrays(a, where, "an N-body file", FIELDS, {}, ())
    pos = a["pos"]
    if pos.ndim != 4 or pos.shape[-1] != 3:
        raise DataFileError(f"{where}: field 'pos' must be [S, T, N, 3], got shape {pos.shape}")
    S, T, N, _ = pos.shape
    expect = {"vel": (S, T, N, 3), "mass": (S, N), "n_bodies": (S,), "length": (S,), "dt": (), "case": (S,)}
    check_arrays(a, where, "an N-body file", FIELDS, expect, ("pos", "vel", "mass", "dt"))
    for f in ("n_bodies", "length"):
        if not np.issubdtype(a[f].dtype, np.integer):
            raise DataFileError(f"{where}: field {f!r} must be integers, got {a[f].dtype}")
    nb, ln = a["n_bodies"], a["length"]
    if (nb < 1).any() or (nb > N).any():
        raise DataFileError(f"{where}: field 'n_bodies' must lie in [1, {N}]")
    if (ln < 1).any() or (ln > T).any():
        raise DataFileError(f"{where}: field 'length' must lie in [1, {T}]")
    real = np.arange(N)[None, :] < nb[:, None]
    if (a["mass"][real] <= 0).any():
        raise DataFileError(f"{where}: field 'mass' must be > 0 for the first n_bodies objects")
    if not float(a["dt"]) > 0:
        raise DataFileError(f"{where}: field 'dt' must be > 0, got {float(a['dt'])}")


def to_trajectories(a: dict[str, np.ndarray], dtype: torch.dtype = torch.float32) -> Trajectories:
    """Core view: q = positions, qd = velocities; ctx holds ``mass`` and ``movable`` ([S, N])."""
    N = a["pos"].shape[2]
    valid = torch.arange(N)[None, :] < torch.as_tensor(a["n_bodies"])[:, None]
    mass = torch.as_tensor(a["mass"], dtype=dtype)
    return Trajectories(
        q=torch.as_tensor(a["pos"], dtype=dtype), qd=torch.as_tensor(a["vel"], dtype=dtype),
        length=torch.as_tensor(a["length"], dtype=torch.long), valid=valid, dt=float(a["dt"]),
        ctx={"mass": torch.where(valid, mass, torch.ones_like(mass)), "movable": valid.to(dtype)},
    )


def load_trajectories(path: str | os.PathLike, dtype: torch.dtype = torch.float32) -> Trajectories:
    return to_trajectories(load_npz(path), dtype)
