"""The I-PHYRE NFF: capsule contacts, springs and joints → DeepONet forces and torques → rigid-body motion.

Every object is a capsule: a segment of half-length ``h`` (0 for a ball) around its centre, of radius
``r``. State ``q = (x, y, 0.1 θ)`` in canvas units (px / 600), ``qd`` its rate. Pairs interact

- by *contact* when the capsules' surfaces come within ``contact_margin``: the exact segment–segment
  distance (crossing segments included) gives the gap, the normal from source to query and the contact
  point, where the relative velocity is measured;
- by a *bond* (pin joint or damped spring, from the game) whatever their distance: along the line between
  the centres, where the pymunk constraints attach.

The branch sees the source alone (kind, size, velocity); the trunk sees the pair (gap, normal, lever arm,
relative velocity in the contact frame, bond type, bond stretch) and the query's kind and size. Each pair's
DeepONet term is read, for a contact, as a repulsive force along the normal and a friction force along the
tangent, acting at the contact point — hence a torque through a learned inverse inertia — plus a free
torque; for a bond, as a force of either sign along the line between the centres (pymunk's springs and
joints attach there, so they exert no torque). Gravity is a learned constant. An eliminated object stops acting from its elimination time
(eliminable blocks are static, so they need not stop moving); actions enter only as elimination times.
Masses are equal (``iphyre`` gives every body mass 1), so the network predicts accelerations.
"""
from __future__ import annotations

import dataclasses
import math

import torch
from torch import nn

from ...core.dynamics import LearnedSimulator
from ...core.force_field import DeepONetField, antisymmetric, reverse_pairs
from ...core.integrate import IntegratorConfig
from ...core.registry import register_model
from .data import ANGLE_SCALE, MIRROR
from .simulate import JOINT, SPRING

assert (JOINT, SPRING) == (1, 2), "pair kinds are 0 contact, 1 joint, 2 spring (one-hot below)"

PAIR_FEATURES = 19
QUERY_FEATURES = 4  # ball, half-length, radius, dynamic
BRANCH_FEATURES = 7  # ball, half-length, radius, dynamic, vx, vy, ω


@dataclasses.dataclass
class IPhyreNFFConfig:
    """Paper defaults (Appendix C.1): trunk and branch of 3 layers, 256 hidden; Euler at step 0.005 s."""

    hidden: int = 256
    layers: int = 3
    contact_margin: float = 0.02  # canvas units (12 px) between surfaces within which objects interact
    gravity: float = 100.0 / 600.0  # initial value of the learned gravity, canvas units / s² (pymunk: 100 px/s²)
    force_scale: float = 2.0  # the network's outputs times this are accelerations (canvas units / s²)
    # a spring or joint between two moving bodies pulls both equally and oppositely (masses are equal): each
    # side's force is the antisymmetric mean of the two directions' DeepONet terms. Training plays only bond a
    # ball to a static block, so this changes nothing there. Off: on the cross games' moving bonds
    # (impulse_spring, impulse_pendulum) it did not stop the rollouts from diverging (docs/RESULTS.md).
    bond_third_law: bool = False
    # the force as the mean of the field and its mirror image (x -> -x, θ -> -θ, force and torque mirrored
    # back), so that a mirrored scene gets exactly the mirrored force: left-right symmetry by construction
    # instead of only by augmentation (train.augment=mirror). Twice the force evaluations. Not in the paper.
    mirror_average: bool = False
    # a contact's normal force fades linearly to zero as the pair separates at this speed (canvas units / s,
    # measured at the contact point), so a resting contact cannot hand its stored push back as velocity when
    # what pressed it is eliminated. pymunk's contacts here are almost inelastic (elasticity 0.1 × 0.1), so
    # they never push a separating pair either. 0: off (the ungated law). Not in the paper.
    contact_release_speed: float = 0.0
    integrator: IntegratorConfig = dataclasses.field(
        default_factory=lambda: IntegratorConfig(method="euler", step_size=0.005))

    def __post_init__(self) -> None:
        if not self.contact_release_speed >= 0:
            raise ValueError("contact_release_speed must be >= 0 canvas units / s (0 = off), "
                             f"got {self.contact_release_speed}")


