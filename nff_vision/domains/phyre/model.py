"""The vision NFF for PHYRE: mask embeddings → DeepONet forces and torques → rigid-body integration.

Every object is a rigid body with state ``q = (x, y, ρθ)``, ``qd = (vx, vy, ρω)`` (see ``states``). Its
shape enters through the embedding of its canonical mask (``vision.encoder.MaskEncoder``), computed once
per object and rollout, and through the mask's contact geometry (``contact``): the branch sees the source
object (kind, embedding, size, orientation, velocity), the trunk sees the pair where they touch (gap,
surface normal, contact point, relative velocity there) plus the query's own kind and embedding. The
force on a movable object is the DeepONet sum (eq. 1) over its neighbours — objects and the scene's four
walls (phyre simulates them but does not draw them) within ``contact_margin`` of its surface — plus
gravity. Only those pairs are evaluated (a bounding-circle broad phase, then the exact gap). The network
predicts force per unit mass (and torque per unit inertia), so small objects are not amplified by a
division; static objects never move.
"""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from ...core.dynamics import LearnedSimulator
from ...core import force_field, impulses
from ...core.force_field import DeepONetField
from ...core.integrate import IntegratorConfig
from ...core.registry import register_model
from ...vision.encoder import MaskEncoder
from . import contact
from .states import MaskBank

N_COLORS = 6  # red, green, blue, purple, gray, black
PROJECT_SLOP_PX = 1.0  # overlap (px) left alone by the contacts (coarse SDF cells are 4 px): contact_slop_px's default
N_WALLS = contact.N_WALLS  # bottom, top, left, right
PAIR_FEATURES = 20  # relative position, contact gap/normal/arm, contact velocity, both orientations
FRICTION_LAWS = ("free", "coulomb")
CONTACT_SOLVERS = ("off", "impulse")
BOUNCE_PX = 10.0  # closing speed (px/s) below which the impulse solver does not bounce
THIRD_LAWS = ("off", "force", "reduced")


