"""Simulators: a model that rolls states ``(q, qd)`` forward from a first frame.

Every model the trainer, the metrics and the planners see is a ``Simulator``:
``rollout(q0, qd0, ctx, times) -> (q, qd)`` of shape ``[B, T, N, D]``. Two kinds exist:

- ``LearnedSimulator`` (NFF and the other ODE models): second-order dynamics of eqs. (2)-(4),
  dq/dt = qd, dqd/dt = F(q, qd) / m, integrated by ``integrate``. A domain plugs in through a *force
  model*: an ``nn.Module`` with ``forward(q [B, N, D], qd [B, N, D], ctx) -> F [B, N, D]`` (generalised
  force: force, and torque where a domain rotates). The simulator divides by the mass (explicit from
  ``ctx['mass']``, learned, or none for models that predict accelerations), freezes objects that must not
  move (``ctx['movable']``), and integrates forward or backward in time. A force model may also define
  ``prepare(ctx) -> ctx``, called once per rollout, to compute what stays fixed during it (N-body: the
  branch network over the masses) instead of at every force evaluation. A force model whose
  ``projects`` is True also defines ``project(q, qd, ctx, h) -> (q, qd)``, applied after every step (of
  length ``h``) of a fixed-grid integrator: constraints the forces alone do not keep (PHYRE: objects must
  not pass through each other; bodies that stay slow come to rest).
- ``DiscreteSimulator`` (Interaction Network, GCN, EGNN, SlotFormer: the paper's "w/o ODE" models): a
  learned map from the state at one frame to the state a fixed step later, applied autoregressively. It
  has no time-reversed form.
"""
from __future__ import annotations

import torch
from torch import nn

from .data import Trajectories
from .integrate import IntegratorConfig, odeint