def cross2(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def point_segment(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Closest point to ``p`` on segment ``ab`` (all ``[P, 2]``; a point segment is allowed)."""
    ab = b - a
    t = ((p - a) * ab).sum(-1) / (ab * ab).sum(-1).clamp(min=1e-12)
    return a + t.clamp(0, 1)[:, None] * ab


def segment_contact(a1, b1, a2, b2) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Closest points ``(p1, p2)`` of segments ``a1b1`` and ``a2b2`` ``[P, 2]`` and whether they cross ``[P]``.

    Without a crossing the closest pair has an endpoint on one side; crossing segments meet at one point.
    """
    cands = [(a1, point_segment(a1, a2, b2)), (b1, point_segment(b1, a2, b2)),
             (point_segment(a2, a1, b1), a2), (point_segment(b2, a1, b1), b2)]
    p1 = torch.stack([c[0] for c in cands])  # [4, P, 2]
    p2 = torch.stack([c[1] for c in cands])
    best = (p1 - p2).norm(dim=-1).argmin(0)
    ar = torch.arange(p1.shape[1], device=p1.device)
    p1, p2 = p1[best, ar], p2[best, ar]
    d1, d2 = b1 - a1, b2 - a2
    denom = cross2(d1, d2)
    s = cross2(a2 - a1, d2) / torch.where(denom.abs() > 1e-12, denom, torch.ones_like(denom))
    u = cross2(a2 - a1, d1) / torch.where(denom.abs() > 1e-12, denom, torch.ones_like(denom))
    crossing = (denom.abs() > 1e-12) & (s > 0) & (s < 1) & (u > 0) & (u < 1)
    meet = a1 + s.clamp(0, 1)[:, None] * d1
    p1 = torch.where(crossing[:, None], meet, p1)
    p2 = torch.where(crossing[:, None], meet, p2)
    return p1, p2, crossing


class IPhyreForce(nn.Module):
    """Generalised force ``[B, N, 3]`` on every object (accelerations: masses are equal and 1)."""

    uses_time = True

    def __init__(self, cfg: IPhyreNFFConfig):
        super().__init__()
        self.cfg = cfg
        self.field = DeepONetField(BRANCH_FEATURES, PAIR_FEATURES + QUERY_FEATURES, 3, hidden=cfg.hidden,
                                   layers=cfg.layers)
        with torch.no_grad():  # start near "no interaction": small outputs, soft contacts (see pair_law)
            self.field.out.weight.mul_(0.1)
            self.field.out.bias.zero_()
        self.gravity = nn.Parameter(torch.tensor(float(cfg.gravity)))
        # inverse moment of inertia per unit mass = k / size² (ball: its radius, bar: its half-length), learned
        # from a uniform disc's k = 2 and a uniform rod's k = 3
        self.log_k = nn.Parameter(torch.tensor([math.log(2.0), math.log(3.0)]))

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        if not self.cfg.mirror_average:
            return self.one_side(q, qd, ctx)
        m = MIRROR.to(q)  # the field sees only relative positions, so x -> -x mirrors as well as 1 - x
        B = q.shape[0]  # both sides in one batch: every per-scene context entry twice
        twice = {k: torch.cat([v, v]) if torch.is_tensor(v) and v.dim() and v.shape[0] == B else v for k, v in ctx.items()}
        both = self.one_side(torch.cat([q, q * m]), torch.cat([qd, qd * m]), twice)
        return 0.5 * (both[:B] + m * both[B:])

    def one_side(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        B, N = q.shape[:2]
        obj = self.objects(q, qd, ctx)
        pr = self.pairs(q, qd, ctx, obj)
        b, qi, si = pr["b"], pr["q"], pr["s"]
        # only sources that take part in a pair go through the branch network, once each
        used, s_idx = torch.unique(b * N + si, return_inverse=True)
        src = obj["source"].view(B * N, -1)[used][None]  # [1, U, Fb]
        raw = self.field.forward_pairs(src, pr["features"], torch.zeros_like(b), b * N + qi, s_idx, B * N,
                                       query=obj["static"].view(1, B * N, -1), reduce=False)  # [P, 3]
        return self.pair_law(raw, pr, obj, ctx)

    def objects(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        theta = q[..., 2] / ANGLE_SCALE
        u = torch.stack([theta.cos(), theta.sin()], -1)
        h, r = ctx["half_length"], ctx["radius"]
        c = q[..., :2]
        present = ctx["elim_time"] > (ctx["t0"][:, None] + ctx["t"])  # not yet eliminated (padding: never)
        static = torch.stack([ctx["ball"], h, r, ctx["dynamic"]], -1)
        omega = qd[..., 2] / ANGLE_SCALE
        source = torch.cat([static, qd[..., :2], omega[..., None]], -1)
        return {"c": c, "a": c - h[..., None] * u, "b": c + h[..., None] * u, "h": h, "r": r, "omega": omega,
                "present": present, "static": static, "source": source}

    def pairs(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor],
              obj: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Interacting pairs ``(b, q, s)`` (contacts within the margin, then bonds), their frame and features."""
        N = q.shape[1]
        c, h, r, present = obj["c"], obj["h"], obj["r"], obj["present"]
        eye = torch.eye(N, dtype=torch.bool, device=q.device)
        both = present[:, :, None] & present[:, None, :] & ~eye & (ctx["movable"] > 0)[:, :, None]
        reach = h + r
        near = (c[:, :, None] - c[:, None]).norm(dim=-1) - reach[:, :, None] - reach[:, None] < self.cfg.contact_margin
        b, qi, si = (both & near).nonzero(as_tuple=True)  # broad phase
        p1, p2, crossing = segment_contact(obj["a"][b, qi], obj["b"][b, qi], obj["a"][b, si], obj["b"][b, si])
        diff = p1 - p2
        dist = diff.norm(dim=-1)
        gap = dist - r[b, qi] - r[b, si]
        keep = gap < self.cfg.contact_margin  # narrow phase
        b, qi, si, p1, diff, dist, gap, crossing = (x[keep] for x in (b, qi, si, p1, diff, dist, gap, crossing))
        n = diff / dist.clamp(min=1e-9)[:, None]
        towards = c[b, qi] - c[b, si]  # crossing or touching axes: push away from the source's axis
        perp = torch.stack([-(obj["b"] - obj["a"])[b, si, 1], (obj["b"] - obj["a"])[b, si, 0]], -1)
        perp = torch.where(h[b, si, None] > 0, perp, towards)
        perp = perp * torch.where((perp * towards).sum(-1) < 0, -1.0, 1.0)[:, None]
        flat = crossing | (dist < 1e-6)
        n = torch.where(flat[:, None], perp / perp.norm(dim=-1).clamp(min=1e-9)[:, None], n)
        gap = torch.where(crossing, -r[b, qi] - r[b, si], gap)
        arm = p1 - r[b, qi, None] * n - c[b, qi]
        kind = torch.zeros_like(b)
        bond = ctx["bond"]
        bb, bq, bs = (both & (bond > 0)).nonzero(as_tuple=True)  # bonds act at the centres
        d = c[bb, bq] - c[bb, bs]
        bn = d / d.norm(dim=-1).clamp(min=1e-9)[:, None]
        b, qi, si = torch.cat([b, bb]), torch.cat([qi, bq]), torch.cat([si, bs])
        n, arm = torch.cat([n, bn]), torch.cat([arm, torch.zeros_like(bn)])
        gap = torch.cat([gap, d.norm(dim=-1) - ctx["bond_length"][bb, bq, bs]])
        kind = torch.cat([kind, bond[bb, bq, bs]])
        v_rel = self.contact_velocity(b, qi, si, arm, qd, obj)
        return {"b": b, "q": qi, "s": si, "normal": n, "arm": arm, "kind": kind,
                "v_normal": (v_rel * n).sum(-1),
                "features": self.pair_features(b, qi, si, n, arm, gap, kind, v_rel, obj)}

    @staticmethod
    def contact_velocity(b, qi, si, arm, qd, obj) -> torch.Tensor:
        """Velocity ``[P, 2]`` of the query's point ``c_q + arm`` relative to the source's material point there."""
        omega, c = obj["omega"], obj["c"]
        perp = lambda w, v: w[:, None] * torch.stack([-v[:, 1], v[:, 0]], -1)  # noqa: E731 - ω × v in 2-D
        at = c[b, qi] + arm
        return qd[b, qi, :2] + perp(omega[b, qi], arm) - qd[b, si, :2] - perp(omega[b, si], at - c[b, si])

    def pair_features(self, b, qi, si, n, arm, gap, kind, v_rel, obj) -> torch.Tensor:
        m = self.cfg.contact_margin
        omega, c = obj["omega"], obj["c"]
        t = torch.stack([-n[:, 1], n[:, 0]], -1)
        d = c[b, qi] - c[b, si]
        onehot = torch.nn.functional.one_hot(kind, 3).to(n.dtype)  # contact, joint, spring
        contact = (kind == 0).to(n.dtype)[:, None]
        return torch.cat([gap[:, None] / m * contact, (-gap).clamp(min=0)[:, None] / m * contact,
                          gap[:, None] * (1 - contact) * 10, n, arm * 10, v_rel, (v_rel * n).sum(-1, keepdim=True),
                          (v_rel * t).sum(-1, keepdim=True), d, d.norm(dim=-1, keepdim=True), onehot,
                          omega[b, qi, None] / 10, omega[b, si, None] / 10], -1)

    def pair_law(self, raw: torch.Tensor, pr: dict[str, torch.Tensor], obj: dict[str, torch.Tensor],
                 ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        B, N = obj["h"].shape
        b, qi, n, arm, kind = pr["b"], pr["q"], pr["normal"], pr["arm"], pr["kind"]
        s = self.cfg.force_scale
        contact = kind == 0
        # contacts only push (softplus(-3) * force_scale ≈ 0.1 canvas units / s² at zero output) and rub along
        # the tangent; springs and joints pull or push along the line between the centres, where they attach
        fn = torch.where(contact, torch.nn.functional.softplus(raw[:, 0] - 3.0), raw[:, 0])
        if self.cfg.contact_release_speed > 0:  # n points from source to query: v_normal > 0 is separating
            release = (1 - pr["v_normal"] / self.cfg.contact_release_speed).clamp(0, 1)
            fn = torch.where(contact, fn * release, fn)
        ft = torch.where(contact, raw[:, 1], torch.zeros_like(raw[:, 1]))
        t = torch.stack([-n[:, 1], n[:, 0]], -1)
        a = s * (fn[:, None] * n + ft[:, None] * t)
        is_bar = ctx["ball"][b, qi] < 0.5
        size = torch.where(is_bar, obj["h"][b, qi], obj["r"][b, qi]).clamp(min=1e-3)
        inv_inertia = self.log_k.exp()[is_bar.long()] / size ** 2
        free = torch.where(contact, raw[:, 2], torch.zeros_like(raw[:, 2]))
        alpha = inv_inertia * (cross2(arm, a) + 0.1 * s * free * obj["r"][b, qi])  # lever + free torque
        if self.cfg.bond_third_law:
            a = self.equal_and_opposite(a, pr, N, ctx["movable"])
        per_pair = torch.cat([a, (alpha * ANGLE_SCALE)[:, None]], -1)
        acc = per_pair.new_zeros(B * N, 3).index_add_(0, b * N + qi, per_pair).view(B, N, 3)
        zero = torch.zeros_like(self.gravity)
        return acc + torch.stack([zero, self.gravity, zero])

    @staticmethod
    def equal_and_opposite(a: torch.Tensor, pr: dict[str, torch.Tensor], N: int, movable: torch.Tensor) -> torch.Tensor:
        """``a`` ``[P, 2]`` with every bond between two moving bodies made antisymmetric: ``(a_qs - a_sq) / 2``.

        Both directions of such a bond are in the pair list (its query and its source are both movable)."""
        b, qi, si = pr["b"], pr["q"], pr["s"]
        pick = (pr["kind"] > 0) & (movable[b, si] > 0)
        rev = reverse_pairs(b, qi, si, N, pick)
        if bool((pick & (rev < 0)).any()):
            raise ValueError("a bond between two moving bodies lacks its reverse pair (is 'bond' symmetric?)")
        return antisymmetric(a, rev)


class IPhyreSimulator(LearnedSimulator):
    """``LearnedSimulator`` that completes the context per rollout: masses, and bond rest lengths (the centre
    distances at the start) where the context has none."""

    def rollout(self, q0, qd0, ctx, times):
        ctx = dict(ctx)
        ctx["mass"] = torch.ones_like(q0[..., 0])
        if "bond_length" not in ctx:  # no recorded rest lengths (data has them): the distances at the start
            ctx["bond_length"] = (q0[:, :, None, :2] - q0[:, None, :, :2]).norm(dim=-1)
        return super().rollout(q0, qd0, ctx, times)


@register_model("iphyre_nff", IPhyreNFFConfig, domain="iphyre")
def build_iphyre_nff(cfg: IPhyreNFFConfig) -> IPhyreSimulator:
    return IPhyreSimulator(IPhyreForce(cfg), dims=3, integrator=cfg.integrator, mass="explicit")
