"""Hard contact between 2-D rigid bodies by impulses: a rigid-body engine's contact solver, as tensor ops.

A contact ``c`` joins body ``a[c]`` and body ``b[c]`` (``b = -1``: the immovable world) at a point whose
offsets from the two centres of mass are ``r_a``, ``r_b`` ``[C, 2]``, with the unit normal ``n`` ``[C, 2]``
pointing from ``b`` towards ``a``. ``velocity_impulses`` finds, for every contact at once, a normal impulse
``j_n >= 0`` and a friction impulse ``|j_t| <= mu j_n`` that act equally and oppositely on the two bodies *at
the contact point* — so a load pushes its support down and turns it about its centre, and a body resting off
centre tips — such that the contact stops closing (it opens at ``restitution`` times its closing speed).
``position_impulses`` does the same for overlap (pseudo-impulses that move and turn the bodies apart).

It is the sequential-impulse method of rigid-body engines (Catto, GDC 2005/2006; Box2D's contact solver):
impulses accumulated over iterations and clamped as accumulated sums. The one difference is the order:
every contact is solved at once from the same velocities (Jacobi, not Gauss-Seidel), each body's share
divided among the contacts that touch it, which keeps it a few batched tensor operations and
differentiable end to end, at the price of more iterations for the same accuracy.

Units are the caller's; ``inv_m`` and ``inv_i`` are per body (``0`` for a body that must not move).
"""
from __future__ import annotations

import torch


