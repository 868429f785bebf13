"""Object-mask videos of your own, imported into the PHYRE dataset format (``dataset.py``).

The vision NFF sees a scene only as one mask per object and learns from how the masks move, so any video of
per-object masks can train and test it. A plain ``.npz`` per task (data/README.md,
data/schema/phyre_mask_video.json):

=========  ===================================  ===========================================================
field      shape / dtype                        meaning
=========  ===================================  ===========================================================
masks      [K, T, N, 256, 256] bool or uint8    object n's pixels in frame t of video k (nonzero = inside),
           (or [T, N, 256, 256]: one video)     row 0 at the bottom, 1 px = 1/256 of the scene
colors     [N] int                              phyre colour codes: 1 red, 2 green, 3 blue, 4 purple,
                                                5 gray, 6 black (purple and black never move)
dt         [] float                             seconds between frames: a whole number of 1/60 s steps
lengths    [K] int, optional                    real frames of each video (later ones repeat the last);
                                                default T
status     [K] int, optional                    1 solved, -1 not (for the classifier); default 0 = unknown
task       [] str, optional                     ``TEMPLATE:TASK`` (validation holds out whole tasks per
                                                template); default ``<file stem>:000``
=========  ===================================  ===========================================================

What the import computes from the masks alone: each object's centre of mass (the mean of its pixel centres),
its rotation since frame 0 (the angle that best lays the frame-0 mask onto each frame's, searched over the
full circle and refined to 0.1°, the smallest turn winning among equally good ones; 0 for discs, whose turn a
mask cannot show, and for static objects), whether it is a disc (no pixel centre farther out than its area's
radius, within 4 % and half a pixel), and velocities by central differences (exact for motion at constant acceleration).
Masks are stored bit-packed in the shard (``object_masks``) in place of phyre's body geometry.
"""
from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numpy as np

from ...config import to_dict
from ...io import DataFileError, read_npz, sha256_file, write_json, write_npz
from .dataset import FORMAT, STEPS_PER_S, GenerateConfig, PhyreDataset, manifest_entry, shard_name
from .masks import SIZE

STATIC = (4, 6)  # purple and black
DISC_TOLERANCE = 0.04  # how far (relative) a disc's farthest pixel centre may lie beyond its area's radius
SEARCH_DEG = np.arange(-180.0, 180.0, 1.0)
REFINE_DEG = np.arange(-1.0, 1.05, 0.1)
MAX_POINTS = 2000  # frame-0 pixels used to score a rotation


def pixel_centres(mask: np.ndarray) -> np.ndarray:
    """``[P, 2]`` (x, y) px of a mask's pixel centres (column + 0.5, row + 0.5)."""
    rows, cols = np.nonzero(mask)
    return np.stack([cols + 0.5, rows + 0.5], -1).astype(np.float64)


def disc_radius(mask: np.ndarray) -> float:
    """The radius (px) of a mask that is a disc, else 0: a disc's farthest pixel centre lies within its
    area's radius (plus ``DISC_TOLERANCE`` and half a pixel); a square's lies 25 % beyond it."""
    pts = pixel_centres(mask)
    r_area = float(np.sqrt(len(pts) / np.pi))
    r_far = float(np.linalg.norm(pts - pts.mean(0), axis=1).max())
    return r_area if r_area >= 2 and r_far <= r_area * (1 + DISC_TOLERANCE) + 0.5 else 0.0


