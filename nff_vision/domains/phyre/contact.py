"""Contact geometry from object masks: signed distance fields, boundary samples, and the gap between objects.

The force between two rigid objects is decided where they touch. Rather than asking a network to work out
from a pooled mask embedding where a bar's surface is, every canonical mask (see ``states``) also gets

- a signed distance field (SDF) on a coarse grid over its 512 × 512 canvas (``CELL`` px per cell, negative
  inside), in its own body frame; discs use the exact formula instead, with no grid;
- the same at every pixel of a box around the mask (``fine_sdf``, ``FineGrids``): phyre's thin lines (3 px)
  are thinner than a coarse cell, which reads their overlap about a pixel too shallow;
- ``K`` boundary samples (farthest-point sampled outline pixels, body frame), or, for a disc, its centre
  with a pad of its radius.

``pair_contact`` evaluates, for query/source pairs at their current poses, the smallest gap between the
query's samples and the source's surface, the surface normal there and the contact point — the
quantities a contact force depends on. The scene's four walls are sources too (phyre simulates them but
does not draw them).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from scipy import ndimage

CANVAS = 512
CELL = 4
GRID = CANVAS // CELL  # 128 cells a side
K_POINTS = 12
SCENE = 256.0
N_WALLS = 4  # bottom, top, left, right
FINE_PAD = 24  # px around a mask that its fine SDF covers, beyond every contact margin (15 px)


def mask_sdf(canvas: np.ndarray) -> np.ndarray:
    """``[GRID, GRID]`` float16 signed distance (scene units) sampled at every ``CELL``-th pixel centre of a
    ``[512, 512]`` bool canvas; the surface lies half a pixel outside the outermost pixel centres."""
    outside = ndimage.distance_transform_edt(~canvas)
    inside = ndimage.distance_transform_edt(canvas)
    sdf = np.where(canvas, 0.5 - inside, outside - 0.5)
    c = CELL // 2
    return (sdf[c::CELL, c::CELL] / SCENE).astype(np.float16)


def fine_sdf(mask: np.ndarray, com_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``[h, w]`` float16 signed distance (scene units) at every pixel centre of the box around a ``[256, 256]``
    mask's pixels, ``FINE_PAD`` px wider on every side, on the mask's own pixel grid (no canvas rounding), and
    the body-frame position (px) of the box's first pixel centre, relative to the centre of mass ``com_px``."""
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:  # an object off the canvas: nothing to touch
        return np.ones((2, 2), np.float16), np.zeros(2, np.float32)
    r0, c0 = int(rows.min()) - FINE_PAD, int(cols.min()) - FINE_PAD
    box = np.zeros((int(rows.max()) - r0 + FINE_PAD + 1, int(cols.max()) - c0 + FINE_PAD + 1), bool)
    box[rows - r0, cols - c0] = True
    sdf = np.where(box, 0.5 - ndimage.distance_transform_edt(box), ndimage.distance_transform_edt(~box) - 0.5)
    origin = np.array([c0 + 0.5 - com_px[0], r0 + 0.5 - com_px[1]], np.float32)
    return (sdf / SCENE).astype(np.float16), origin


class FineGrids(NamedTuple):
    """Every mask's ``fine_sdf``, packed: ``values`` ``[S]`` float16; per grid ``meta`` ``[G, 3]`` (offset into
    ``values``, height, width) and ``origin`` ``[G, 2]`` (px, body frame: the first pixel centre's x, y)."""

    values: torch.Tensor
    meta: torch.Tensor
    origin: torch.Tensor


