"""Second-order dynamics of eqs. (2)-(4): dq/dt = qd, dqd/dt = F(q, qd) / m, integrated by ``integrate``.

A domain plugs in through a *force model*: an ``nn.Module`` with
``forward(q [B, N, D], qd [B, N, D], ctx) -> F [B, N, D]`` (generalised force: force, and torque where a
domain rotates). ``LearnedSimulator`` divides by the mass (explicit from ``ctx['mass']`` when the domain
knows it, learned otherwise), freezes objects that must not move (``ctx['movable']``), and rolls out.
"""
from __future__ import annotations

import torch
from torch import nn

from .data import Trajectories
from .integrate import IntegratorConfig, odeint


class LearnedSimulator(nn.Module):
    """A force model + an integrator = a differentiable simulator.

    Args:
        force: the domain's force model.
        dims: generalised coordinates per object (D).
        integrator: how to integrate (method, step, tolerance).
        mass: ``"explicit"`` (divide by ``ctx['mass']`` ``[B, N]`` or ``[B, N, D]``) or ``"learned"``
            (one learned positive inverse mass per coordinate, shared by all objects).
    """

    def __init__(self, force: nn.Module, dims: int, integrator: IntegratorConfig, mass: str = "explicit"):
        super().__init__()
        if mass not in ("explicit", "learned"):
            raise ValueError(f"mass must be 'explicit' or 'learned', got {mass!r}")
        self.force, self.dims, self.integrator, self.mass = force, dims, integrator, mass
        if mass == "learned":
            self.log_inv_mass = nn.Parameter(torch.zeros(dims))
        self.last_nfe = 0

    def acceleration(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor],
                     t: torch.Tensor | None = None) -> torch.Tensor:
        """``[B, N, D]`` generalised acceleration; zero for objects that are not movable.

        A force model with ``uses_time = True`` also gets the integration time as ``ctx['t']`` (a scalar,
        relative to ``ctx['t0']`` where the domain keeps one), e.g. to remove objects at set times.
        """
        if getattr(self.force, "uses_time", False):
            ctx = {**ctx, "t": t if t is not None else q.new_zeros(())}
        f = self.force(q, qd, ctx).float()
        if self.mass == "explicit":
            m = ctx["mass"]
            a = f / (m[..., None] if m.dim() == q.dim() - 1 else m)
        else:
            a = f * self.log_inv_mass.exp()
        if "movable" in ctx:
            a = a * ctx["movable"][..., None]
        return a

    def rollout(self, q0: torch.Tensor, qd0: torch.Tensor, ctx: dict[str, torch.Tensor],
                times: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Integrates from ``(q0, qd0)`` ``[B, N, D]`` at ``times[0]`` through ``times`` ``[T]``.

        Decreasing ``times`` integrate backward. Returns ``q, qd`` of shape ``[B, T, N, D]``.
        """
        if q0.shape[-1] != self.dims or q0.shape != qd0.shape:
            raise ValueError(f"expected q0, qd0 of shape [B, N, {self.dims}], got {tuple(q0.shape)}, {tuple(qd0.shape)}")
        if "movable" in ctx:
            qd0 = qd0 * ctx["movable"][..., None]

        def field(t: torch.Tensor, y: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
            q, qd = y
            return qd, self.acceleration(q, qd, ctx, t)

        cfg = self.integrator
        (q, qd), self.last_nfe = odeint(field, (q0, qd0), times, cfg.method, cfg.step_size, cfg.tol)
        return q.transpose(0, 1), qd.transpose(0, 1)  # [B, T, N, D]

    def simulate(self, traj: Trajectories, frames: int | None = None, start: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
        """Rolls out every trajectory of ``traj`` from its true state at frame ``start`` for ``frames`` frames."""
        frames = traj.n_frames - start if frames is None else frames
        times = traj.times(frames) + start * traj.dt
        return self.rollout(traj.q[:, start], traj.qd[:, start], traj.ctx, times)
