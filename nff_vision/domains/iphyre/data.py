"""I-PHYRE trajectory files: the on-disk format, its validation, and the core ``Trajectories`` view.

One ``.npz`` per split, written atomically (``io.write_npz``); objects are padded to 12 and frames to 150.

============  =================  ==================================================================
field         shape / dtype      meaning
============  =================  ==================================================================
pos           [S, T, N, 2] f     object centres, px (y down, canvas 600 × 600)
angle         [S, T, N] f        orientation, rad (bar: segment direction; ball: body rotation)
vel           [S, T, N, 2] f     linear velocity, px/s
omega         [S, T, N] f        angular velocity, rad/s
half_length   [S, N] f           half the segment length of a bar, px (0: ball)
radius        [S, N] f           px (bars: 10)
ball          [S, N] bool        the object is a ball
eliminable    [S, N] bool        a grey block the player may remove
dynamic       [S, N] bool        moves under physics (static otherwise)
elim_time     [S, N] f           when the object was removed, s (inf: never)
bond          [S, N, N] int8     1 pin joint, 2 damped spring between two objects (symmetric)
bond_rest     [S, N, N] f        px: a joint's distance, a spring's rest length, from pymunk (symmetric)
n_objects     [S] int            real objects (they come first)
length        [S] int            recorded frames (ends when something leaves the canvas, see simulate)
success       [S] bool           every red ball left through the bottom within 15 s (the game's label)
actions       [S, 6] f           elimination time per eliminable block in object order (0: never)
game          [S] str            game name
dt            [] f               time between frames (0.1 s)
============  =================  ==================================================================
"""
from __future__ import annotations

import os

import dataclasses

import numpy as np
import torch

from ...core.augment import register_augment
from ...core.data import Trajectories
from ...io import DataFileError, check_arrays, read_npz, write_npz
from . import games as G
from .simulate import Episode

FIELDS = ("pos", "angle", "vel", "omega", "half_length", "radius", "ball", "eliminable", "dynamic", "elim_time",
          "bond", "bond_rest", "n_objects", "length", "success", "actions", "game", "dt")
ANGLE_SCALE = 0.1  # the model's angle coordinate is 0.1 θ (rad), so a bar's rotation weighs like its motion


def stack(episodes: list[Episode], n_max: int = G.MAX_OBJECTS, frames: int = 150) -> dict[str, np.ndarray]:
    """Pads and stacks recorded episodes into the arrays of one split file."""
    S = len(episodes)
    a = {"pos": np.zeros((S, frames, n_max, 2), np.float32), "angle": np.zeros((S, frames, n_max), np.float32),
         "vel": np.zeros((S, frames, n_max, 2), np.float32), "omega": np.zeros((S, frames, n_max), np.float32),
         "half_length": np.zeros((S, n_max), np.float32), "radius": np.zeros((S, n_max), np.float32),
         "ball": np.zeros((S, n_max), bool), "eliminable": np.zeros((S, n_max), bool),
         "dynamic": np.zeros((S, n_max), bool), "elim_time": np.full((S, n_max), np.inf, np.float32),
         "bond": np.zeros((S, n_max, n_max), np.int8), "bond_rest": np.zeros((S, n_max, n_max), np.float32),
         "n_objects": np.zeros(S, np.int64),
         "length": np.zeros(S, np.int64), "success": np.zeros(S, bool),
         "actions": np.zeros((S, G.MAX_ELIMINABLE), np.float32), "game": np.array([e.game for e in episodes]),
         "dt": np.float32(1.0 / G.FPS_OUT)}
    for i, e in enumerate(episodes):
        n, L = e.n_objects, e.length
        for k in ("pos", "angle", "vel", "omega"):
            a[k][i, :L, :n] = getattr(e, k)[:L]
        for k in ("half_length", "radius", "ball", "eliminable", "dynamic", "elim_time"):
            a[k][i, :n] = getattr(e, k)
        a["bond"][i, :n, :n] = e.bond
        a["bond_rest"][i, :n, :n] = e.bond_rest
        a["n_objects"][i], a["length"][i], a["success"][i] = n, L, e.success
        a["actions"][i, :len(e.actions)] = e.actions
    return a


