"""PHYRE rollouts as core ``Trajectories`` plus a bank of canonical object masks.

Coordinates (per object, scene units: 1 = 256 px, time in seconds):

- ``q = (x, y, ρ·θ)``: centre of mass, and the angle times the object's extent ρ (largest distance of its
  pixels from the centre of mass), so that every coordinate is a length and one MSE weighs a rotation
  by how far it moves the object's pixels;
- ``qd = (vx, vy, ρ·ω)``.

Each object's shape enters through its *canonical mask*: its pixels at frame 0 relative to its centre of
mass, on a 512 × 512 canvas centred there. Scene objects are the same in every rollout of a task and the
red ball depends only on its radius, so a ``MaskBank`` holds each distinct mask once and trajectories refer
to it by ``ctx['obj_id']``.
"""
from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
import torch

from ...core.data import Trajectories
from ...vision.encoder import SparseMasks
from . import contact
from .dataset import PhyreDataset, Shard
from .mask_video import disc_radius, mask_key
from .masks import ObjectShapes, object_colors, rasterize

if TYPE_CHECKING:
    from .bridge import CandidateScene

SCENE = 256.0  # px per scene unit
CANVAS = 512
MIN_EXTENT = 1.0 / SCENE  # the smallest extent ρ: one pixel
STATIC_COLORS = (4, 6)  # purple, black


def is_movable(color: np.ndarray) -> np.ndarray:
    """Where an object of phyre colour ``color`` (any shape) can move: everything but the static colours."""
    return ~np.isin(color, STATIC_COLORS)


@dataclasses.dataclass
class MaskBank:
    """Distinct canonical masks: ``coords`` ``[P, 3]`` (mask id, row, col) on a 512² canvas, and their contact
    geometry (``contact``): a signed distance grid per non-disc mask, boundary samples, disc radii."""

    coords: torch.Tensor
    area: torch.Tensor  # [M] scene units²
    inertia: torch.Tensor  # [M] second moment of area about the centre of mass (scene units⁴)
    extent: torch.Tensor  # [M] largest pixel distance from the centre of mass (scene units)
    radius: torch.Tensor  # [M] disc radius (scene units), 0 for other shapes
    grid_id: torch.Tensor  # [M] row of ``sdf`` (0 for discs, which use the exact formula)
    sdf: torch.Tensor  # [G, 128, 128] float16 signed distance grids (contact.mask_sdf)
    fine: contact.FineGrids  # the same G grids at every pixel around each mask (contact.fine_sdf)
    points: torch.Tensor  # [M, K, 2] body-frame boundary samples (a disc: its centre, K times)

    def __len__(self) -> int:
        return len(self.area)

    def subset(self, ids: torch.Tensor) -> SparseMasks:
        """The masks ``ids`` ``[K]`` (distinct) as a batch of K."""
        lookup = torch.full((len(self),), -1, dtype=torch.long)
        lookup[ids] = torch.arange(len(ids))
        new = lookup[self.coords[:, 0].long()]
        keep = new >= 0
        c = self.coords[keep].clone()
        c[:, 0] = new[keep].int()
        return SparseMasks(c.contiguous(), len(ids), (CANVAS, CANVAS))