@dataclasses.dataclass
class PhyreNFFConfig:
    """Paper defaults (Appendix C.1): trunk and branch of 3 layers, 128 hidden; Euler at step 0.025."""

    hidden: int = 128
    layers: int = 3
    channels: tuple[int, ...] = (16, 32, 32, 32)
    encoder_backend: str = "auto"
    contact_margin: float = 0.06  # scene units (≈ 15 px) between extents within which objects interact
    # initial value of the learned vertical acceleration (scene units / s²): phyre's balls fall 59.8 px/s
    # faster after 1 s of free fall (tests/phyre/test_model.py measures it), i.e. -0.234 scene units / s²
    gravity: float = -0.234
    # the network's outputs are multiplied by this (scene units / s²): contacts stop objects moving at
    # ~0.5 scene units / s within ``contact_margin``, ~10x gravity, so unit outputs are contact-sized
    force_scale: float = 2.0
    # "free": the tangential (friction) term is the network's output, unbounded (as trained until 2026-12-16);
    # "coulomb": it is bounded by the normal term, |f_t| <= friction_max * f_n (Coulomb's law; the network
    # picks the coefficient in [-friction_max, friction_max] per pair through a tanh)
    friction: str = "free"
    friction_max: float = 1.0
    # > 0: each pair's repulsion and free torque saturate smoothly at this (scene units / s², a * tanh(x / a));
    # 0 = unbounded (as trained until 2026-12-16). Stopping a ball at 1 scene unit / s within one 1/60-s phyre
    # step takes 60, so 100 only removes the runaway contacts that blow up a rollout at a coarse step
    accel_max: float = 0.0
    # non-penetration after every integration step (``PhyreForce.project``): an object sunk deeper than
    # ``contact_slop_px`` into another or into a wall is moved out along the contact normal and loses its
    # velocity into the contact; False = soft contacts only (every checkpoint before 2026-12-19)
    project_contacts: bool = False
    # Newton's third law between movable objects (the contact forces of a pair equal and opposite, so the
    # momentum a striker loses is what the struck object gains; both directions are evaluated whenever either
    # is within ``contact_margin``; walls and static objects unchanged):
    # "off": two independent evaluations (every checkpoint before 2026-12-19);
    # "force": each network term is its query's acceleration, and the pair's force is the antisymmetric part
    #   F = (m_q a_q<-s - m_s a_s<-q) / 2 (a light object struck by a heavy one can get many times the
    #   network's term);
    # "reduced": each network term is the pair's relative acceleration; their antisymmetric part
    #   a = (a_q<-s - a_s<-q) / 2 is shared in inverse proportion to the masses, a_q = a m_s / (m_q + m_s)
    #   (the force is the reduced mass times a), so no object gets more than the network's term
    third_law: str = "off"
    # True: besides the torques of the contact forces about the centre (lever arm x force), each pair adds a
    # free torque per unit inertia, the network's third output (every checkpoint before 2026-12-21); False:
    # a body turns only through the forces acting at its contact points, as in a rigid-body simulator
    free_torque: bool = True
    # True: gravity is a learned parameter starting at ``gravity`` (every checkpoint before 2026-12-22); False:
    # fixed at ``gravity`` (phyre's), so the contacts must learn to carry the true weight
    learn_gravity: bool = True
    # bodies come to rest (not in the paper; a test-time setting): a movable object within ``contact_margin``
    # of something whose speed (linear, and rho * omega) stays below ``rest_speed_px`` px/s for ``rest_time`` s
    # has its velocity set to zero until something pushes it faster again, as phyre's Box2D puts slow bodies
    # to sleep (about half of the moving objects' states in the second half of phyre's rollouts have exactly
    # zero velocity); 0 = off (every checkpoint before 2026-12-22)
    rest_speed_px: float = 0.0
    rest_time: float = 0.5
    # hard contact after every integration step (``PhyreForce.impulses``, ``core.impulses``; not in the paper):
    # "off" (every checkpoint before 2026-12-24); "impulse": wherever a movable object's outline is inside
    # another object or a wall, the closing velocity at the contact point is removed by an impulse (and the
    # sliding velocity by a friction impulse up to ``impulse_friction`` times it) and the overlap beyond
    # ``contact_slop_px`` by a pseudo-impulse, both equal and opposite on the two bodies and acting at the
    # contact point, so a load pushes and turns its support and an off-centre body tips, as in a rigid-body
    # engine. The network's forces still act before and during contact (bounce, friction, soft support);
    # ``impulse_restitution`` > 0 adds a bounce to contacts closing faster than 10 px/s
    contact_solver: str = "off"
    impulse_restitution: float = 0.0
    impulse_friction: float = 0.5
    impulse_iterations: int = 8
    # True: the solver's restitution and friction are learned parameters starting at ``impulse_restitution``
    # and ``impulse_friction`` (clamped to [0, 1] and >= 0; gradients reach them through the impulses); False:
    # fixed at those values (every checkpoint before 2026-12-25)
    learn_impulse: bool = False
    # > 0 (scene units; needs ``contact_solver='impulse'``): the solver's contacts are speculative up to this
    # gap (``core.impulses.velocity_impulses``' ``gap_speed``): a body this close to another may close by at
    # most the gap in the coming step, so a fast one stops at the surface it would otherwise have sunk into
    # (at phyre's speeds, up to ~13 px per 0.05-s step; thin bars are 8 px). The broad phase looks this far too;
    # the network still acts only within ``contact_margin``. 0 = contacts only once overlapping (every
    # checkpoint before 2026-12-25)
    speculative_margin: float = 0.0
    # True (needs ``contact_solver='impulse'``): every outline sample of a body within the solver's reach of
    # another is a contact point (a contact manifold), so a bar lying flat on another is held along its face,
    # as a rigid-body engine holds it at both corners; False: one contact per pair, at its deepest sample
    # (every checkpoint before 2026-12-25: a flat face landing flat is hit at one corner and spins)
    impulse_manifold: bool = False
    # cell of the SDF that gaps to non-disc masks are read from (px): 4, the coarse grid over the whole canvas
    # (every checkpoint before 2026-12-25), or 1, every pixel around the mask (contact.fine_sdf), which resolves
    # phyre's 3-px lines (a coarse cell reads their overlap about a pixel too shallow, within the slop)
    sdf_cell: int = 4
    # overlap (px) that the projection and the impulse solver's position correction leave alone; 1 px suits
    # the coarse SDF's error, with the fine one a body resting on a 3-px line settles 1.4 px deep, next to the
    # line's middle (where the normal is lost), so 0.25 px keeps it near the surface
    contact_slop_px: float = PROJECT_SLOP_PX
    integrator: IntegratorConfig = dataclasses.field(
        default_factory=lambda: IntegratorConfig(method="euler", step_size=0.025))

    def __post_init__(self) -> None:
        self.channels = tuple(self.channels)
        if self.friction not in FRICTION_LAWS:
            raise ValueError(f"friction must be one of {FRICTION_LAWS}, got {self.friction!r}")
        if not self.friction_max > 0:
            raise ValueError(f"friction_max must be > 0, got {self.friction_max}")
        if isinstance(self.third_law, bool):  # written as a bool by the first run with it (2026-12-19)
            self.third_law = "force" if self.third_law else "off"
        if self.third_law not in THIRD_LAWS:
            raise ValueError(f"third_law must be one of {THIRD_LAWS}, got {self.third_law!r}")
        if self.contact_solver not in CONTACT_SOLVERS:
            raise ValueError(f"contact_solver must be one of {CONTACT_SOLVERS}, got {self.contact_solver!r}")
        if self.contact_solver != "off" and self.project_contacts:
            raise ValueError("contact_solver='impulse' replaces project_contacts (a projection that never turns "
                             "a body); set one of them")
        if not (0 <= self.impulse_restitution <= 1 and self.impulse_friction >= 0 and self.impulse_iterations >= 1):
            raise ValueError(f"impulse_restitution must be in [0, 1], impulse_friction >= 0 and impulse_iterations "
                             f">= 1, got {self.impulse_restitution}, {self.impulse_friction}, {self.impulse_iterations}")
        if not self.speculative_margin >= 0 or (self.speculative_margin > 0 and self.contact_solver == "off"):
            raise ValueError(f"speculative_margin must be >= 0 and needs contact_solver='impulse' when > 0, got "
                             f"{self.speculative_margin} with contact_solver={self.contact_solver!r}")
        if self.impulse_manifold and self.contact_solver == "off":
            raise ValueError("impulse_manifold=True gives the contact solver several points per contact; it needs "
                             "contact_solver='impulse'")
        if self.sdf_cell not in (1, 4):
            raise ValueError(f"sdf_cell must be 4 (the coarse grid) or 1 (every pixel around a mask), got {self.sdf_cell}")
        if not self.contact_slop_px >= 0:
            raise ValueError(f"contact_slop_px must be >= 0 px, got {self.contact_slop_px}")
        if not self.accel_max >= 0:
            raise ValueError(f"accel_max must be >= 0 (0 = unbounded), got {self.accel_max}")
        if not self.contact_margin > 0:  # the pair features are gaps in units of the margin
            raise ValueError(f"contact_margin must be > 0 scene units (0.02 ≈ 5 px), got {self.contact_margin}; "
                             "to run the contact solver without the network's forces, set force_scale=0")
        if self.learn_impulse and self.contact_solver == "off":
            raise ValueError("learn_impulse=True learns the contact solver's restitution and friction; it needs "
                             "contact_solver='impulse'")


