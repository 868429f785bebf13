"""Pictures of PHYRE rollouts: frames in phyre's colours, per-object masks, PNG strips and GIFs."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from ...io import atomic_path
from .masks import to_rgb

# distinct colours for showing which pixels each object's mask holds
OBJECT_COLORS = np.array([[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
                          [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
                         np.uint8)


def masks_rgb(masks: np.ndarray) -> np.ndarray:
    """``[..., N, H, W]`` bool → ``[..., H, W, 3]`` one colour per object (top row = top of the scene);
    pixels claimed by two objects are black."""
    masks = np.asarray(masks, bool)
    count = masks.sum(-3)
    owner = np.argmax(masks, axis=-3)
    rgb = OBJECT_COLORS[owner % len(OBJECT_COLORS)]
    rgb[count == 0] = 255
    rgb[count > 1] = 0
    return rgb[..., ::-1, :, :]


def side_by_side(*rows: np.ndarray, gap: int = 4) -> np.ndarray:
    """Frames ``[T, H, W, 3]`` of several sources joined left to right per frame (white gaps)."""
    T = max(len(r) for r in rows)
    padded = [np.concatenate([r, np.repeat(r[-1:], T - len(r), 0)]) if len(r) < T else r for r in rows]
    sep = np.full(padded[0].shape[:2] + (gap, 3), 255, np.uint8)
    parts = []
    for r in padded:
        parts += [r, sep]
    return np.concatenate(parts[:-1], axis=2)


def save_frames(frames: np.ndarray, path: str | os.PathLike, fps: float = 4.0, columns: int = 9) -> Path:
    """Writes RGB frames ``[T, H, W, 3]``: a GIF animation for ``.gif``, else a grid image (PNG)."""
    import imageio.v2 as imageio

    path = Path(path)
    frames = np.asarray(frames, np.uint8)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            imageio.mimsave(tmp, list(frames), format="GIF", duration=1.0 / fps, loop=0)
        else:
            T, H, W, _ = frames.shape
            cols = min(columns, T)
            rows = -(-T // cols)
            grid = np.full((rows * (H + 4), cols * (W + 4), 3), 255, np.uint8)
            for t, f in enumerate(frames):
                r, c = divmod(t, cols)
                grid[r * (H + 4):r * (H + 4) + H, c * (W + 4):c * (W + 4) + W] = f
            imageio.imwrite(tmp, grid, format="PNG")
    return path


def rollout_frames(images: np.ndarray, masks: np.ndarray | None = None) -> np.ndarray:
    """RGB frames of a rollout's colour-code images, with its per-object masks beside them if given."""
    rgb = to_rgb(images)
    return rgb if masks is None else side_by_side(rgb, masks_rgb(masks))


def parse_action(text: str) -> np.ndarray:
    """``'0.3,0.8,0.5'`` → array; ``ValueError`` naming the value otherwise."""
    try:
        a = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise ValueError(f"--action {text!r}: expected three numbers x,y,r in [0, 1]") from None
    if a.shape != (3,) or not ((0 <= a) & (a <= 1)).all():
        raise ValueError(f"--action {text!r}: expected three numbers x,y,r in [0, 1]")
    return a


def task_frames(worker, task_id: str, action: Sequence[float] | None, tier: str = "ball",
                with_masks: bool = False) -> tuple[np.ndarray, int]:
    """Frames of a task simulated by the real phyre: its initial scene if ``action`` is None. Returns
    (RGB frames, status)."""
    from .masks import rasterize

    handle, scenes, feats = worker.init([task_id], tier)
    if action is None:
        return to_rgb(scenes[:1]), 0
    roll = worker.collect_one(handle, 0, np.asarray(action, np.float64))
    if roll is None:
        raise ValueError(f"action {list(action)} is invalid for task {task_id} (the ball overlaps an object)")
    masks = rasterize(roll.shapes(0), roll.poses) if with_masks else None
    return rollout_frames(roll.images, masks), int(roll.statuses[0])