class BankBuilder:
    """Collects canonical masks, deduplicating by key."""

    def __init__(self) -> None:
        self.keys: dict[tuple, int] = {}
        self.coords: list[np.ndarray] = []
        self.stats: list[tuple[float, float, float]] = []
        self.radius: list[float] = []
        self.grid_id: list[int] = []
        self.sdf: list[np.ndarray] = [np.zeros((contact.GRID, contact.GRID), np.float16)]  # row 0: unused
        self.fine: list[tuple[np.ndarray, np.ndarray]] = [contact.fine_sdf(np.zeros((1, 1), bool), np.zeros(2))]
        self.points: list[np.ndarray] = []

    def add(self, key: tuple, mask: np.ndarray, com_px: np.ndarray, disc_radius: float = 0.0) -> int:
        """``mask`` [256, 256] bool (row 0 at the bottom), centre of mass ``com_px`` (x, y); ``disc_radius`` (px)
        when the object is a disc centred at ``com_px``."""
        if key in self.keys:
            return self.keys[key]
        rows, cols = np.nonzero(mask)
        dx, dy = cols + 0.5 - com_px[0], rows + 0.5 - com_px[1]
        r2 = dx * dx + dy * dy
        area = len(rows) / SCENE ** 2
        self.stats.append((area, float(r2.sum()) / SCENE ** 4, float(np.sqrt(r2.max()) if len(r2) else 0) / SCENE))
        off = CANVAS // 2
        rr = np.clip(np.floor(dy).astype(int) + off, 0, CANVAS - 1)
        cc = np.clip(np.floor(dx).astype(int) + off, 0, CANVAS - 1)
        idx = len(self.coords)
        self.coords.append(np.stack([np.full_like(rr, idx), rr, cc], 1))
        self.radius.append(disc_radius / SCENE)
        if disc_radius > 0:
            self.grid_id.append(0)
            self.points.append(np.zeros((contact.K_POINTS, 2), np.float32))
        else:
            canvas = np.zeros((CANVAS, CANVAS), bool)
            canvas[rr, cc] = True
            self.grid_id.append(len(self.sdf))
            self.sdf.append(contact.mask_sdf(canvas))
            self.fine.append(contact.fine_sdf(mask, com_px))
            self.points.append(contact.boundary_points(rows, cols, com_px, mask.shape))
        self.keys[key] = idx
        return idx

    def extent(self, ids: np.ndarray) -> np.ndarray:
        """Extents ρ (scene units) of bank rows ``ids`` (any shape), at least one pixel: a mask of one pixel
        or none (an object off the canvas) has no rotation to speak of, and must not divide by zero."""
        rho = np.array([self.stats[i][2] for i in np.ravel(ids)], np.float64).reshape(np.shape(ids))
        return np.maximum(rho, MIN_EXTENT)

    def fine_grids(self) -> contact.FineGrids:
        sizes = [g.size for g, _ in self.fine]
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        meta = torch.tensor([(o, *g.shape) for o, (g, _) in zip(offsets, self.fine)], dtype=torch.long)
        return contact.FineGrids(torch.from_numpy(np.concatenate([g.ravel() for g, _ in self.fine])), meta,
                                 torch.from_numpy(np.stack([o for _, o in self.fine])))

    def build(self) -> MaskBank:
        coords = torch.from_numpy(np.concatenate(self.coords).astype(np.int32))
        area, inertia, extent = (torch.tensor(v, dtype=torch.float32) for v in zip(*self.stats))
        return MaskBank(coords, area, inertia, extent.clamp(min=MIN_EXTENT),
                        radius=torch.tensor(self.radius, dtype=torch.float32),
                        grid_id=torch.tensor(self.grid_id, dtype=torch.long),
                        sdf=torch.from_numpy(np.stack(self.sdf)), fine=self.fine_grids(),
                        points=torch.from_numpy(np.stack(self.points)))


def disc_radii(shapes: ObjectShapes) -> np.ndarray:
    """``[N]`` radius (px) of every object that is a single circle, 0 for the others."""
    out = np.zeros(shapes.n_objects)
    for n in range(shapes.n_objects):
        radii = shapes.radii(n)
        if len(radii) == 1 and not shapes.polygons(n):
            out[n] = radii[0]
    return out


def shard_angles(shard: Shard) -> np.ndarray:
    """``[K, T, N]`` every object's angle (rad), unwrapped over time."""
    return np.unwrap(shard.features[..., 2].astype(np.float64) * 2 * np.pi, axis=1)


