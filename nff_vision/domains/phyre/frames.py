"""Low-resolution frames for the rollout classifier, rendered from masks moved by rigid motions.

The classifier must judge real and NFF-predicted rollouts alike, so both are drawn the same way: every
object's frame-0 mask (a ``MaskBank`` row) is carried by its centre-of-mass motion and rotation, and its
pixels are splatted bilinearly onto a ``res × res`` grid, one channel per phyre colour (red, green, blue,
purple, gray, black). A channel holds the fraction of each output pixel that the colour covers. Batched
over rollouts, frames and objects in one ``index_add``; no Python loop over objects.
"""
from __future__ import annotations

import torch

from .states import CANVAS, SCENE, MaskBank

N_CHANNELS = 6  # phyre colour codes 1..6
SUBSAMPLE = 2  # every 2nd pixel of a mask in each direction, weighted by the 2 x 2 px it stands for


class FrameRenderer:
    """Splats moved bank masks into ``[B, T, 6, res, res]`` colour-coverage frames."""

    def __init__(self, bank: MaskBank, res: int = 64):
        c = bank.coords
        keep = (c[:, 1] % SUBSAMPLE == 0) & (c[:, 2] % SUBSAMPLE == 0)
        c = c[keep]
        order = torch.argsort(c[:, 0], stable=True)
        c = c[order]
        self.owner = c[:, 0].long()
        # body-frame offset of each kept pixel block's centre from the centre of mass (px)
        self.offset = (c[:, [2, 1]].float() + SUBSAMPLE / 2 - CANVAS / 2)
        counts = torch.bincount(self.owner, minlength=len(bank))
        self.start = torch.cat([torch.zeros(1, dtype=torch.long), counts.cumsum(0)])
        self.res = res
        self.px = SCENE / res  # scene px per output pixel
        self.weight = SUBSAMPLE ** 2 / self.px ** 2

    def to(self, device: torch.device | str) -> "FrameRenderer":
        """Moves the renderer's tables to ``device`` (where it renders; a no-op if they are there)."""
        if self.offset.device != torch.device(device):
            self.owner, self.offset, self.start = (t.to(device) for t in (self.owner, self.offset, self.start))
        return self

    def points(self, obj_id: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """For objects ``obj_id`` ``[M]``: the owning object ``[Q]`` (index into M) and offsets ``[Q, 2]``."""
        dev = obj_id.device
        self.to(dev)
        lo, hi = self.start[obj_id], self.start[obj_id + 1]
        n = hi - lo
        which = torch.repeat_interleave(torch.arange(len(obj_id), device=dev), n)
        first = torch.repeat_interleave(lo - torch.cumsum(n, 0) + n, n)
        idx = first + torch.arange(int(n.sum()), device=dev)
        return which, self.offset[idx]

    def render(self, obj_id: torch.Tensor, color: torch.Tensor, com: torch.Tensor, rotation: torch.Tensor,
               valid: torch.Tensor | None = None) -> torch.Tensor:
        """Frames ``[B, T, 6, res, res]`` from obj_id, color ``[B, N]``, com ``[B, T, N, 2]`` (px) and rotation
        ``[B, T, N]`` (rad since frame 0); objects with ``valid`` False (padding) are not drawn. An object
        that does not move is splatted once and added to every frame. Rendered on ``com``'s device."""
        B, T, N = rotation.shape
        obj_id, color = obj_id.to(com.device), color.to(com.device)
        valid = torch.ones(B, N, dtype=torch.bool, device=com.device) if valid is None else valid.bool().to(com.device)
        still = ((com - com[:, :1]).abs().amax((1, 3)) == 0) & ((rotation - rotation[:, :1]).abs().amax(1) == 0)
        R = self.res
        moving = self._splat(obj_id, color, com, rotation, valid & ~still).view(B, T, N_CHANNELS, R, R)
        fixed = self._splat(obj_id, color, com[:, :1], rotation[:, :1], valid & still).view(B, 1, N_CHANNELS, R, R)
        return moving.add_(fixed).clamp_(max=1.0)

    def _splat(self, obj_id, color, com, rotation, draw) -> torch.Tensor:
        """Bilinear splat of the objects with ``draw`` ``[B, N]`` into a flat ``[B·T·6·res·res]`` tensor."""
        B, T, N = rotation.shape
        R = self.res
        out = torch.zeros(B * T * N_CHANNELS * R * R, device=com.device)
        bn = draw.reshape(-1).nonzero()[:, 0]  # drawn (b, n), flattened
        if len(bn) == 0:
            return out
        which, off = self.points(obj_id.reshape(-1)[bn])  # [Q], [Q, 2]
        b, n = bn[which] // N, bn[which] % N
        chan = (color.reshape(-1)[bn][which] - 1).clamp(0, N_CHANNELS - 1)
        rot = rotation[b, :, n]  # [Q, T]
        cos, sin = rot.cos(), rot.sin()
        ox, oy = off[:, 0:1], off[:, 1:2]
        x = com[b, :, n, 0] + cos * ox - sin * oy  # [Q, T] px
        y = com[b, :, n, 1] + sin * ox + cos * oy
        u, v = x / self.px - 0.5, y / self.px - 0.5  # continuous output pixel index (centres at integers)
        u0, v0 = u.floor(), v.floor()
        fu, fv = u - u0, v - v0
        u0, v0 = u0.long(), v0.long()
        base = ((b[:, None] * T + torch.arange(T, device=com.device)[None]) * N_CHANNELS + chan[:, None]) * R * R  # [Q, T]
        idx, wts = [], []
        for du, dv, w in ((0, 0, (1 - fu) * (1 - fv)), (1, 0, fu * (1 - fv)), (0, 1, (1 - fu) * fv), (1, 1, fu * fv)):
            uu, vv = u0 + du, v0 + dv
            inside = (uu >= 0) & (uu < R) & (vv >= 0) & (vv < R)
            idx.append((base + vv * R + uu)[inside])
            wts.append(w[inside])
        return out.index_add_(0, torch.cat(idx), torch.cat(wts) * self.weight)


def frames_from_states(renderer: FrameRenderer, q: torch.Tensor, ctx: dict[str, torch.Tensor],
                       extent: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """Frames of state trajectories ``q`` ``[B, T, N, 3]`` (scene units, angle coordinate ρθ; see ``states``)
    with ``ctx`` obj_id, color, theta0 ``[B, N]`` and the objects' extents ρ ``[B, N]``."""
    com = q[..., :2] * SCENE
    rotation = q[..., 2] / extent[:, None] - ctx["theta0"][:, None]
    return renderer.render(ctx["obj_id"], ctx["color"], com, rotation, valid)

