"""ODE integrators over tuples of tensors. They know nothing of physics.

``odeint(func, y0, t, method=...)`` integrates ``dy/dt = func(t, y)`` where ``y`` is a tuple of tensors and
returns every state at the output times ``t`` (``[T]``, increasing for forward or decreasing for
time-reversed integration; the same code path serves both). Fixed-grid methods take ``step_size`` and
split every output interval into ``ceil(|dt| / step_size)`` equal substeps (up to a relative rounding of
1e-4, so that float32 frame times 0.1 apart get exactly one step of 0.1, not sometimes two); ``adaptive`` uses torchdiffeq's
dopri5 with ``rtol = atol = tol``. ``verlet`` (velocity Verlet, order 2, one evaluation per step) is for
states ``(x, dx/dt)`` of a second-order system; it is symplectic when the acceleration depends on x only.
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
NORMS = ("all", "each")


def worst_member_rms(state: State) -> torch.Tensor:
    """The largest RMS of any batch member (dim 0) in any tensor of ``state``: the ``each`` error norm."""
    return torch.stack([y.reshape(y.shape[0], -1).pow(2).mean(1).sqrt().max() if y.dim() else y.abs()
                        for y in state]).max()


@dataclasses.dataclass
class IntegratorConfig:
    """How a learned system is integrated. Paper default (N-body, Table 2 main column): Euler at 1e-3."""

    method: str = "euler"
    step_size: float = 1e-3
    tol: float = 1e-5  # adaptive only: rtol = atol
    # adaptive only: the error a step is accepted on. "all": the RMS over the whole batch (torchdiffeq's
    # default), so one stiff member's error is diluted by the others; "each": the worst batch member's RMS
    # (dim 0 of every state tensor), so every member is held to ``tol`` as if integrated alone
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
) -> tuple[State, int]:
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
        import torchdiffeq

        check_norm(norm)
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
