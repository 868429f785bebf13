"""ODE integrators over tuples of tensors. They know nothing of physics.

``odeint(func, y0, t, method=...)`` integrates ``dy/dt = func(t, y)`` where ``y`` is a tuple of tensors and
returns every state at the output times ``t`` (``[T]``, increasing for forward or decreasing for
time-reversed integration; the same code path serves both). Fixed-grid methods take ``step_size`` and
split every output interval into ``ceil(|dt| / step_size)`` equal substeps (up to a relative rounding of
1e-4, so that float32 frame times 0.1 apart get exactly one step of 0.1, not sometimes two); ``adaptive`` uses torchdiffeq's
dopri5 with ``rtol = atol = tol``, one step size for the whole batch, or (norm ``own``, ``odeint_own_steps``)
Dormand-Prince 5(4) with a step size of each batch member's own. ``verlet`` (velocity Verlet, order 2, one
evaluation per step) is for states ``(x, dx/dt)`` of a second-order system; it is symplectic when the
acceleration depends on x only.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable, Sequence

import torch

State = tuple[torch.Tensor, ...]
VectorField = Callable[[torch.Tensor, State], State]


@dataclasses.dataclass(frozen=True)
class Tableau:
    """Explicit Runge-Kutta tableau: ``c`` nodes, ``a`` lower-triangular rows, ``b`` weights."""

    order: int
    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]


FIXED_GRID: dict[str, Tableau] = {
    "euler": Tableau(1, (0.0,), ((),), (1.0,)),
    "midpoint": Tableau(2, (0.0, 0.5), ((), (0.5,)), (0.0, 1.0)),
    "heun3": Tableau(3, (0.0, 1 / 3, 2 / 3), ((), (1 / 3,), (0.0, 2 / 3)), (0.25, 0.0, 0.75)),
    "rk4": Tableau(4, (0.0, 0.5, 0.5, 1.0), ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), (1 / 6, 1 / 3, 1 / 3, 1 / 6)),
}
SECOND_ORDER = ("verlet",)
METHODS = (*FIXED_GRID, *SECOND_ORDER, "adaptive")
NORMS = ("all", "each", "own")


def member_rms(x: torch.Tensor) -> torch.Tensor:
    """``[B]`` the RMS of each batch member (dim 0) of ``x``."""
    return x.reshape(x.shape[0], -1).pow(2).mean(1).sqrt()


def worst_member_rms(state: State) -> torch.Tensor:
    """The largest RMS of any batch member (dim 0) in any tensor of ``state``: the ``each`` error norm."""
    return torch.stack([member_rms(y).max() if y.dim() else y.abs() for y in state]).max()


@dataclasses.dataclass
class IntegratorConfig:
    """How a learned system is integrated. Paper default (N-body, Table 2 main column): Euler at 1e-3."""

    method: str = "euler"
    step_size: float = 1e-3
    tol: float = 1e-5  # adaptive only: rtol = atol
    # adaptive only: the error a step is accepted on. "all": the RMS over the whole batch (torchdiffeq's
    # default), so one stiff member's error is diluted by the others; "each": the worst batch member's RMS
    # (dim 0 of every state tensor), so every member is held to ``tol`` as if integrated alone; "own": every
    # member takes its own steps, accepted on its own RMS (``odeint_own_steps``): each is integrated as if
    # alone, and a stiff member no longer sets the step of the whole batch
    norm: str = "all"

    def __post_init__(self) -> None:
        check_method(self.method)
        if self.method != "adaptive" and not self.step_size > 0:
            raise ValueError(f"integrator step_size must be > 0, got {self.step_size}")
        check_norm(self.norm)

    @classmethod
    def parse(cls, spec: str) -> "IntegratorConfig":
        """``"METHOD[:STEP]"``, e.g. ``"verlet:0.02"``; for ``adaptive`` the number is the tolerance, then
        optionally the error norm (``"adaptive:1e-6"``, ``"adaptive:1e-6:each"``; bare ``"adaptive"`` keeps the
        defaults). A bad spec is named in the error."""
        name, _, num = spec.partition(":")
        num, _, norm = num.partition(":")
        try:
            if norm and name != "adaptive":
                raise ValueError("only the adaptive method takes an error norm")
            if not num:
                return cls(name)
            value = float(num)
            if name == "adaptive":
                if not value > 0:
                    raise ValueError(f"the adaptive tolerance must be > 0, got {value}")
                return cls(name, tol=value, norm=norm or "all")
            return cls(name, value)
        except ValueError as e:
            raise ValueError(f"integrator {spec!r}: {e} (form METHOD[:STEP] or adaptive[:TOL[:NORM]], e.g. verlet:0.05)") from e


def check_method(method: str) -> None:
    if method not in METHODS:
        raise ValueError(f"unknown integration method {method!r}; valid methods: {list(METHODS)}")


def check_norm(norm: str) -> None:
    if norm not in NORMS:
        raise ValueError(f"unknown error norm {norm!r}; valid: {list(NORMS)}")


class CountingField:
    """Wraps a vector field and counts its evaluations (``nfe``)."""

    def __init__(self, func: VectorField):
        self.func, self.nfe = func, 0

    def __call__(self, t: torch.Tensor, y: State) -> State:
        self.nfe += 1
        return self.func(t, y)


def rk_step(func: VectorField, tableau: Tableau, t: torch.Tensor, y: State, h: torch.Tensor) -> State:
    """One explicit Runge-Kutta step of signed size ``h``."""
    ks: list[State] = []
    for c, row in zip(tableau.c, tableau.a):
        yi = y
        if row:
            yi = tuple(
                yc + h * sum(a * k[j] for a, k in zip(row, ks) if a != 0.0) for j, yc in enumerate(y)
            )
        ks.append(func(t + c * h, yi))
    return tuple(yc + h * sum(b * k[j] for b, k in zip(tableau.b, ks) if b != 0.0) for j, yc in enumerate(y))


def verlet_step(func: VectorField, t: torch.Tensor, y: State, h: torch.Tensor,
                accel: torch.Tensor | None) -> tuple[State, torch.Tensor]:
    """One kick-drift-kick step for ``y = (x, v)``; ``accel`` at ``(t, y)`` is reused from the last step."""
    x, v = y
    if accel is None:
        accel = func(t, y)[1]
    v_half = v + 0.5 * h * accel
    x1 = x + h * v_half
    accel1 = func(t + h, (x1, v_half))[1]
    return (x1, v_half + 0.5 * h * accel1), accel1


def odeint(
    func: VectorField,
    y0: Sequence[torch.Tensor],
    t: torch.Tensor,
    method: str = "euler",
    step_size: float | None = None,
    tol: float = 1e-5,
    norm: str = "all",
    project: Callable[[State, torch.Tensor], State] | None = None,
    func_of: Callable[[torch.Tensor], VectorField] | None = None,
) -> tuple[State, int | float]:
    """Integrates ``func`` from ``y0`` at ``t[0]`` and returns (states at every ``t`` stacked on dim 0, nfe).

    Args:
        func: ``f(t, y) -> dy/dt`` with ``y`` a tuple of tensors.
        y0: initial state, a tuple of tensors of any shapes.
        t: ``[T]`` output times, strictly monotone (decreasing integrates backward in time).
        method: one of ``METHODS``.
        step_size: substep length for fixed-grid methods.
        tol: relative and absolute tolerance of the adaptive method.
        norm: the adaptive method's error norm, ``"all"`` or ``"each"`` (``IntegratorConfig.norm``).
        project: ``project(y, h)`` applied to the state after every substep of length ``h`` (a constraint
            projection); fixed-grid methods only. Velocity Verlet keeps the acceleration it computed before
            the projection for its next half kick.
        func_of: ``func_of(idx)``, the vector field of the batch members ``idx`` ``[A]`` alone (dim 0 of every
            state tensor); needed by the norm ``own`` (``odeint_own_steps``), whose ``nfe`` is per member.

    Returns:
        ``(ys, nfe)``: ``ys[j]`` is ``[T, *y0[j].shape]``; ``nfe`` counts vector-field evaluations.
    """
    check_method(method)
    y0 = tuple(y0)
    if t.dim() != 1 or t.numel() < 1:
        raise ValueError(f"t must be a 1-D tensor of output times, got shape {tuple(t.shape)}")
    diffs = t[1:] - t[:-1]
    if t.numel() > 1 and not (bool((diffs > 0).all()) or bool((diffs < 0).all())):
        raise ValueError("t must be strictly increasing or strictly decreasing")
    counted = CountingField(func)
    if method == "adaptive":
        if project is not None:
            raise ValueError("a constraint projection needs a fixed-grid method; the adaptive one has no steps "
                             "of its own to project after")
        check_norm(norm)
        if norm == "own":
            if func_of is None:
                raise ValueError("the error norm 'own' steps every batch member on its own: it needs func_of, the "
                                 "vector field of a subset of members")
            return odeint_own_steps(func_of, y0, t, tol)
        import torchdiffeq

        options = {"norm": worst_member_rms} if norm == "each" else None
        ys = torchdiffeq.odeint(counted, y0, t, method="dopri5", rtol=tol, atol=tol, options=options)
        return tuple(ys), counted.nfe
    if step_size is None or not step_size > 0:
        raise ValueError(f"method {method!r} needs a step_size > 0, got {step_size}")
    if method in SECOND_ORDER and len(y0) != 2:
        raise ValueError(f"method {method!r} integrates states (x, dx/dt); got a state of {len(y0)} tensors")
    out = [[y] for y in y0]
    y, accel = y0, None
    for k in range(t.numel() - 1):
        span = float(t[k + 1] - t[k])
        ratio = abs(span) / step_size
        n = max(1, math.ceil(ratio * (1 - 1e-4)))  # float32 times: 0.1 - 0.0 may read 0.10000002
        h = t.new_tensor(span / n)
        tk = t[k]
        for i in range(n):
            if method == "verlet":
                y, accel = verlet_step(counted, tk + i * h, y, h, accel)
            else:
                y = rk_step(counted, FIXED_GRID[method], tk + i * h, y, h)
            if project is not None:
                y = project(y, h)
        for j, yj in enumerate(y):
            out[j].append(yj)
    return tuple(torch.stack(o) for o in out), counted.nfe


# Dormand-Prince 5(4) (the tableau of dopri5; the field is autonomous here, so the nodes are not needed): stages,
# 5th-order weights (also the 7th stage's row, so the last stage of an accepted step is the first of the next)
# and their difference from the 4th-order ones
DP_A = ((), (1 / 5,), (3 / 40, 9 / 40), (44 / 45, -56 / 15, 32 / 9),
        (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
        (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
        (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84))
DP_B = DP_A[6] + (0.0,)
DP_E = (35 / 384 - 5179 / 57600, 0.0, 500 / 1113 - 7571 / 16695, 125 / 192 - 393 / 640,
        -2187 / 6784 + 92097 / 339200, 11 / 84 - 187 / 2100, -1 / 40)
# the state at the middle of a step from its stages (Shampine's continuous extension of Dormand-Prince)
DP_MID = (6025192743 / 30085553152 / 2, 0.0, 51252292925 / 65400821598 / 2, -2691868925 / 45128329728 / 2,
          187940372067 / 1594534317056 / 2, -1776094331 / 19743644256 / 2, 11237099 / 235043384 / 2)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0  # the step controller's, as torchdiffeq's dopri5


def member_norm(state: State) -> torch.Tensor:
    """``[B]`` each member's largest RMS over the tensors of ``state``."""
    return torch.stack([member_rms(y) for y in state]).amax(0)