def shard_motion(shard: Shard) -> tuple[np.ndarray, np.ndarray]:
    """The real rollouts as rigid motions of the frame-0 masks: centres of mass ``[K, T, N, 2]`` (px) and
    rotations since frame 0 ``[K, T, N]`` (rad), as the model predicts them."""
    theta = shard_angles(shard)
    return shard.features[..., :2].astype(np.float64) * SCENE, theta - theta[:, :1]


def shard_states(shard: Shard, bank: BankBuilder, frames: int | None = None) -> dict[str, np.ndarray]:
    """Arrays of one shard's K rollouts: q, qd ``[K, T, N, 3]``, length, obj_id, color ``[K, N]``."""
    K, T, N = shard.features.shape[:3]
    colors = shard.colors()
    obj_id = np.zeros((K, N), np.int64)
    for k in range(K):
        masks = shard.masks(k, slice(0, 1))[0]  # [N, 256, 256] at frame 0
        com = shard.features[k, 0, :, :2].astype(np.float64) * SCENE
        if shard.imported:  # a mask video: objects known by their masks alone
            for n in range(N):
                obj_id[k, n] = bank.add(mask_key(masks[n]), masks[n], com[n], disc_radius(masks[n]))
            continue
        discs = disc_radii(shard.shapes(k))
        for n in range(N):
            key = ("ball", float(shard.ball_radius[k])) if n == N - 1 else (shard.task, n)
            obj_id[k, n] = bank.add(key, masks[n], com[n], discs[n])
    extent = bank.extent(obj_id)[:, None]
    theta = shard_angles(shard)
    q = np.concatenate([shard.features[..., :2].astype(np.float64), (theta * extent)[..., None]], -1)
    v = shard.velocities.astype(np.float64)
    qd = np.concatenate([v[..., :2] / SCENE, (v[..., 2] * extent)[..., None]], -1)
    T = frames or T
    return {"q": q[:, :T], "qd": qd[:, :T], "length": np.minimum(shard.lengths, T), "obj_id": obj_id,
            "theta0": theta[:, 0],
            "color": np.broadcast_to(colors, (K, N)).copy(), "status": shard.statuses.copy()}


def candidate_states(scene: "CandidateScene", bank: BankBuilder, task: str) -> dict[str, np.ndarray]:
    """Frame-0 arrays (as ``shard_states`` returns them, T = 1) of the valid candidates of a
    ``bridge.CandidateScene``: the scene at rest plus each candidate's ball where phyre places it. Scene masks
    are rasterised once and balls once per radius, so thousands of candidates cost little."""
    idx = np.flatnonzero(scene.valid)
    n_scene = len(scene.features)
    masks = rasterize(scene.scene_shapes, scene.poses[None])[0] if n_scene else np.zeros((0, 256, 256), bool)
    com = scene.features[:, :2].astype(np.float64) * SCENE
    discs = disc_radii(scene.scene_shapes)
    scene_ids = np.array([bank.add((task, n), masks[n], com[n], discs[n]) for n in range(n_scene)], np.int64)
    ball = scene.ball[idx]
    ball_ids = np.empty(len(idx), np.int64)
    for r in np.unique(ball[:, 2]):
        shapes = ObjectShapes(np.zeros((0, 2)), np.zeros(1, np.int64), np.zeros(0, np.int64),
                              np.zeros(1, np.int64), np.array([r]))
        mask = rasterize(shapes, np.array([[[128.0, 128.0, 0.0]]]))[0, 0]
        ball_ids[ball[:, 2] == r] = bank.add(("ball", float(r)), mask, np.array([128.0, 128.0]), float(r))
    K, N = len(idx), n_scene + 1
    obj_id = np.concatenate([np.broadcast_to(scene_ids, (K, n_scene)), ball_ids[:, None]], 1)
    extent = bank.extent(obj_id)
    theta = np.concatenate([np.broadcast_to(scene.features[:, 2].astype(np.float64) * 2 * np.pi, (K, n_scene)),
                            np.zeros((K, 1))], 1)
    pos = np.concatenate([np.broadcast_to(com / SCENE, (K, n_scene, 2)), ball[:, None, :2] / SCENE], 1)
    q = np.concatenate([pos, (theta * extent)[..., None]], -1)[:, None]  # [K, 1, N, 3]
    colors = np.append(object_colors(scene.features), 1)  # the placed ball is red
    return {"q": q, "qd": np.zeros_like(q), "length": np.ones(K, np.int64), "obj_id": obj_id, "theta0": theta,
            "color": np.broadcast_to(colors, (K, N)).copy(), "status": np.zeros(K, np.int64), "index": idx}


