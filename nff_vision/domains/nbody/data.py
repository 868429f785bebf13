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
format     [] int           ``FORMAT`` (written since format 1 was named; a file without it is format 1)
=========  ===============  =======================================================================

``import_plain`` (``nff nbody import``) converts a plain ``.npz`` of positions into this format; see
``data/README.md`` and ``data/schema/nbody_trajectories.json``.
"""
from __future__ import annotations

import math
import os

import numpy as np
import torch

from ...core.data import Trajectories
from ...io import DataFileError, atomic_path, check_arrays, read_npz

FIELDS = ("pos", "vel", "mass", "n_bodies", "length", "dt", "case")
FORMAT = 1


def save_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    arrays = {**arrays, "format": np.int64(FORMAT)}
    validate(arrays, str(path))
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, **arrays)


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Reads and validates an N-body file; raises ``DataFileError`` naming the file and field."""
    arrays = read_npz(path)
    validate(arrays, str(path))
    return arrays


def validate(a: dict[str, np.ndarray], where: str) -> None:
    if "format" in a and int(a["format"]) != FORMAT:
        raise DataFileError(f"{where}: field 'format' is {int(a['format'])}; this version reads format {FORMAT}")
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


def import_plain(a: dict[str, np.ndarray], where: str) -> dict[str, np.ndarray]:
    """This format's arrays from a plain one: ``pos`` ``[T, N, D]`` or ``[S, T, N, D]`` (D = 2 or 3; a 2-D
    system lies in z = 0) and ``dt`` are required; ``vel`` (same shape; default: central differences of
    ``pos``, one-sided at the ends), ``mass`` ``[N]`` or ``[S, N]`` (default 1), ``n_bodies``, ``length``
    ``[S]`` (default: all) and ``case`` ``[S]`` (default ``"imported"``) are optional. ``DataFileError`` names
    ``where`` and the field."""
    for f in ("pos", "dt"):
        if f not in a:
            raise DataFileError(f"{where}: missing field {f!r}; a plain file needs 'pos' [T, N, D] or "
                                "[S, T, N, D] and 'dt' (seconds between frames)")
    pos = np.asarray(a["pos"], np.float64)
    pos = pos[None] if pos.ndim == 3 else pos
    if pos.ndim != 4 or pos.shape[-1] not in (2, 3) or pos.shape[1] < 2:
        raise DataFileError(f"{where}: field 'pos' must be [T, N, D] or [S, T, N, D] with D = 2 or 3 and T >= 2, "
                            f"got shape {np.shape(a['pos'])}")
    S, T, N, D = pos.shape
    dt = float(a["dt"]) if np.size(a["dt"]) == 1 else math.nan
    if not dt > 0:
        raise DataFileError(f"{where}: field 'dt' must be one number > 0, got {a['dt']!r}")
    if "vel" in a:
        vel = np.asarray(a["vel"], np.float64)
        if vel.shape != np.shape(a["pos"]):
            raise DataFileError(f"{where}: field 'vel' must have the shape of 'pos' {np.shape(a['pos'])}, "
                                f"got {vel.shape}")
        vel = vel.reshape(pos.shape)
    else:
        vel = np.gradient(pos, dt, axis=1)
    mass = np.asarray(a["mass"], np.float64) if "mass" in a else np.ones(N)
    if mass.shape not in ((N,), (S, N)):
        raise DataFileError(f"{where}: field 'mass' must be [N] or [S, N] with N = {N}, got {mass.shape}")
    pad = [(0, 0)] * 3 + [(0, 3 - D)]
    out = {"pos": np.pad(pos, pad), "vel": np.pad(vel, pad), "mass": np.broadcast_to(mass, (S, N)).copy(),
           "n_bodies": np.asarray(a.get("n_bodies", np.full(S, N))).reshape(-1),
           "length": np.asarray(a.get("length", np.full(S, T))).reshape(-1),
           "dt": np.array(dt), "case": np.asarray(a.get("case", np.full(S, "imported"))).astype(str).reshape(-1)}
    validate(out, where)
    return out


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
