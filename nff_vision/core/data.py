"""Trajectories in generalised coordinates, and the training segments cut from them."""
from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping

import torch


@dataclasses.dataclass
class Trajectories:
    """A batch of ragged trajectories, padded.

    Attributes:
        q: ``[S, T, N, D]`` generalised positions (e.g. x, y, z; or x, y, angle).
        qd: ``[S, T, N, D]`` their time derivatives.
        length: ``[S]`` number of valid frames of each trajectory.
        valid: ``[S, N]`` bool, real (non-padding) objects.
        dt: time between frames.
        ctx: per-trajectory constants a domain needs, each ``[S, ...]`` (masses, static flags, ...).
    """

    q: torch.Tensor
    qd: torch.Tensor
    length: torch.Tensor
    valid: torch.Tensor
    dt: float
    ctx: dict[str, torch.Tensor] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        S, T, N, D = self.q.shape
        if self.qd.shape != self.q.shape:
            raise ValueError(f"qd shape {tuple(self.qd.shape)} != q shape {tuple(self.q.shape)}")
        if self.length.shape != (S,) or self.valid.shape != (S, N):
            raise ValueError(f"length must be [{S}] and valid [{S}, {N}]; got {tuple(self.length.shape)}, {tuple(self.valid.shape)}")
        for k, v in self.ctx.items():
            if v.shape[0] != S:
                raise ValueError(f"ctx[{k!r}] has leading size {v.shape[0]}, expected {S}")

    def __len__(self) -> int:
        return self.q.shape[0]

    @property
    def n_frames(self) -> int:
        return self.q.shape[1]

    def select(self, idx: torch.Tensor | slice) -> "Trajectories":
        return Trajectories(self.q[idx], self.qd[idx], self.length[idx], self.valid[idx], self.dt,
                            {k: v[idx] for k, v in self.ctx.items()})

    def compact(self) -> "Trajectories":
        """The same trajectories without the trailing object slots that are padding in all of them.

        Per-object ctx fields (``[S, N, ...]``) are cut too, per-pair ones (``[S, N, N, ...]``) on both axes.
        Losses and forces ignore padding, so nothing changes but the cost: a batch of small scenes no longer
        pays for the largest scene's padding.
        """
        N = self.q.shape[2]
        used = self.valid.any(0).nonzero()
        n = int(used[-1]) + 1 if len(used) else 1
        if n == N:
            return self
        def cut(v: torch.Tensor) -> torch.Tensor:
            if v.dim() >= 3 and v.shape[1] == v.shape[2] == N:  # per pair of objects
                return v[:, :n, :n]
            return v[:, :n] if v.dim() >= 2 and v.shape[1] == N else v

        ctx = {k: cut(v) for k, v in self.ctx.items()}
        return Trajectories(self.q[:, :, :n], self.qd[:, :, :n], self.length, self.valid[:, :n], self.dt, ctx)

    def truncate(self, frames: int) -> "Trajectories":
        """The first ``frames`` frames of every trajectory."""
        return Trajectories(self.q[:, :frames], self.qd[:, :frames], self.length.clamp(max=frames), self.valid,
                            self.dt, dict(self.ctx))

    def every(self, k: int) -> "Trajectories":
        """Every ``k``-th frame (frames 0, k, 2k, ...; ``dt`` times ``k``; copied, so the full frames can be
        freed); a trajectory keeps the thinned frames that fall within its valid ones."""
        if not isinstance(k, int) or k < 1:
            raise ValueError(f"frame step must be a positive integer, got {k!r}")
        if k == 1:
            return self
        length = torch.div(self.length - 1, k, rounding_mode="floor") + 1  # a length of 0 stays 0
        return Trajectories(self.q[:, ::k].contiguous(), self.qd[:, ::k].contiguous(), length, self.valid,
                            self.dt * k, dict(self.ctx))

    def to(self, device: torch.device | str) -> "Trajectories":
        return Trajectories(self.q.to(device), self.qd.to(device), self.length.to(device), self.valid.to(device),
                            self.dt, {k: v.to(device) for k, v in self.ctx.items()})

    def times(self, frames: int | None = None) -> torch.Tensor:
        """``[T]`` frame times ``0, dt, 2 dt, ...`` (exactly ``dt`` apart)."""
        frames = self.n_frames if frames is None else frames
        return torch.arange(frames, dtype=self.q.dtype, device=self.q.device) * self.dt

    def constant_velocity(self) -> torch.Tensor:
        """``[S, T, N, D]`` the no-model baseline of every domain: each object carried on from its frame-0 state
        at its frame-0 velocity (objects that start at rest stay where they are)."""
        return self.q[:, :1] + self.times()[None, :, None, None] * self.qd[:, :1]


