"""Frames from predicted rigid motions: each object's frame-0 mask rotated about its centre of mass by the
integrated rotation, then translated to the integrated centre of mass, drawn in phyre's colour codes.

Pixels are found by inverse mapping (every output pixel centre is carried back into the frame-0 mask and
looked up there), so a moved mask has no holes and keeps its area up to boundary pixels.
"""
from __future__ import annotations

import numpy as np



def move_mask(mask: np.ndarray, com0: np.ndarray, com: np.ndarray, rotation: float) -> np.ndarray:
    """``mask`` [H, W] bool of an object whose centre of mass was ``com0`` (x, y px), moved so that it is
    rotated by ``rotation`` rad (counter-clockwise) about its centre of mass, which is now at ``com``."""
    H, W = mask.shape
    rows, cols = np.nonzero(mask)
    out = np.zeros_like(mask)
    if len(rows) == 0:
        return out
    reach = np.sqrt(((cols + 0.5 - com0[0]) ** 2 + (rows + 0.5 - com0[1]) ** 2).max()) + 1.5
    lo = np.floor(np.asarray(com) - reach).astype(int)
    hi = np.ceil(np.asarray(com) + reach).astype(int)
    r0, r1 = max(lo[1], 0), min(hi[1], H)
    c0, c1 = max(lo[0], 0), min(hi[0], W)
    if r0 >= r1 or c0 >= c1:
        return out
    py, px = np.mgrid[r0:r1, c0:c1].astype(np.float64) + 0.5
    c, s = np.cos(rotation), np.sin(rotation)
    dx, dy = px - com[0], py - com[1]
    sx, sy = c * dx + s * dy + com0[0], -s * dx + c * dy + com0[1]  # rotate back by -rotation
    ic, ir = np.floor(sx).astype(int), np.floor(sy).astype(int)
    inside = (ic >= 0) & (ic < W) & (ir >= 0) & (ir < H)
    hit = np.zeros(inside.shape, bool)
    hit[inside] = mask[ir[inside], ic[inside]]
    out[r0:r1, c0:c1] = hit
    return out


def render_rollout(masks0: np.ndarray, com0: np.ndarray, com: np.ndarray, rotation: np.ndarray,
                   colors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predicted frames of one rollout.

    Args:
        masks0: ``[N, H, W]`` frame-0 masks; com0: ``[N, 2]`` their centres of mass (px).
        com: ``[T, N, 2]`` predicted centres of mass (px); rotation: ``[T, N]`` rad since frame 0.
        colors: ``[N]`` colour codes; later objects are drawn over earlier ones, as phyre does.

    Returns:
        (images ``[T, H, W]`` uint8 colour codes, masks ``[T, N, H, W]`` bool).
    """
    T, N = rotation.shape
    masks = np.zeros((T, N) + masks0.shape[1:], bool)
    for t in range(T):
        for n in range(N):
            if t and np.array_equal(com[t, n], com[t - 1, n]) and rotation[t, n] == rotation[t - 1, n]:
                masks[t, n] = masks[t - 1, n]
            else:
                masks[t, n] = move_mask(masks0[n], com0[n], com[t, n], float(rotation[t, n]))
    images = np.zeros((T,) + masks0.shape[1:], np.uint8)
    for n in range(N):
        images[masks[:, n]] = colors[n]
    return images, masks


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union over the last two axes (1 where both are empty)."""
    inter = (a & b).sum((-2, -1))
    union = (a | b).sum((-2, -1))
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