def fine_grid_sdf(grids: FineGrids, grid_id: torch.Tensor, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """As ``grid_sdf``, from the fine grids: bilinear between pixel centres; a point off its grid's box reads
    the box's edge plus its distance to the box (it is then farther than ``FINE_PAD`` px from the mask)."""
    off, h, w = grids.meta.to(p.device)[grid_id].unbind(-1)
    origin = grids.origin.to(p.device)[grid_id]
    x = torch.nan_to_num(p[..., 0] * SCENE - origin[..., 0], nan=0.0)  # continuous column in the box
    y = torch.nan_to_num(p[..., 1] * SCENE - origin[..., 1], nan=0.0)
    xc = torch.minimum(x.clamp(min=0), (w - 1).to(x.dtype) - 1e-4)
    yc = torch.minimum(y.clamp(min=0), (h - 1).to(y.dtype) - 1e-4)
    value, grad = bilinear(grids.values.to(p.device), off, w, xc, yc, SCENE)
    beyond = torch.stack([x - xc, y - yc], -1)  # px off the box
    dist = beyond.norm(dim=-1)
    grad = torch.where((dist > 1e-3)[..., None], beyond / dist.clamp(min=1e-3)[..., None], grad)
    return value + dist / SCENE, grad


def sdf_at(sdf: torch.Tensor | FineGrids, grid_id: torch.Tensor, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``grid_sdf`` of the coarse grids ``[G, GRID, GRID]`` or ``fine_grid_sdf`` of ``FineGrids``."""
    return fine_grid_sdf(sdf, grid_id, p) if isinstance(sdf, FineGrids) else grid_sdf(sdf, grid_id, p)


def boundary_points(rows: np.ndarray, cols: np.ndarray, com_px: np.ndarray, mask_shape: tuple[int, int],
                    k: int = K_POINTS) -> np.ndarray:
    """``[k, 2]`` body-frame (x, y) offsets in scene units of ``k`` outline pixels spread by farthest-point
    sampling, starting from the pixel farthest from the centre of mass."""
    m = np.zeros(mask_shape, bool)
    m[rows, cols] = True
    edge = m & ~ndimage.binary_erosion(m)
    r, c = np.nonzero(edge)
    pts = np.stack([c + 0.5 - com_px[0], r + 0.5 - com_px[1]], 1)
    if len(pts) == 0:
        return np.zeros((k, 2), np.float32)
    chosen = [int(np.argmax((pts ** 2).sum(1)))]
    d = ((pts - pts[chosen[0]]) ** 2).sum(1)
    for _ in range(k - 1):
        chosen.append(int(np.argmax(d)))
        d = np.minimum(d, ((pts - pts[chosen[-1]]) ** 2).sum(1))
    return (pts[chosen] / SCENE).astype(np.float32)


def rotate(v: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """Rotates vectors ``[..., 2]`` by the angle with the given cosine and sine (broadcast to ``[...]``)."""
    return torch.stack([cos * v[..., 0] - sin * v[..., 1], sin * v[..., 0] + cos * v[..., 1]], -1)


def grid_sdf(sdf: torch.Tensor, grid_id: torch.Tensor, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinear SDF value ``[...]`` and gradient ``[..., 2]`` of grids ``sdf[grid_id]`` at body-frame points
    ``p`` ``[..., 2]`` (scene units); points off the canvas read its border."""
    u = (p[..., 0] * SCENE + CANVAS / 2 - CELL / 2 - 0.5) / CELL  # continuous column index
    v = (p[..., 1] * SCENE + CANVAS / 2 - CELL / 2 - 0.5) / CELL
    # a diverged rollout's NaN point reads cell 0 (a NaN index is no index); its state stays NaN, so the
    # rollout still counts as diverged and a training loss as non-finite
    u = torch.nan_to_num(u, nan=0.0).clamp(0, GRID - 1 - 1e-4)
    v = torch.nan_to_num(v, nan=0.0).clamp(0, GRID - 1 - 1e-4)
    return bilinear(sdf.reshape(-1), grid_id * GRID * GRID, GRID, u, v, SCENE / CELL)


def bilinear(flat: torch.Tensor, base: torch.Tensor, width: int | torch.Tensor, u: torch.Tensor, v: torch.Tensor,
             scale: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Value ``[...]`` and gradient ``[..., 2]`` (``scale``: grid cells per scene unit) of row-major grids packed
    in ``flat``, each from ``base`` with ``width`` columns, at continuous column ``u`` and row ``v`` (already
    within the grid)."""
    u0, v0 = u.floor().long(), v.floor().long()
    fu, fv = u - u0, v - v0

    def at(dv: int, du: int) -> torch.Tensor:
        return flat[base + (v0 + dv) * width + (u0 + du)].float()

    a, b_, c, d = at(0, 0), at(0, 1), at(1, 0), at(1, 1)
    value = (1 - fv) * ((1 - fu) * a + fu * b_) + fv * ((1 - fu) * c + fu * d)
    gx = ((1 - fv) * (b_ - a) + fv * (d - c)) * scale
    gy = ((1 - fu) * (c - a) + fu * (d - b_)) * scale
    return value, torch.stack([gx, gy], -1)


def pair_contact(q_pos: torch.Tensor, q_cos: torch.Tensor, q_sin: torch.Tensor, q_points: torch.Tensor,
                 q_pad: torch.Tensor, s_pos: torch.Tensor, s_cos: torch.Tensor, s_sin: torch.Tensor,
                 s_kind: torch.Tensor, s_radius: torch.Tensor, s_grid: torch.Tensor, sdf: torch.Tensor | FineGrids,
                 samples: bool = False) -> dict[str, torch.Tensor]:
    """Contact between P query/source pairs (all inputs ``[P, ...]``, world frame, scene units).

    Query: centre ``q_pos`` [P, 2], rotation since its canonical pose (cos, sin) [P], body-frame samples
    ``q_points`` [P, K, 2] and pad [P] (a disc is its centre padded by its radius). Source: centre, rotation,
    ``s_kind`` [P] (0 grid SDF ``sdf[s_grid]``, coarse or ``FineGrids``, 1 disc of ``s_radius``, 2-5 bottom/top/left/right wall).

    Returns ``gap`` [P] (negative when overlapping), unit ``normal`` [P, 2] pointing from the source towards
    the query, and ``arm`` [P, 2], the contact point relative to the query's centre. With ``samples``, also
    the same of every query sample: ``sample_gap`` [P, K], ``sample_normal`` and ``sample_arm`` [P, K, 2] (a
    contact manifold: a bar lying flat on another touches it at several samples, not at one).
    """
    world = q_pos[:, None] + rotate(q_points, q_cos[:, None], q_sin[:, None])  # [P, K, 2]
    rel = world - s_pos[:, None]
    local = rotate(rel, s_cos[:, None], -s_sin[:, None])  # source body frame
    g_val, g_grad = sdf_at(sdf, s_grid[:, None].expand(local.shape[:2]), local)
    g_grad = rotate(g_grad, s_cos[:, None], s_sin[:, None])  # back to the world frame
    r = rel.norm(dim=-1).clamp(min=1e-6)
    d_val, d_grad = r - s_radius[:, None], rel / r[..., None]
    x, y = world[..., 0], world[..., 1]
    walls = torch.stack([y, 1 - y, x, 1 - x], -1)  # [P, K, 4]
    w_grad = torch.tensor([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]], device=world.device)
    kind = s_kind[:, None].expand(local.shape[:2])
    wall_idx = (kind - 2).clamp(0, N_WALLS - 1)
    value = torch.where(kind == 0, g_val, torch.where(kind == 1, d_val, walls.gather(-1, wall_idx[..., None])[..., 0]))
    grad = torch.where((kind == 0)[..., None], g_grad, torch.where((kind == 1)[..., None], d_grad, w_grad[wall_idx]))
    best = value.argmin(1)  # [P] the query sample closest to the source
    take = lambda t: t[torch.arange(len(best), device=t.device), best]  # noqa: E731
    normal = take(grad)
    normal = normal / normal.norm(dim=-1, keepdim=True).clamp(min=1e-6)
    arm = take(world) - q_pos - q_pad[:, None] * normal
    out = {"gap": take(value) - q_pad, "normal": normal, "arm": arm}
    if samples:
        n_k = grad / grad.norm(dim=-1, keepdim=True).clamp(min=1e-6)
        out.update(sample_gap=value - q_pad[:, None], sample_normal=n_k,
                   sample_arm=world - q_pos[:, None] - q_pad[:, None, None] * n_k)
    return out