def load_states(ds: PhyreDataset, shards: list[int] | None = None,
                bank: BankBuilder | None = None) -> tuple[Trajectories, BankBuilder, list[str]]:
    """All rollouts of the chosen shards of ``ds`` (read one at a time) as padded ``Trajectories``."""
    shards = range(len(ds)) if shards is None else shards
    return states_from_shards((ds.shard(i, images=False) for i in shards), bank)


def states_from_shards(shards, bank: BankBuilder | None = None) -> tuple[Trajectories, BankBuilder, list[str]]:
    """Rollouts of ``shards`` as padded ``Trajectories`` and their mask bank; the shards' frame interval
    (``Shard.frame_dt``, one for all of them) is the trajectories' ``dt``.

    ctx: ``obj_id`` [S, N] bank rows, ``color`` [S, N] phyre colour codes, ``movable`` [S, N],
    ``theta0`` [S, N] angle at frame 0, ``status`` [S] (1 solved, -1 not), ``task`` [S] index of the shard.
    """
    bank = bank or BankBuilder()
    parts, tasks, task_idx, dt = [], [], [], None
    for sh in shards:
        if dt is not None and sh.frame_dt != dt:
            raise ValueError(f"{sh.path}: frames {sh.frame_dt:g} s apart, the shards before it {dt:g} s: "
                             "rollouts of different frame intervals cannot share one Trajectories")
        dt = sh.frame_dt
        st = shard_states(sh, bank)
        st["q"], st["qd"] = st["q"].astype(np.float32), st["qd"].astype(np.float32)  # the model's precision
        st["valid"] = np.ones(st["obj_id"].shape, bool)
        parts.append(st)
        task_idx.append(np.full(len(sh), len(parts) - 1))
        tasks += [sh.task] * len(sh)
    if not parts:
        raise ValueError("no rollouts to load")
    S = sum(len(p["obj_id"]) for p in parts)
    T, N = (max(p["q"].shape[axis] for p in parts) for axis in (1, 2))

    def cat(key: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        """``parts[*][key]`` one after the other in one array of ``shape`` (padded with zeros), filled part
        by part: no padded copy of a part is ever made."""
        out, lo = np.zeros(shape, dtype), 0
        for p in parts:
            a = p[key]
            out[(slice(lo, lo + len(a)),) + tuple(slice(0, n) for n in a.shape[1:])] = a
            lo += len(a)
        return out

    valid = cat("valid", (S, N), bool)
    color = cat("color", (S, N), np.int64)
    ctx = {"obj_id": torch.from_numpy(cat("obj_id", (S, N), np.int64)),
           "color": torch.from_numpy(color),
           "movable": torch.from_numpy(valid & is_movable(color)).float(),
           "theta0": torch.from_numpy(cat("theta0", (S, N), np.float32)),
           "status": torch.from_numpy(np.concatenate([p["status"] for p in parts]).astype(np.int64)),
           "task": torch.from_numpy(np.concatenate(task_idx))}
    q = torch.from_numpy(cat("q", (S, T, N, 3), np.float32))
    qd = torch.from_numpy(cat("qd", (S, T, N, 3), np.float32))
    length = torch.from_numpy(np.concatenate([p["length"] for p in parts]).astype(np.int64))
    return Trajectories(q, qd, length, torch.from_numpy(valid), dt, ctx), bank, tasks