def per_member(h: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """``h`` ``[B]`` shaped to broadcast against ``y`` ``[B, ...]``."""
    return h.reshape(-1, *([1] * (y.dim() - 1)))


def initial_step(func: VectorField, t0: torch.Tensor, y0: State, f0: State, tol: float, direction: float
                 ) -> torch.Tensor:
    """``[B]`` Hairer's starting step (Solving ODEs I, II.4) per member, signed by ``direction``."""
    scale = tuple(tol + tol * y.abs() for y in y0)
    d0 = member_norm(tuple(y / s for y, s in zip(y0, scale)))
    d1 = member_norm(tuple(f / s for f, s in zip(f0, scale)))
    h0 = torch.where((d0 < 1e-5) | (d1 < 1e-5), torch.full_like(d0, 1e-6), 0.01 * d0 / d1.clamp(min=1e-30))
    y1 = tuple(y + direction * per_member(h0, y) * f for y, f in zip(y0, f0))
    f1 = func(t0 + direction * h0[0], y1)
    d2 = member_norm(tuple((a - b) / s for a, b, s in zip(f1, f0, scale))) / h0
    big = torch.maximum(d1, d2)
    h1 = torch.where(big <= 1e-15, torch.maximum(torch.full_like(h0, 1e-6), h0 * 1e-3),
                     (0.01 / big.clamp(min=1e-30)) ** (1 / 5))
    return direction * torch.minimum(100 * h0, h1)


def quartic(y0: torch.Tensor, y1: torch.Tensor, y_mid: torch.Tensor, f0: torch.Tensor, f1: torch.Tensor,
            h: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """The quartic through ``y0``, ``y_mid``, ``y1`` at ``x`` = 0, 1/2, 1 with slopes ``h f0`` and ``h f1`` at
    the ends (a step's dense output), at ``x`` ``[A]`` (the fraction of the step ``h``, broadcast per member)."""
    h, x = per_member(h, y0), per_member(x, y0)
    a = 2 * h * (f1 - f0) - 8 * (y1 + y0) + 16 * y_mid
    b = h * (5 * f0 - 3 * f1) + 18 * y0 + 14 * y1 - 32 * y_mid
    c = h * (f1 - 4 * f0) - 11 * y0 - 5 * y1 + 16 * y_mid
    return (((a * x + b) * x + c) * x + h * f0) * x + y0


def combine(y: State, h: torch.Tensor, weights: Sequence[float], ks: Sequence[State]) -> State:
    """``y + h * sum_i w_i k_i`` per tensor of the state, ``h`` ``[A]`` per member."""
    return tuple(yc + per_member(h, yc) * sum(w * k[j] for w, k in zip(weights, ks) if w != 0.0)
                 for j, yc in enumerate(y))


def odeint_own_steps(func_of: Callable[[torch.Tensor], VectorField], y0: Sequence[torch.Tensor], t: torch.Tensor,
                     tol: float) -> tuple[State, float]:
    """Dormand-Prince 5(4) in which every batch member (dim 0 of each tensor of ``y0``) takes its own
    adaptive steps, accepted on its own error (RMS of ``err / (tol + tol * max(|y|, |y_new|))`` at most 1),
    with dopri5's step controller; the states at the output times ``t`` ``[T]`` come from each step's dense
    output (``quartic``), as torchdiffeq's dopri5 gives them. ``func_of(idx)`` is the vector field of the
    members ``idx`` ``[A]`` (``f(t, y)`` of their states; it must not depend on ``t``, which differs between
    members). Each iteration steps every member not yet past the last output time at once, so a stiff member
    costs its own steps, not the whole batch's.

    Returns ``(ys, nfe)``, ``ys[j]`` of shape ``[T, *y0[j].shape]`` and ``nfe`` the evaluations per member
    (member evaluations divided by the batch size: what one evaluation of the whole batch counts as).
    """
    y = tuple(y0)
    B, T = y[0].shape[0], t.numel()
    if any(v.dim() == 0 or v.shape[0] != B for v in y):
        raise ValueError("per-member steps need every state tensor to have the batch as its first dim")
    out = [v.new_empty((T, *v.shape)) for v in y]
    for o, v in zip(out, y):
        o[0] = v
    if T < 2:
        return tuple(out), 0.0
    times = t.double()
    direction = 1.0 if float(times[1] - times[0]) > 0 else -1.0
    every = torch.arange(B, device=y[0].device)
    whole = func_of(every)
    k1 = whole(t[0], y)
    h = initial_step(whole, t[0], y, k1, tol, direction)
    evals = 2 * B
    now = torch.full((B,), float(times[0]), dtype=torch.float64, device=y[0].device)
    nxt = torch.ones(B, dtype=torch.long, device=y[0].device)  # each member's next output time
    while bool((nxt < T).any()):
        idx = every[nxt < T]
        f = func_of(idx)
        ya, ka, step = tuple(v[idx] for v in y), tuple(v[idx] for v in k1), h[idx]
        ks = [ka]
        for row in DP_A[1:]:
            ks.append(f(t[0], combine(ya, step, row, ks)))
        evals += 6 * len(idx)
        y_new = combine(ya, step, DP_B, ks)
        err = combine(tuple(torch.zeros_like(v) for v in ya), step, DP_E, ks)
        ratio = member_norm(tuple(e / (tol + tol * torch.maximum(a.abs(), b.abs())) for e, a, b in zip(err, ya, y_new)))
        finite = torch.isfinite(ratio)
        ok = (ratio <= 1) | ~finite  # a member that went non-finite stays so (as at a fixed step): no retry
        factor = (SAFETY * ratio.clamp(min=1e-10) ** (-1 / 5)).clamp(MIN_FACTOR, MAX_FACTOR)
        factor = torch.where(ok, factor, factor.clamp(max=1.0))
        h[idx] = step * torch.where(finite, factor, torch.ones_like(factor))
        if not bool(ok.any()):
            continue
        lost = ok & ~(finite & torch.isfinite(step))  # diverged: every later output of the member is NaN
        if bool(lost.any()):
            gone = idx[lost]
            for o in out:
                o[:, gone] = torch.where(torch.arange(T, device=o.device).view(-1, *([1] * (o.dim() - 1))) >=
                                         nxt[gone].view(1, -1, *([1] * (o.dim() - 2))), float("nan"), o[:, gone])
            nxt[gone] = T
            ok = ok & ~lost
            if not bool(ok.any()):
                continue
        acc, step, t_old = idx[ok], step[ok], now[idx[ok]]
        t_new = t_old + step.double()
        y_mid = combine(tuple(v[ok] for v in ya), step, DP_MID, [tuple(v[ok] for v in k) for k in ks])
        parts = [tuple(v[ok] for v in ya), tuple(v[ok] for v in y_new), y_mid, tuple(v[ok] for v in ka),
                 tuple(v[ok] for v in ks[-1])]
        while True:  # every output time this step passed
            j = nxt[acc]
            due = (j < T) & ((times[j.clamp(max=T - 1)] - t_new) * direction <= 0)
            if not bool(due.any()):
                break
            x = ((times[j[due]] - t_old[due]) / step[due].double()).to(step.dtype)
            for o, (y0_, y1_, ym_, f0_, f1_) in zip(out, zip(*parts)):
                o[j[due], acc[due]] = quartic(y0_[due], y1_[due], ym_[due], f0_[due], f1_[due], step[due], x)
            nxt[acc[due]] += 1
        y = tuple(v.index_copy(0, acc, vn[ok]) for v, vn in zip(y, y_new))
        k1 = tuple(v.index_copy(0, acc, kn[ok]) for v, kn in zip(k1, ks[-1]))
        now[acc] = t_new
    return tuple(out), evals / B