def cross(r: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``[...]`` the 2-D cross product ``r x v`` of ``[..., 2]`` vectors."""
    return r[..., 0] * v[..., 1] - r[..., 1] * v[..., 0]


def spin(w: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """``[..., 2]`` the velocity ``w x r`` of a point at offset ``r`` ``[..., 2]`` on a body turning at ``w`` ``[...]``."""
    return w[..., None] * torch.stack([-r[..., 1], r[..., 0]], -1)


class Contacts:
    """The bodies' side of C contacts among M bodies: who touches whom, where, and how hard each is to push.

    ``a`` ``[C]`` and ``b`` ``[C]`` (``-1``: the world) index the bodies; ``inv_m``, ``inv_i`` ``[M]`` are their
    inverse masses and inertias. ``effective`` is the inverse of the impulse that changes the contact's
    relative velocity along a direction by one unit; ``relax`` ``[C]`` is the share of its impulse a contact
    applies per iteration (one over the larger number of contacts of its two bodies)."""

    def __init__(self, a: torch.Tensor, b: torch.Tensor, r_a: torch.Tensor, r_b: torch.Tensor, n: torch.Tensor,
                 inv_m: torch.Tensor, inv_i: torch.Tensor):
        self.a, self.b, self.r_a, self.r_b, self.n = a, b, r_a, r_b, n
        self.bodies = inv_m.shape[0]
        self.t = torch.stack([-n[:, 1], n[:, 0]], -1)
        self.world = b < 0
        self.b_ = b.clamp(min=0)
        keep = (~self.world).to(n.dtype)
        self.inv_m_a, self.inv_i_a = inv_m[a], inv_i[a]
        self.inv_m_b, self.inv_i_b = inv_m[self.b_] * keep, inv_i[self.b_] * keep
        count = torch.zeros_like(inv_m).index_add_(0, a, torch.ones_like(keep)).index_add_(0, self.b_, keep)
        self.relax = 1.0 / torch.maximum(count[a], torch.where(self.world, count.new_ones(()), count[self.b_]))
        self.k_n = self.effective(self.n)
        self.k_t = self.effective(self.t)

    def effective(self, d: torch.Tensor) -> torch.Tensor:
        """``[C]`` the inverse effective mass along directions ``d`` ``[C, 2]``, clamped away from zero."""
        k = self.inv_m_a + self.inv_i_a * cross(self.r_a, d) ** 2 + self.inv_m_b + self.inv_i_b * cross(self.r_b, d) ** 2
        return k.clamp(min=1e-12)

    def relative(self, v: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """``[C, 2]`` the velocity of body ``a``'s contact point relative to body ``b``'s, from ``v`` ``[M, 2]``,
        ``w`` ``[M]``."""
        va = v[self.a] + spin(w[self.a], self.r_a)
        vb = v[self.b_] + spin(w[self.b_], self.r_b)
        return va - torch.where(self.world[:, None], torch.zeros_like(vb), vb)

    def apply(self, v: torch.Tensor, w: torch.Tensor, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``v`` ``[M, 2]``, ``w`` ``[M]`` after the impulses ``p`` ``[C, 2]``: ``+p`` on body ``a`` and ``-p`` on
        body ``b``, each at the contact point."""
        v = v.index_add(0, self.a, p * self.inv_m_a[:, None]).index_add(0, self.b_, -p * self.inv_m_b[:, None])
        w = w.index_add(0, self.a, self.inv_i_a * cross(self.r_a, p)).index_add(0, self.b_, -self.inv_i_b * cross(self.r_b, p))
        return v, w


def velocity_impulses(c: Contacts, v: torch.Tensor, w: torch.Tensor, restitution: torch.Tensor | float,
                      friction: torch.Tensor | float, iterations: int = 8, threshold: float = 0.0,
                      gap_speed: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``v`` ``[M, 2]``, ``w`` ``[M]`` after the contacts' impulses, and the accumulated normal impulse ``[C]``.

    A contact closing at speed ``u`` (its relative normal velocity ``-u < 0`` before the first iteration) is
    made to open at ``restitution * u`` if ``u > threshold`` (else to stop closing, as engines keep resting
    contacts from bouncing); one already opening gets no impulse. Friction opposes the sliding velocity up to
    ``friction`` times the normal impulse (Coulomb). ``restitution`` and ``friction`` are scalars or ``[C]``.

    ``gap_speed`` ``[C]`` (``>= 0``) makes contacts speculative (Catto, GDC 2013; Box2D): two bodies still
    ``gap`` apart, a step ``h`` before they may meet, with ``gap_speed = gap / h``. Such a contact may close at
    up to ``gap_speed`` during the step; closing faster, it is made to arrive exactly, bouncing by the
    restitution for the rest of the step: the target is ``e u - (1 + e) gap_speed``, the mean normal velocity
    of a body that meets the surface within the step and leaves it at ``e u`` (so a fast body cannot pass
    through a thin one between two steps). ``gap_speed = 0`` is the touching contact above."""
    closing = -(c.relative(v, w) * c.n).sum(-1).clamp(max=0)
    e = torch.where(closing > threshold, torch.as_tensor(restitution, dtype=v.dtype), torch.zeros_like(closing))
    target = e * closing if gap_speed is None else e * closing - (1 + e) * gap_speed
    j_n = torch.zeros_like(c.k_n)
    j_t = torch.zeros_like(c.k_t)
    mu = torch.as_tensor(friction, dtype=v.dtype)
    for _ in range(iterations):
        rel = c.relative(v, w)
        new_n = (j_n + c.relax * (target - (rel * c.n).sum(-1)) / c.k_n).clamp(min=0)
        d_n, j_n = new_n - j_n, new_n
        bound = mu * j_n
        new_t = torch.maximum(torch.minimum(j_t - c.relax * (rel * c.t).sum(-1) / c.k_t, bound), -bound)
        d_t, j_t = new_t - j_t, new_t
        v, w = c.apply(v, w, d_n[:, None] * c.n + d_t[:, None] * c.t)
    return v, w, j_n


def position_impulses(c: Contacts, depth: torch.Tensor, fraction: float = 0.8) -> tuple[torch.Tensor, torch.Tensor]:
    """``[M, 2]`` displacements and ``[M]`` rotations (rad) that remove ``fraction`` of each contact's overlap
    ``depth`` ``[C]`` (``<= 0``: none) by pseudo-impulses along the normal at the contact point, equal and
    opposite on the two bodies, so an overlap off a body's centre turns it as well as moving it."""
    p = (fraction * c.relax * depth.clamp(min=0) / c.k_n)[:, None] * c.n
    return c.apply(c.n.new_zeros(c.bodies, 2), c.n.new_zeros(c.bodies), p)