class Windows:
    """Every window of ``frames`` consecutive valid frames of ``traj`` (starts ``stride`` apart), cut lazily.

    A trajectory of length L gives ``(L - frames) // stride + 1`` windows. Only each window's trajectory and
    first frame are stored; ``select`` gathers the frames of the windows it is asked for, so an epoch over a
    large dataset costs the trajectories' memory, not the windows' (which overlap). ``ctx`` reads per window
    (``ctx['t0']``, the time of frame 0 where a domain keeps one, moves to each window's start).
    """

    def __init__(self, traj: Trajectories, frames: int, stride: int = 1):
        if frames < 2:
            raise ValueError(f"a training segment needs at least 2 frames, got {frames}")
        if stride < 1:
            raise ValueError(f"segment stride must be >= 1 frame, got {stride}")
        T = traj.n_frames
        if T < frames:
            raise ValueError(f"trajectories have {T} frames, fewer than the segment length {frames}")
        starts = torch.arange(0, T - frames + 1, stride, device=traj.q.device)  # [K]
        keep = starts[None, :] + frames <= traj.length[:, None]  # [S, K]
        source, k_idx = keep.nonzero(as_tuple=True)
        self.traj, self.frames = traj, frames
        self.source = source  # [W] the trajectory of each window
        self.start = starts[k_idx]  # [W] its first frame
        self.ctx = WindowContext(self)

    def __len__(self) -> int:
        return len(self.source)

    def select(self, idx: torch.Tensor | slice) -> Trajectories:
        """The windows ``idx`` as ``[B, frames, N, D]`` trajectories."""
        src, start = self.source[idx], self.start[idx]
        t_idx = start[:, None] + torch.arange(self.frames, device=start.device)  # [B, frames]
        tr = self.traj
        length = torch.full((len(src),), self.frames, dtype=tr.length.dtype, device=tr.q.device)
        ctx = {k: self.ctx.field(k, src, start) for k in tr.ctx}
        return Trajectories(tr.q[src[:, None], t_idx], tr.qd[src[:, None], t_idx], length, tr.valid[src],
                            tr.dt, ctx)

    def to(self, device: torch.device | str) -> "Windows":
        out = copy.copy(self)
        out.traj, out.source, out.start = self.traj.to(device), self.source.to(device), self.start.to(device)
        out.ctx = WindowContext(out)
        return out


class WindowContext(Mapping):
    """``Windows.ctx``: each context field of the trajectories, read per window when asked for."""

    def __init__(self, windows: Windows):
        self.windows = windows

    def field(self, key: str, source: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
        tr = self.windows.traj
        v = tr.ctx[key][source]
        if key == "t0":  # the time of each window's first frame, for forces that depend on absolute time
            v = v + start.to(v.dtype) * tr.dt
        return v

    def __getitem__(self, key: str) -> torch.Tensor:
        return self.field(key, self.windows.source, self.windows.start)

    def __iter__(self):
        return iter(self.windows.traj.ctx)

    def __len__(self) -> int:
        return len(self.windows.traj.ctx)


def segments(traj: Trajectories, frames: int, stride: int = 1) -> Trajectories:
    """Every window of ``frames`` consecutive valid frames (starts ``stride`` apart), as trajectories: the
    ``Windows`` of ``traj``, all gathered."""
    windows = Windows(traj, frames, stride)
    return windows.select(slice(None))