class Simulator(nn.Module):
    """Base of every dynamics model: ``rollout`` from a state, and ``simulate`` from a trajectory's frame."""

    def rollout(self, q0: torch.Tensor, qd0: torch.Tensor, ctx: dict[str, torch.Tensor],
                times: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def simulate(self, traj: Trajectories, frames: int | None = None, start: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
        """Rolls out every trajectory of ``traj`` from its true state at frame ``start`` for ``frames`` frames."""
        frames = traj.n_frames - start if frames is None else frames
        times = traj.times(frames) + start * traj.dt
        return self.rollout(traj.q[:, start], traj.qd[:, start], traj.ctx, times)


class LearnedSimulator(Simulator):
    """A force model + an integrator = a differentiable simulator.

    Args:
        force: the domain's force model.
        dims: generalised coordinates per object (D).
        integrator: how to integrate (method, step, tolerance).
        mass: ``"explicit"`` (divide by ``ctx['mass']`` ``[B, N]`` or ``[B, N, D]``), ``"learned"``
            (one learned positive inverse mass per coordinate, shared by all objects) or ``"none"`` (the
            force model returns accelerations, as the baselines SEGNO and GraphODE do).
    """

    # whether every context tensor of a batch member lies on dim 0 (``member_context``), as per-member steps need
    splits_by_member = True

    def __init__(self, force: nn.Module, dims: int, integrator: IntegratorConfig, mass: str = "explicit"):
        super().__init__()
        if mass not in ("explicit", "learned", "none"):
            raise ValueError(f"mass must be 'explicit', 'learned' or 'none', got {mass!r}")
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
        elif self.mass == "learned":
            a = f * self.log_inv_mass.exp()
        else:
            a = f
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
        if hasattr(self.force, "prepare"):
            ctx = self.force.prepare(ctx)

        def field(t: torch.Tensor, y: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
            q, qd = y
            return qd, self.acceleration(q, qd, ctx, t)

        project = None
        if getattr(self.force, "projects", False):
            movable = ctx["movable"][..., None] if "movable" in ctx else None

            def project(y: tuple[torch.Tensor, torch.Tensor], h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
                q1, qd1 = self.force.project(y[0], y[1], ctx, h)
                if movable is not None:  # objects that must not move keep their state
                    q1, qd1 = torch.where(movable > 0, q1, y[0]), torch.where(movable > 0, qd1, y[1])
                return q1, qd1

        cfg = self.integrator
        func_of = None
        if cfg.method == "adaptive" and cfg.norm == "own":
            if getattr(self.force, "uses_time", False) or not self.splits_by_member:
                raise ValueError(f"integrator norm 'own' (a step size per batch member) needs a force that does not "
                                 f"depend on time and a context split by batch member; {type(self).__name__} has "
                                 "not (use norm 'each')")

            def func_of(idx: torch.Tensor):
                sub = member_context(ctx, idx, q0.shape[0])
                return lambda t, y: (y[1], self.acceleration(y[0], y[1], sub, t))

        (q, qd), self.last_nfe = odeint(field, (q0, qd0), times, cfg.method, cfg.step_size, cfg.tol, cfg.norm,
                                        project, func_of)
        return q.transpose(0, 1), qd.transpose(0, 1)  # [B, T, N, D]


def member_context(ctx: dict[str, torch.Tensor], idx: torch.Tensor, batch: int) -> dict[str, torch.Tensor]:
    """The context of the batch members ``idx`` ``[A]``: every tensor whose first dim is the batch (``batch``)
    indexed by them, anything else as it is."""
    return {k: v[idx] if torch.is_tensor(v) and v.dim() > 0 and v.shape[0] == batch else v for k, v in ctx.items()}


class DiscreteSimulator(Simulator):
    """A learned state transition applied ``substeps`` times per output interval (no ODE).

    Args:
        transition: ``nn.Module`` with ``forward(q, qd, ctx, h) -> (q_next, qd_next)`` ``[B, N, D]``, the state
            ``h`` later (``h`` a float, the substep). With ``uses_time = True`` it also gets the time of the
            state it steps as ``ctx['t']`` (as ``LearnedSimulator`` passes it to a force model).
        dims: generalised coordinates per object (D).
        substeps: transitions per output interval (the paper's "w/o ODE" model steps at 5e-3, i.e. 20 per
            N-body frame; 1 = one transition per frame).
    """

    def __init__(self, transition: nn.Module, dims: int, substeps: int = 1):
        super().__init__()
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.transition, self.dims, self.substeps = transition, dims, substeps
        self.last_nfe = 0

    def rollout(self, q0: torch.Tensor, qd0: torch.Tensor, ctx: dict[str, torch.Tensor],
                times: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Steps from ``(q0, qd0)`` ``[B, N, D]`` through increasing, evenly spaced ``times`` ``[T]``.

        Returns ``q, qd`` of shape ``[B, T, N, D]``.
        """
        if q0.shape[-1] != self.dims or q0.shape != qd0.shape:
            raise ValueError(f"expected q0, qd0 of shape [B, N, {self.dims}], got {tuple(q0.shape)}, {tuple(qd0.shape)}")
        diffs = times[1:] - times[:-1]
        if len(diffs) and not bool((diffs > 0).all()):
            raise ValueError("a discrete transition model only steps forward in time (times must increase); "
                             "plan it by gradient optimisation, not backward integration")
        if len(diffs) and float(diffs.max() - diffs.min()) > 1e-3 * float(diffs.abs().max()):
            raise ValueError("a discrete transition model needs evenly spaced output times")
        movable = ctx["movable"][..., None] if "movable" in ctx else None
        q = q0
        qd = qd0 if movable is None else qd0 * movable
        qs, qds = [q], [qd]
        h = float(diffs[0]) / self.substeps if len(diffs) else 0.0
        timed = getattr(self.transition, "uses_time", False)
        for k in range(len(diffs) * self.substeps):
            step_ctx = {**ctx, "t": times[0] + k * h} if timed else ctx  # the time of the state being stepped
            q1, qd1 = self.transition(q, qd, step_ctx, h)
            if movable is not None:  # objects that must not move keep their state
                q1, qd1 = torch.where(movable > 0, q1, q), torch.where(movable > 0, qd1, qd)
            q, qd = q1.float(), qd1.float()
            qs.append(q)
            qds.append(qd)
        self.last_nfe = len(diffs) * self.substeps
        return torch.stack(qs[::self.substeps], 1), torch.stack(qds[::self.substeps], 1)  # [B, T, N, D]