def save(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> str:
    validate(arrays, str(path))
    return write_npz(path, arrays)


def load(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Reads and validates a split file; ``DataFileError`` names the file and the field."""
    arrays = read_npz(path)
    validate(arrays, str(path))
    return arrays


def validate(a: dict[str, np.ndarray], where: str) -> None:
    check_arrays(a, where, "an I-PHYRE file", FIELDS, {}, ())
    if a["pos"].ndim != 4 or a["pos"].shape[-1] != 2:
        raise DataFileError(f"{where}: field 'pos' must be [S, T, N, 2], got shape {a['pos'].shape}")
    S, T, N, _ = a["pos"].shape
    shapes = {"angle": (S, T, N), "vel": (S, T, N, 2), "omega": (S, T, N), "half_length": (S, N), "radius": (S, N),
              "ball": (S, N), "eliminable": (S, N), "dynamic": (S, N), "elim_time": (S, N), "bond": (S, N, N),
              "bond_rest": (S, N, N), "n_objects": (S,), "length": (S,), "success": (S,),
              "actions": (S, G.MAX_ELIMINABLE), "game": (S,), "dt": ()}
    check_arrays(a, where, "an I-PHYRE file", FIELDS, shapes,
                 ("pos", "angle", "vel", "omega", "half_length", "radius", "actions", "dt", "bond_rest"))
    if np.isnan(a["elim_time"]).any():
        raise DataFileError(f"{where}: field 'elim_time' contains NaN (use inf for never)")
    if ((a["n_objects"] < 1) | (a["n_objects"] > N)).any():
        raise DataFileError(f"{where}: field 'n_objects' must lie in [1, {N}]")
    if ((a["length"] < 2) | (a["length"] > T)).any():
        raise DataFileError(f"{where}: field 'length' must lie in [2, {T}]")
    for k in ("bond", "bond_rest"):
        if not np.array_equal(a[k], a[k].transpose(0, 2, 1)):
            raise DataFileError(f"{where}: field {k!r} must be symmetric")
    if ((a["bond"] > 0) & ~(a["bond_rest"] > 0)).any():
        raise DataFileError(f"{where}: field 'bond_rest' must be > 0 wherever 'bond' is set")
    if not float(a["dt"]) > 0:
        raise DataFileError(f"{where}: field 'dt' must be > 0")


def to_trajectories(a: dict[str, np.ndarray], dtype: torch.dtype = torch.float32) -> Trajectories:
    """Core view: ``q = (x, y, 0.1 θ)`` in canvas units (px / 600), ``qd`` their rates.

    ``ctx`` (per trajectory): ``half_length``, ``radius`` (canvas units), ``ball``, ``dynamic``,
    ``elim_time`` [S, N]; ``bond`` and ``bond_length`` (``bond_rest`` in canvas units) [S, N, N]; ``movable``
    [S, N]; ``t0`` [S], the time of frame 0 (segments shift it, so eliminations stay at their absolute times);
    ``traj_id`` [S].
    """
    S, T, N, _ = a["pos"].shape
    valid = torch.arange(N)[None, :] < torch.as_tensor(a["n_objects"])[:, None]
    t = lambda x: torch.as_tensor(np.asarray(x), dtype=dtype)  # noqa: E731
    q = torch.cat([t(a["pos"]) / G.CANVAS, t(a["angle"])[..., None] * ANGLE_SCALE], -1)
    qd = torch.cat([t(a["vel"]) / G.CANVAS, t(a["omega"])[..., None] * ANGLE_SCALE], -1)
    dynamic = torch.as_tensor(a["dynamic"]) & valid
    ctx = {"half_length": t(a["half_length"]) / G.CANVAS, "radius": t(a["radius"]) / G.CANVAS,
           "ball": t(a["ball"]), "dynamic": dynamic.to(dtype), "movable": dynamic.to(dtype),
           "elim_time": t(np.where(valid.numpy(), a["elim_time"], -np.inf)),  # padding: never present
           "bond": torch.as_tensor(a["bond"]).long(), "t0": torch.zeros(S, dtype=dtype),
           "bond_length": t(a["bond_rest"]) / G.CANVAS,
           "traj_id": torch.arange(S)}
    return Trajectories(q, qd, torch.as_tensor(a["length"]).long(), valid, float(a["dt"]), ctx)


def load_trajectories(path: str | os.PathLike, dtype: torch.dtype = torch.float32) -> Trajectories:
    return to_trajectories(load(path), dtype)


MIRROR = torch.tensor([-1.0, 1.0, -1.0])  # (x, y, θ) -> (1 - x, y, -θ); rates (-vx, vy, -ω)


@register_augment("mirror")
def mirror_segments(batch: Trajectories, gen: torch.Generator) -> Trajectories:
    """Half of the segments (drawn at random) mirrored about the canvas's vertical centre line.

    Gravity points down and pymunk's contacts, springs and joints have no handedness, so the mirrored play is
    one the simulator would produce from the mirrored layout (checked against pymunk in the tests; a bar's
    angle θ and θ + π are the same capsule). Not in the paper.
    """
    return mirror(batch, torch.rand(len(batch), generator=gen) < 0.5)


def mirror(traj: Trajectories, flip: torch.Tensor) -> Trajectories:
    """``traj`` with the trajectories where ``flip`` ``[S]`` is True mirrored: x -> 1 - x, θ -> -θ."""
    sign = torch.where(flip[:, None], MIRROR, torch.ones(3)).to(traj.q)[:, None, None, :]  # [S, 1, 1, 3]
    q = traj.q * sign
    frames = torch.arange(q.shape[1], device=q.device)[None, :] < traj.length[:, None].to(q.device)  # [S, T]
    real = flip[:, None, None].to(q.device) & frames[:, :, None] & traj.valid[:, None, :]  # padding stays 0
    q[..., 0] += real.to(q.dtype)  # -x -> 1 - x: the canvas is 1 wide in canvas units
    return dataclasses.replace(traj, q=q, qd=traj.qd * sign)