def saturate(x: torch.Tensor, limit: float) -> torch.Tensor:
    """``limit * tanh(x / limit)``: ``x`` where small, never beyond ``±limit``; ``x`` itself for ``limit = 0``."""
    return limit * torch.tanh(x / limit) if limit > 0 else x


def pair_acceleration(raw: torch.Tensor, normal: torch.Tensor, tangent: torch.Tensor,
                      cfg: PhyreNFFConfig) -> torch.Tensor:
    """``[P, 2]`` contact acceleration of each pair from its DeepONet term ``raw`` ``[P, >=2]``: a repulsion
    ``f_n = softplus(raw_0) * force_scale >= 0`` along the unit ``normal`` ``[P, 2]`` plus friction along
    ``tangent`` ``[P, 2]``, either free (``raw_1 * force_scale``) or Coulomb-bounded
    (``f_n * friction_max * tanh(raw_1)``, so ``|f_t| <= friction_max * f_n``). With ``accel_max`` the
    repulsion saturates there."""
    f_n = saturate(torch.nn.functional.softplus(raw[:, :1]) * cfg.force_scale, cfg.accel_max)
    if cfg.friction == "coulomb":
        f_t = f_n * cfg.friction_max * torch.tanh(raw[:, 1:2])
    else:
        f_t = raw[:, 1:2] * cfg.force_scale
    return f_n * normal + f_t * tangent


def reverse_pairs(b: torch.Tensor, qi: torch.Tensor, si: torch.Tensor, n_objects: int, movable: torch.Tensor
                  ) -> torch.Tensor:
    """``[P]`` for every pair ``(b, q, s)`` the index of the pair ``(b, s, q)``, or -1 where the source is a
    wall (``s >= n_objects``), a static object or has no reverse in the list."""
    s_obj = si.clamp(max=n_objects - 1)
    eligible = (si < n_objects) & (movable[b, s_obj] > 0)
    return force_field.reverse_pairs(b, qi, si, n_objects + N_WALLS, eligible)


def equal_and_opposite(a: torch.Tensor, m_q: torch.Tensor, m_s: torch.Tensor, rev: torch.Tensor, law: str
                       ) -> torch.Tensor:
    """``[P, 2]`` pair accelerations ``a`` of queries of mass ``m_q`` ``[P]`` (sources ``m_s``) made to obey
    Newton's third law where a pair has a reverse (``rev >= 0``); elsewhere ``a`` is unchanged. ``law``
    (``PhyreNFFConfig.third_law``): "force", each side's force is the antisymmetric part of ``m a`` of the two
    directed evaluations; "reduced", the antisymmetric part of ``a`` is the relative acceleration, of which
    the query takes the share ``m_s / (m_q + m_s)``."""
    if law == "force":
        return force_field.antisymmetric(a * m_q[:, None], rev) / m_q[:, None]
    share = torch.where(rev >= 0, m_s / (m_q + m_s), torch.ones_like(m_q))
    return force_field.antisymmetric(a, rev) * share[:, None]


def pad_samples(t: torch.Tensor, k: int, fill: float) -> torch.Tensor:
    """``[P, k, ...]`` per-sample contact quantities ``t`` ``[P, j, ...]`` padded with ``fill`` (samples that never
    touch: gap ``inf``, normal and arm zero)."""
    return torch.cat([t, t.new_full((t.shape[0], k - t.shape[1], *t.shape[2:]), fill)], 1)