def overlap(mask: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """``[A]`` fraction of each point set ``pts`` ``[A, P, 2]`` (px) that falls inside ``mask``."""
    col, row = np.floor(pts[..., 0]).astype(np.int64), np.floor(pts[..., 1]).astype(np.int64)
    inside = (col >= 0) & (col < SIZE) & (row >= 0) & (row < SIZE)
    hit = np.zeros(col.shape, bool)
    hit[inside] = mask[row[inside], col[inside]]
    return hit.mean(-1)


def rotations(masks: np.ndarray, com: np.ndarray, length: int) -> np.ndarray:
    """``[T]`` rotation (rad) since frame 0 of one object's masks ``[T, H, W]`` with centres ``com`` ``[T, 2]``:
    the angle laying the frame-0 mask best onto each real frame (module docstring); padding repeats the last."""
    T = len(masks)
    off = pixel_centres(masks[0]) - com[0]
    if len(off) > MAX_POINTS:
        off = off[np.linspace(0, len(off) - 1, MAX_POINTS).astype(np.int64)]
    theta = np.zeros(T)
    for t in range(1, length):
        best = theta[t - 1]
        for grid in (np.deg2rad(SEARCH_DEG), np.deg2rad(REFINE_DEG)):
            angles = best + grid
            c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
            pts = np.stack([c * off[:, 0] - s * off[:, 1], s * off[:, 0] + c * off[:, 1]], -1) + com[t]
            score = overlap(masks[t], pts)
            good = np.flatnonzero(score >= score.max() - 1e-9)
            best = angles[good[np.argmin(np.abs(angles[good] - theta[t - 1]))]]  # the smallest turn of the best
        theta[t] = best
    theta[length:] = theta[length - 1]
    return theta


def central_differences(x: np.ndarray, dt: float, length: int) -> np.ndarray:
    """``dx/dt`` of ``x`` ``[T, ...]`` over its first ``length`` frames (one-sided at the ends); 0 after."""
    v = np.zeros_like(x)
    if length > 1:
        v[:length] = np.gradient(x[:length], dt, axis=0)
    return v


def read_plain(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The plain file's arrays, checked field by field (``DataFileError`` naming the file and field)."""
    a = read_npz(path, ("masks", "colors", "dt"))
    masks = a["masks"]
    if masks.ndim == 4:
        masks = masks[None]
    if masks.ndim != 5 or masks.shape[-2:] != (SIZE, SIZE):
        raise DataFileError(f"{path}: field 'masks' has shape {a['masks'].shape}, expected [K, T, N, {SIZE}, {SIZE}] "
                            f"or [T, N, {SIZE}, {SIZE}]")
    if not (masks.dtype == bool or np.issubdtype(masks.dtype, np.integer)):
        raise DataFileError(f"{path}: field 'masks' must be bool or integer, got {masks.dtype}")
    K, T, N = masks.shape[:3]
    colors = a["colors"]
    if colors.shape != (N,) or not np.issubdtype(colors.dtype, np.integer) or not np.isin(colors, range(1, 7)).all():
        raise DataFileError(f"{path}: field 'colors' must be [{N}] phyre colour codes 1-6, got {colors.tolist()}")
    dt = float(a["dt"])
    stride = round(dt * STEPS_PER_S)
    if not np.isfinite(dt) or stride < 1 or abs(dt * STEPS_PER_S - stride) > 1e-6:
        raise DataFileError(f"{path}: field 'dt' is {dt}; it must be a whole number of phyre's 1/60 s steps, e.g. 1.0")
    lengths = a.get("lengths", np.full(K, T))
    if lengths.shape != (K,) or not np.issubdtype(lengths.dtype, np.integer) or ((lengths < 1) | (lengths > T)).any():
        raise DataFileError(f"{path}: field 'lengths' must be [{K}] integers in [1, {T}], got {lengths.tolist()}")
    status = a.get("status", np.zeros(K, np.int64))
    if status.shape != (K,) or not np.isin(status, (-1, 0, 1)).all():
        raise DataFileError(f"{path}: field 'status' must be [{K}] values 1 (solved) or -1 (not), got {status.tolist()}")
    task = str(a["task"]) if "task" in a else f"{Path(path).stem}:000"
    if not re.fullmatch(r"[\w.-]+:[\w.-]+", task):
        raise DataFileError(f"{path}: field 'task' is {task!r}; expected TEMPLATE:TASK, e.g. mine:001")
    masks = masks.astype(bool)
    for k in range(K):
        for t in range(int(lengths[k])):
            empty = np.flatnonzero(~masks[k, t].any((1, 2)))
            if len(empty):
                raise DataFileError(f"{path}: field 'masks': object {int(empty[0])} has no pixel in frame {t} of "
                                    f"video {k} (an object must stay in view for its video's length)")
    return {"masks": masks, "colors": colors.astype(np.int64), "dt": dt, "stride": stride,
            "lengths": lengths.astype(np.int64), "status": status.astype(np.int64), "task": task}


def shard_from_plain(p: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Shard arrays (``dataset.py``'s fields, ``object_masks`` in place of the geometry) of a checked plain file."""
    masks, colors, lengths = p["masks"].copy(), p["colors"], p["lengths"]
    K, T, N = masks.shape[:3]
    for k in range(K):
        masks[k, lengths[k]:] = masks[k, lengths[k] - 1]  # padding repeats the last real frame
    com = np.zeros((K, T, N, 2))
    theta = np.zeros((K, T, N))
    for k in range(K):
        n_real = int(lengths[k])
        for t in range(T):
            com[k, t] = [pixel_centres(masks[k, t, n]).mean(0) for n in range(N)]
        for n in range(N):
            if colors[n] not in STATIC and disc_radius(masks[k, 0, n]) == 0:
                theta[k, :, n] = rotations(masks[k, :, n], com[k, :, n], n_real)
    features = np.zeros((K, T, N, 14), np.float32)
    features[..., :2] = com / SIZE
    features[..., 2] = theta / (2 * np.pi)
    features[:, :, np.arange(N), 8 + colors - 1] = 1.0  # one-hot colour, as phyre featurizes
    pose = np.concatenate([com, theta[..., None]], -1)
    vel = np.stack([central_differences(pose[k], p["dt"], int(lengths[k])) for k in range(K)])
    images = np.zeros((K, T, SIZE, SIZE), np.uint8)
    for n in range(N):  # later objects are drawn over earlier ones
        images[masks[:, :, n]] = colors[n]
    return {"task_id": np.array(p["task"]), "actions": np.zeros((K, 3), np.float32),
            "cache_index": np.full(K, -1, np.int64), "statuses": p["status"].astype(np.int8),
            "lengths": lengths.astype(np.int16), "images": images, "features": features, "poses": pose,
            "velocities": vel.astype(np.float32), "ball_radius": np.zeros(K), "scanned": np.array(0, np.int64),
            "object_masks": np.packbits(masks, axis=-1)}


def import_videos(paths: list[str | os.PathLike], out: str | os.PathLike) -> PhyreDataset:
    """Imports plain mask-video files (one task each) into a new PHYRE dataset directory ``out``; returns it.
    Every file must share one ``dt``; task ids must differ."""
    out = Path(out)
    if (out / "manifest.json").exists():
        raise ValueError(f"{out} already holds a dataset; import into a new --out")
    plain = [(Path(f), read_plain(f)) for f in paths]
    if not plain:
        raise ValueError("no file to import")
    strides = {p["stride"] for _, p in plain}
    if len(strides) > 1:
        raise DataFileError(f"the files have different 'dt' ({sorted(s / STEPS_PER_S for s in strides)} s); "
                            "import each frame rate into its own dataset")
    tasks = [p["task"] for _, p in plain]
    dup = sorted({t for t in tasks if tasks.count(t) > 1})
    if dup:
        raise DataFileError(f"task {dup[0]!r} is in more than one file; give each file its own 'task'")
    entries = []
    for path, p in plain:
        arrays = shard_from_plain(p)
        f = out / shard_name(p["task"])
        sha = write_npz(f, arrays)
        entries.append({**manifest_entry(p["task"], arrays, sha, f.stat().st_size), "source": str(path),
                        "source_sha256": sha256_file(path)})
    cfg = GenerateConfig(setup="imported", fold=0, templates=0, tasks_per_template=len(tasks),
                         actions_per_task=max(len(e["statuses"]) for e in entries), stride=strides.pop())
    write_json(out / "manifest.json", {"format": FORMAT, "config": to_dict(cfg), "cache_sha256": None,
                                       "tasks": tasks, "shards": entries, "imported": True})
    return PhyreDataset(out)


def mask_key(mask: np.ndarray) -> tuple[str, str]:
    """The mask bank's key of an imported object: its frame-0 mask itself (equal masks share one row)."""
    return ("mask", hashlib.sha1(np.packbits(mask)).hexdigest())