class PhyreForce(nn.Module):
    """Generalised force ``[B, N, 3]`` on every object from mask embeddings, contact geometry and states."""

    def __init__(self, cfg: PhyreNFFConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = MaskEncoder(cfg.channels, backend=cfg.encoder_backend)
        E = self.encoder.out_dim
        kinds = N_COLORS + N_WALLS
        self.static_in = kinds + E + 2  # kind, embedding, log area, extent
        self.branch_in = self.static_in + 5  # ... cos, sin, ω, vx, vy
        self.field = DeepONetField(self.branch_in, PAIR_FEATURES + self.static_in, 3, hidden=cfg.hidden,
                                   layers=cfg.layers)
        with torch.no_grad():  # contacts start soft: softplus(-3) * force_scale ≈ 0.1 scene units / s²
            self.field.out.bias[0] = -3.0
        self.gravity = nn.Parameter(torch.tensor(float(cfg.gravity)), requires_grad=cfg.learn_gravity)
        if cfg.learn_impulse:  # (restitution, friction) of the contact solver, learned
            self.impulse_constants = nn.Parameter(torch.tensor([cfg.impulse_restitution, cfg.impulse_friction]))
        self.bank: MaskBank | None = None
        self._geometry: tuple | None = None  # (q, ctx, pair geometry) of the last force evaluation, for project

    def embed(self, obj_id: torch.Tensor) -> torch.Tensor:
        """``[B, N, E]`` embeddings of the bank masks ``obj_id`` ``[B, N]`` (each distinct mask encoded once)."""
        if self.bank is None:
            raise RuntimeError("no mask bank attached: call model.attach(bank) before simulating")
        ids, inverse = torch.unique(obj_id.cpu(), return_inverse=True)
        masks = self.bank.subset(ids)
        masks.coords = masks.coords.to(obj_id.device)
        return self.encoder(masks)[inverse.to(obj_id.device)]

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[B, N, 3]`` from states ``[B, N, 3]`` and a context completed by ``PhyreSimulator.prepare``:
        the pairs' contact accelerations summed per query, plus gravity, times the mass (``LearnedSimulator``
        divides by it again)."""
        B, N = q.shape[:2]
        pr = self.pair_terms(q, qd, ctx)
        acc = pr["acc"].new_zeros(B * N, 3).index_add_(0, pr["b"] * N + pr["q"], pr["acc"]).view(B, N, 3)
        acc = acc + torch.stack([torch.zeros_like(self.gravity), self.gravity, torch.zeros_like(self.gravity)])
        rho = ctx["extent"]
        acc = acc * torch.stack([torch.ones_like(rho), torch.ones_like(rho), rho], -1)  # angle coordinate ρθ
        return acc * ctx["mass"]

    def pair_terms(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Every touching pair ``(b, q, s)`` (``touching_pairs``; source ``s >= N``: a wall) with ``acc``
        ``[P, 3]``: the linear acceleration (scene units / s²) and angular acceleration (rad / s²) that the
        source gives the query, gravity excepted. What ``forward`` sums; a probe reads it pair by pair."""
        N = q.shape[1]
        obj = self.objects(q, qd, ctx)
        pr = self.touching_pairs(q, qd, ctx, obj)
        b, qi, si = pr["b"], pr["q"], pr["s"]
        # only sources that take part in a pair go through the branch network
        used, s_idx = torch.unique(b * (N + N_WALLS) + si, return_inverse=True)
        src = self.sources(used, qd, ctx, obj)[None]  # [1, U, Fb]
        raw = self.field.forward_pairs(src, pr["features"], torch.zeros_like(b), b * N + qi, s_idx, q.shape[0] * N,
                                       query_term=ctx["query_term"], reduce=False)  # [P, 3]
        return {**pr, "acc": self.contact_law(raw, pr, obj, ctx)}

    @property
    def projects(self) -> bool:
        """Whether ``LearnedSimulator`` applies ``project`` after every integration step."""
        return self.cfg.project_contacts or self.cfg.contact_solver != "off" or self.cfg.rest_speed_px > 0

    def project(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor], h: torch.Tensor | float = 0.0
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """After an integration step of length ``h``: non-penetration (``project_contacts``, ``separate``),
        then bodies that stayed slow come to rest (``rest_speed_px``, ``rest``). ``[B, N, 3]`` each."""
        last = self._geometry
        if last is not None and last[0] is q and last[1] is ctx:
            g = last[2]  # the geometry of the force evaluation at these very positions
        else:
            g = self.pair_geometry(q, ctx, self.objects(q, qd, ctx))
        self._geometry = None
        if self.cfg.project_contacts:
            q, qd = self.separate(q, qd, ctx, g)
        if self.cfg.contact_solver == "impulse":
            q, qd = self.impulses(q, qd, ctx, g, h)
        if self.cfg.rest_speed_px > 0:
            qd = self.rest(qd, ctx, g, h)
        return q, qd

    def rest(self, qd: torch.Tensor, ctx: dict[str, torch.Tensor], g: dict, h: torch.Tensor | float) -> torch.Tensor:
        """``qd`` ``[B, N, 3]`` with the bodies at rest set to zero: those within ``contact_margin`` of another
        object or a wall (pair geometry ``g``) that have been slower than ``rest_speed_px`` for ``rest_time``
        s. The time each has been slow lives in ``ctx['still_s']`` ``[B, N]`` (``PhyreSimulator.prepare``)."""
        B, N = qd.shape[:2]
        near = g["geo"]["gap"] < self.cfg.contact_margin
        touching = torch.zeros(B * N, dtype=torch.bool, device=qd.device)
        touching[(g["b"] * N + g["q"])[near]] = True
        v = self.cfg.rest_speed_px / contact.SCENE
        slow = (qd[..., :2].norm(dim=-1) < v) & (qd[..., 2].abs() < v) & touching.view(B, N)
        ctx["still_s"] = torch.where(slow, ctx["still_s"] + abs(float(h)), torch.zeros_like(ctx["still_s"]))
        return torch.where((ctx["still_s"] >= self.cfg.rest_time)[..., None], torch.zeros_like(qd), qd)

    def separate(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor], g: dict
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        """Non-penetration ``[B, N, 3]`` -> ``[B, N, 3]``: every movable object whose outline lies more than
        ``contact_slop_px`` inside another object or a wall is moved out along the contact normal by that
        depth, and its velocity into the contact (relative to the source) is removed. Between two movable
        objects each takes the share of the other's mass (area), so together they resolve the overlap once;
        an object in several overlaps moves by their mean. The network still decides restitution and friction
        before objects meet; this only forbids passing through (a predicted touch is then a real touch)."""
        B, N = q.shape[:2]
        depth = -g["geo"]["gap"] - self.cfg.contact_slop_px / contact.SCENE
        pen = depth > 0
        if not bool(pen.any()):
            return q, qd
        b, qi, obj_s, n, depth = g["b"][pen], g["q"][pen], g["obj_s"][pen], g["geo"]["normal"][pen], depth[pen]
        s_movable = ~g["is_wall"][pen] & (ctx["movable"][b, obj_s] > 0)
        m_q, m_s = ctx["area"][b, qi], ctx["area"][b, obj_s]
        share = torch.where(s_movable, m_s / (m_q + m_s), torch.ones_like(m_q))[:, None]
        s_vel = torch.where(s_movable[:, None], qd[b, obj_s, :2], torch.zeros_like(n))
        v_in = ((qd[b, qi, :2] - s_vel) * n).sum(-1, keepdim=True).clamp(max=0)  # approaching speed, <= 0
        flat = b * N + qi
        count = q.new_zeros(B * N).index_add_(0, flat, torch.ones_like(depth)).clamp(min=1)[:, None]
        dx = q.new_zeros(B * N, 2).index_add_(0, flat, share * depth[:, None] * n) / count
        dv = q.new_zeros(B * N, 2).index_add_(0, flat, -share * v_in * n) / count
        pad = lambda t: torch.cat([t, t.new_zeros(B * N, 1)], -1).view(B, N, 3)  # noqa: E731 - angle untouched
        return q + pad(dx), qd + pad(dv)

    def impulses(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor], g: dict,
                 h: torch.Tensor | float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
        """Hard contact ``[B, N, 3]`` -> ``[B, N, 3]`` (``contact_solver='impulse'``): the overlapping pairs of
        the geometry ``g`` become contacts of ``core.impulses`` (a pair of movable objects once, in the direction
        that sees the deeper overlap: a disc's exact outline rather than a polygon's samples), static objects
        and walls immovable; velocities get the contact impulses, positions and angles the pseudo-impulses.
        With ``speculative_margin`` and a step ``h`` != 0, pairs closer than that margin join as speculative
        contacts, each allowed to close by its gap in the next step of length ``|h|``."""
        B, N = q.shape[:2]
        geo = g["geo"]
        b, qi, obj_s, is_wall = g["b"], g["q"], g["obj_s"], g["is_wall"]
        movable = ctx["movable"] > 0
        s_movable = ~is_wall & movable[b, obj_s]
        rev = force_field.reverse_pairs(b, qi, g["s"], N + N_WALLS, s_movable)
        other = geo["gap"][rev.clamp(min=0)]
        deeper = (geo["gap"] < other) | ((geo["gap"] == other) & (qi < g["s"]))
        speculative = self.cfg.speculative_margin > 0 and float(h) != 0
        reach = self.cfg.speculative_margin if speculative else 0.0
        keep = (geo["gap"] < reach) & ((rev < 0) | deeper)
        if not bool(keep.any()):
            return q, qd
        b, qi, obj_s, s_movable = b[keep], qi[keep], obj_s[keep], s_movable[keep]
        n, arm, gap = geo["normal"][keep], geo["arm"][keep], geo["gap"][keep]
        q_pos, s_pos = g["q_pos"][keep], g["s_pos"][keep]
        if self.cfg.impulse_manifold:  # every sample within reach of a kept pair is a contact of its own
            p, k = (geo["sample_gap"][keep] < reach).nonzero(as_tuple=True)
            pk = keep.nonzero()[:, 0][p]
            b, qi, obj_s, s_movable, q_pos, s_pos = b[p], qi[p], obj_s[p], s_movable[p], q_pos[p], s_pos[p]
            n, arm, gap = geo["sample_normal"][pk, k], geo["sample_arm"][pk, k], geo["sample_gap"][pk, k]
        point = q_pos + arm
        on = movable.reshape(-1).to(q.dtype)
        inv_m = on / ctx["area"].reshape(-1)
        inv_i = on / ctx["inertia"].reshape(-1)
        c = impulses.Contacts(b * N + qi, torch.where(s_movable, b * N + obj_s, torch.full_like(b, -1)), arm,
                              point - s_pos, n, inv_m, inv_i)
        rho = ctx["extent"].reshape(-1)
        v, w = qd[..., :2].reshape(-1, 2), qd[..., 2].reshape(-1) / rho
        restitution, friction = self.contact_constants()
        gap_speed = gap.clamp(min=0) / abs(float(h)) if speculative else None
        v, w, _ = impulses.velocity_impulses(c, v, w, restitution, friction, self.cfg.impulse_iterations,
                                             BOUNCE_PX / contact.SCENE, gap_speed)
        dx, dphi = impulses.position_impulses(c, -gap - self.cfg.contact_slop_px / contact.SCENE)
        qd = torch.cat([v, (w * rho)[:, None]], -1).view(B, N, 3)
        return q + torch.cat([dx, (dphi * rho)[:, None]], -1).view(B, N, 3), qd

    def reseed(self, fields: set[str]) -> None:
        """Sets the learned parameters that the config fields ``fields`` start (``gravity``; under
        ``learn_impulse``, ``impulse_restitution`` and ``impulse_friction``) to the config's values, so that a
        test-time change of such a field takes effect; other fields are left alone."""
        with torch.no_grad():
            if "gravity" in fields:
                self.gravity.fill_(self.cfg.gravity)
            for i, name in enumerate(("impulse_restitution", "impulse_friction")):
                if self.cfg.learn_impulse and name in fields:
                    self.impulse_constants[i] = getattr(self.cfg, name)

    def contact_constants(self) -> tuple[torch.Tensor | float, torch.Tensor | float]:
        """The contact solver's restitution and Coulomb friction coefficient: learned (``learn_impulse``,
        clamped to ``[0, 1]`` and ``>= 0``) or the config's."""
        if not self.cfg.learn_impulse:
            return self.cfg.impulse_restitution, self.cfg.impulse_friction
        e, mu = self.impulse_constants.unbind()
        return e.clamp(0.0, 1.0), mu.clamp(min=0.0)

    @torch.no_grad()
    def overlap(self, q: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[B]`` the deepest overlap (scene units, 0 if none) of any movable object's outline in another
        object or a wall over the frames of ``q`` ``[B, T, N, 3]`` (``ctx`` completed by ``prepare``)."""
        B, T = q.shape[:2]
        worst = q.new_zeros(B)
        for t in range(T):
            g = self.pair_geometry(q[:, t], ctx, self.objects(q[:, t], torch.zeros_like(q[:, t]), ctx))
            depth = (-g["geo"]["gap"]).clamp(min=0)
            worst = worst.scatter_reduce(0, g["b"], depth, "amax")
        return worst

    def static_features(self, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[B, N, Fs]`` what the network knows of each object that a rollout does not change: its kind,
        mask embedding, log area and extent (the query features, and the first ones of the branch input)."""
        kind = torch.nn.functional.one_hot((ctx["color"] - 1).clamp(min=0), N_COLORS + N_WALLS).float()
        return torch.cat([kind, ctx["emb"], ctx["log_area"][..., None], ctx["extent"][..., None]], -1)

    def objects(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Per-object extent ``rho``, angular velocity ``omega`` and ``cos``, ``sin`` of the rotation since
        frame 0, all ``[B, N]``."""
        rho = ctx["extent"]
        phi = q[..., 2] / rho - ctx["theta0"]  # rotation since frame 0 (the canonical mask's pose)
        return {"rho": rho, "omega": qd[..., 2] / rho, "cos": phi.cos(), "sin": phi.sin()}

    def sources(self, used: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor],
                obj: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[U, Fb]`` branch input of the sources ``used`` ``[U]`` (flat ``b * (N + 4) + s``; ``s >= N`` is a
        wall, a source only, known by its kind alone): static features, cos, sin, ω, vx, vy."""
        N = qd.shape[1]
        b, s = used // (N + N_WALLS), used % (N + N_WALLS)
        o, wall = s.clamp(max=N - 1), s >= N
        rows = torch.cat([ctx["static"][b, o], obj["cos"][b, o, None], obj["sin"][b, o, None],
                          obj["omega"][b, o, None], qd[b, o, :2]], -1)
        walls = torch.nn.functional.one_hot(N_COLORS + (s - N).clamp(min=0), rows.shape[-1]).to(rows.dtype)
        return torch.where(wall[:, None], walls, rows)

    def pair_geometry(self, q: torch.Tensor, ctx: dict[str, torch.Tensor],
                      obj: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Every broad-phase pair ``(b, q, s)`` (source ``s >= N``: a wall), the source's pose (``s_pos``,
        ``s_cos``, ``s_sin``) and the contact geometry ``geo`` (``contact.pair_contact``: gap, normal, arm)."""
        N = q.shape[1]
        cos, sin = obj["cos"], obj["sin"]
        pos = q[..., :2]
        b, qi, si = self.candidates(pos, obj["rho"], ctx)
        obj_s, is_wall, wall = si.clamp(max=N - 1), si >= N, (si - N).clamp(min=0)
        q_pos = pos[b, qi]
        on_wall = torch.stack([torch.where(wall < 2, q_pos[:, 0], (wall == 3).float()),
                               torch.where(wall < 2, (wall == 1).float(), q_pos[:, 1])], -1)  # nearest wall point
        s_pos = torch.where(is_wall[:, None], on_wall, pos[b, obj_s])
        zero = torch.zeros_like(q_pos[:, 0])
        s_cos = torch.where(is_wall, zero + 1, cos[b, obj_s])
        s_sin = torch.where(is_wall, zero, sin[b, obj_s])
        s_radius = ctx["radius"][b, obj_s]
        s_kind = torch.where(is_wall, 2 + wall, (s_radius > 0).long())  # 0 SDF grid, 1 disc, 2-5 walls
        geo = self.contact(q_pos, cos[b, qi], sin[b, qi], b, qi, s_pos, s_cos, s_sin, s_kind, s_radius,
                           ctx["grid_id"][b, obj_s], ctx)
        return {"b": b, "q": qi, "s": si, "obj_s": obj_s, "is_wall": is_wall, "q_pos": q_pos, "s_pos": s_pos,
                "s_cos": s_cos, "s_sin": s_sin, "zero": zero, "geo": geo}

    def touching_pairs(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor],
                       obj: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Pairs ``(b, q, s)`` whose surfaces are within ``contact_margin`` (source ``s >= N``: a wall), their
        contact frame (``normal``, ``tangent``, ``arm``), ``gap`` (scene units) and trunk features
        ``[P, PAIR_FEATURES]``."""
        rho, omega, cos, sin = obj["rho"], obj["omega"], obj["cos"], obj["sin"]
        N = q.shape[1]
        g = self.pair_geometry(q, ctx, obj)
        if self.projects:  # Verlet projects the very positions it last evaluated forces at
            self._geometry = (q, ctx, g)
        b, qi, si, obj_s, is_wall, zero, geo = g["b"], g["q"], g["s"], g["obj_s"], g["is_wall"], g["zero"], g["geo"]
        q_pos, s_pos, s_cos, s_sin = g["q_pos"], g["s_pos"], g["s_cos"], g["s_sin"]
        near = geo["gap"] < self.cfg.contact_margin  # narrow phase
        if self.cfg.third_law != "off":  # a pair of movable objects is kept in both directions or in neither
            rev = reverse_pairs(b, qi, si, N, ctx["movable"])
            near = near | ((rev >= 0) & near[rev.clamp(min=0)])
        b, qi, si, obj_s, is_wall, zero = b[near], qi[near], si[near], obj_s[near], is_wall[near], zero[near]
        q_pos, s_pos, s_cos, s_sin = q_pos[near], s_pos[near], s_cos[near], s_sin[near]
        n, arm, gap = geo["normal"][near], geo["arm"][near], geo["gap"][near, None] / self.cfg.contact_margin
        s_vel = torch.where(is_wall[:, None], zero[:, None], qd[b, obj_s, :2])
        s_omega = torch.where(is_wall, zero, omega[b, obj_s])
        q_omega = omega[b, qi]
        cross = lambda w, r: w[:, None] * torch.stack([-r[:, 1], r[:, 0]], -1)  # noqa: E731 - ω × r in 2-D
        v_rel = qd[b, qi, :2] + cross(q_omega, arm) - s_vel - cross(s_omega, q_pos + arm - s_pos)  # at contact
        tangent = torch.stack([-n[:, 1], n[:, 0]], -1)
        d = q_pos - s_pos
        features = torch.cat([d, d.norm(dim=-1, keepdim=True), gap, (-gap).clamp(min=0), n, arm, v_rel,
                              (v_rel * n).sum(-1, keepdim=True), (v_rel * tangent).sum(-1, keepdim=True),
                              cos[b, qi, None], sin[b, qi, None], q_omega[:, None], s_cos[:, None], s_sin[:, None],
                              s_omega[:, None], torch.where(is_wall, zero, rho[b, obj_s])[:, None]], -1)
        out = {"b": b, "q": qi, "s": si, "normal": n, "tangent": tangent, "arm": arm, "gap": geo["gap"][near],
               "features": features}
        if self.cfg.third_law != "off":
            out["rev"] = reverse_pairs(b, qi, si, N, ctx["movable"])
        return out

    def contact_law(self, raw: torch.Tensor, pr: dict[str, torch.Tensor], obj: dict[str, torch.Tensor],
                    ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[P, 3]`` each pair's linear and angular acceleration of its query from the pair's DeepONet term
        ``raw`` ``[P, 3]``: repulsion along the normal, friction along the tangent, both acting at the contact
        point (hence a torque), plus (with ``free_torque``) a free torque per unit inertia."""
        N = obj["rho"].shape[1]
        b, qi, n, arm = pr["b"], pr["q"], pr["normal"], pr["arm"]
        scale = self.cfg.force_scale
        a = pair_acceleration(raw, n, pr["tangent"], self.cfg)  # [P, 2]
        if self.cfg.third_law != "off":
            a = equal_and_opposite(a, ctx["area"][b, qi], ctx["area"][b, pr["s"].clamp(max=N - 1)], pr["rev"],
                                   self.cfg.third_law)
        m_over_i = (ctx["area"] / ctx["inertia"])[b, qi]
        alpha = m_over_i * (arm[:, 0] * a[:, 1] - arm[:, 1] * a[:, 0])
        if self.cfg.free_torque:
            alpha = alpha + saturate(raw[:, 2] * scale, self.cfg.accel_max) / obj["rho"][b, qi]
        return torch.cat([a, alpha[:, None]], -1)

    def contact(self, q_pos, q_cos, q_sin, b, qi, s_pos, s_cos, s_sin, s_kind, s_radius, s_grid, ctx):
        """``contact.pair_contact`` for every pair; a disc query (one sample: its centre) is evaluated at one
        point instead of ``K`` identical ones. With ``impulse_manifold``, every sample's contact too (a disc's
        one sample, then ``K - 1`` that never touch: gap ``inf``)."""
        radius = ctx["radius"][b, qi]
        groups = [(radius > 0).nonzero()[:, 0], (radius <= 0).nonzero()[:, 0]]
        K = ctx["points"].shape[2]
        manifold = self.cfg.impulse_manifold
        sdf = self.bank.fine if self.cfg.sdf_cell == 1 else self.bank.sdf
        parts = []
        for idx, k in zip(groups, (1, K)):
            part = contact.pair_contact(q_pos[idx], q_cos[idx], q_sin[idx], ctx["points"][b[idx], qi[idx], :k],
                                        radius[idx], s_pos[idx], s_cos[idx], s_sin[idx], s_kind[idx],
                                        s_radius[idx], s_grid[idx], sdf, samples=manifold)
            if manifold and k < K:
                part = {key: pad_samples(v, K, float("inf") if key == "sample_gap" else 0.0)
                        if key.startswith("sample_") else v for key, v in part.items()}
            parts.append(part)
        back = torch.argsort(torch.cat(groups))  # the pairs' original order
        return {key: torch.cat([p[key] for p in parts])[back] for key in parts[0]}

    def candidates(self, pos: torch.Tensor, rho: torch.Tensor, ctx: dict[str, torch.Tensor]):
        """Broad phase: ``(b, q, s)`` of movable queries (``ctx['mov_b']``, ``ctx['mov_i']``, listed once per
        rollout by ``PhyreSimulator.prepare``) and the sources (objects, then walls) whose bounding circles
        come within ``contact_margin`` (or ``speculative_margin``) of them, in ``(b, q, s)`` order. Static objects are never queried, so
        the cost grows with movable objects times objects, not objects squared."""
        N = pos.shape[1]
        mb, mi = ctx["mov_b"], ctx["mov_i"]  # [M]
        p, r = pos[mb, mi], rho[mb, mi]  # [M, 2], [M]
        dist = (p[:, None] - pos[mb]).norm(dim=-1)  # [M, N]
        margin = max(self.cfg.contact_margin, self.cfg.speculative_margin)
        near = dist - r[:, None] - rho[mb] < margin
        near &= ctx["valid"][mb] & (torch.arange(N, device=pos.device) != mi[:, None])
        to_wall = torch.stack([p[:, 1], 1 - p[:, 1], p[:, 0], 1 - p[:, 0]], -1)  # [M, 4]
        near = torch.cat([near, to_wall - r[:, None] < margin], 1)
        m, s = near.nonzero(as_tuple=True)
        return mb[m], mi[m], s


class PhyreSimulator(LearnedSimulator):
    """``LearnedSimulator`` whose context is completed from the attached mask bank before each rollout."""

    splits_by_member = False  # the context lists movable objects and queries by flat index over the batch

    def attach(self, bank: MaskBank) -> "PhyreSimulator":
        self.force.bank = bank
        return self

    def prepare(self, ctx: dict[str, torch.Tensor], q0: torch.Tensor) -> dict[str, torch.Tensor]:
        bank = self.force.bank
        if bank is None:
            raise RuntimeError("no mask bank attached: call model.attach(bank) before simulating")
        ids = ctx["obj_id"]
        cpu = ids.cpu()
        area, inertia, extent = (getattr(bank, k)[cpu].to(q0.device) for k in ("area", "inertia", "extent"))
        out = dict(ctx)
        out["extent"] = extent
        out["log_area"] = torch.log(area.clamp(min=1e-6))
        # rotation is measured from the canonical mask's pose: frame 0 of the trajectory
        out["theta0"] = ctx["theta0"] if "theta0" in ctx else q0[..., 2] / extent
        out["valid"] = ctx.get("valid", torch.ones_like(ids, dtype=torch.bool))
        out["mass"] = torch.stack([area, area, inertia], -1).clamp(min=1e-9)
        out["area"], out["inertia"] = area.clamp(min=1e-9), inertia.clamp(min=1e-12)
        out["emb"] = self.force.embed(ids)
        out["radius"], out["grid_id"] = bank.radius[cpu].to(q0.device), bank.grid_id[cpu].to(q0.device)
        out["points"] = bank.points[cpu].to(q0.device)
        # fixed during the rollout, so computed once instead of at every force evaluation
        out["mov_b"], out["mov_i"] = (ctx["movable"] > 0).nonzero(as_tuple=True)
        out["static"] = self.force.static_features(out)  # [B, N, Fs]
        out["query_term"] = self.force.field.query_term(out["static"].view(1, -1, out["static"].shape[-1]))
        if self.force.cfg.rest_speed_px > 0:
            out["still_s"] = torch.zeros(ids.shape, device=q0.device)  # how long each body has been slow
        return out

    def rollout(self, q0, qd0, ctx, times):
        return super().rollout(q0, qd0, self.prepare(ctx, q0), times)

    def overlap(self, q: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[B]`` deepest overlap (scene units) of a movable object over the frames of ``q`` ``[B, T, N, 3]``."""
        return self.force.overlap(q, self.prepare(ctx, q[:, 0]))

    def simulate(self, traj, frames=None, start=0):
        # padding objects must not act as sources: the force model reads them from ctx
        return super().simulate(dataclasses.replace(traj, ctx={**traj.ctx, "valid": traj.valid}), frames, start)


@register_model("phyre_nff", PhyreNFFConfig, domain="phyre")
def build_phyre_nff(cfg: PhyreNFFConfig) -> PhyreSimulator:
    return PhyreSimulator(PhyreForce(cfg), dims=3, integrator=cfg.integrator, mass="explicit")
