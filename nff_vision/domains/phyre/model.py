"""The vision NFF for PHYRE: mask embeddings → DeepONet forces and torques → rigid-body integration.

Every object is a rigid body with state ``q = (x, y, ρθ)``, ``qd = (vx, vy, ρω)`` (see ``states``). Its
shape enters only through the embedding of its canonical mask (``vision.encoder.MaskEncoder``), computed
once per object and rollout. The force on a movable object is the DeepONet sum (eq. 1) over its
neighbours — other objects whose extents come within ``contact_margin``, and the scene's four walls,
which phyre does not draw but simulates — plus gravity. The network predicts force per unit mass (and
torque per unit inertia), so small objects are not amplified by a division; static objects never move.
"""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from ...core.dynamics import LearnedSimulator
from ...core.force_field import DeepONetField
from ...core.integrate import IntegratorConfig
from ...core.registry import register_model
from ...vision.encoder import MaskEncoder
from .states import MaskBank

N_COLORS = 6  # red, green, blue, purple, gray, black
N_WALLS = 4  # bottom, top, left, right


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
    integrator: IntegratorConfig = dataclasses.field(
        default_factory=lambda: IntegratorConfig(method="euler", step_size=0.025))

    def __post_init__(self) -> None:
        self.channels = tuple(self.channels)


class PhyreForce(nn.Module):
    """Generalised force ``[B, N, 3]`` on every object from mask embeddings and states."""

    def __init__(self, cfg: PhyreNFFConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = MaskEncoder(cfg.channels, backend=cfg.encoder_backend)
        E = self.encoder.out_dim
        kinds = N_COLORS + N_WALLS
        self.branch_in = kinds + E + 2 + 5  # kind, embedding, log area, extent, cos, sin, ω, vx, vy
        self.trunk_in = 13 + (kinds + E + 2) + 1  # relative state and gap, query kind/shape/size, source size
        self.field = DeepONetField(self.branch_in, self.trunk_in, 3, hidden=cfg.hidden, layers=cfg.layers)
        self.gravity = nn.Parameter(torch.tensor(float(cfg.gravity)))
        self.bank: MaskBank | None = None

    def embed(self, obj_id: torch.Tensor) -> torch.Tensor:
        """``[B, N, E]`` embeddings of the bank masks ``obj_id`` ``[B, N]`` (each distinct mask encoded once)."""
        if self.bank is None:
            raise RuntimeError("no mask bank attached: call model.attach(bank) before simulating")
        ids, inverse = torch.unique(obj_id.cpu(), return_inverse=True)
        masks = self.bank.subset(ids)
        masks.coords = masks.coords.to(obj_id.device)
        return self.encoder(masks)[inverse.to(obj_id.device)]

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        B, N = q.shape[:2]
        dev = q.device
        rho = ctx["extent"]  # [B, N]
        phi = q[..., 2] / rho - ctx["theta0"]  # rotation since frame 0 (the canonical mask's pose)
        omega = qd[..., 2] / rho
        kind = torch.nn.functional.one_hot((ctx["color"] - 1).clamp(min=0), N_COLORS + N_WALLS).float()
        obj = torch.cat([kind, ctx["emb"], ctx["log_area"][..., None], rho[..., None], phi.cos()[..., None],
                         phi.sin()[..., None], omega[..., None], qd[..., :2]], -1)  # [B, N, Fb]
        # the four walls as extra sources: no shape, no motion, at the query's projection onto them
        walls = torch.zeros(B, N_WALLS, obj.shape[-1], device=dev)
        walls[..., N_COLORS + torch.arange(N_WALLS)] = torch.eye(N_WALLS, device=dev)
        source = torch.cat([obj, walls], 1)  # [B, M, Fb], M = N + 4
        pos = q[..., :2]
        wall_pos = torch.stack([torch.stack([pos[..., 0], torch.zeros_like(pos[..., 0])], -1),
                                torch.stack([pos[..., 0], torch.ones_like(pos[..., 0])], -1),
                                torch.stack([torch.zeros_like(pos[..., 1]), pos[..., 1]], -1),
                                torch.stack([torch.ones_like(pos[..., 1]), pos[..., 1]], -1)], 2)  # [B, N, 4, 2]
        src_pos = torch.cat([pos[:, None].expand(B, N, N, 2), wall_pos], 2)  # [B, Nq, M, 2]
        zeros = torch.zeros(B, N_WALLS, device=dev)
        src_vel = torch.cat([qd[..., :2], torch.zeros(B, N_WALLS, 2, device=dev)], 1)  # [B, M, 2]
        src_rho = torch.cat([rho, zeros], 1)
        src_omega = torch.cat([omega, zeros], 1)
        src_phi = torch.cat([phi, zeros], 1)
        d = pos[:, :, None] - src_pos  # [B, Nq, M, 2] query minus source
        dist = d.norm(dim=-1, keepdim=True)
        gap = dist - rho[:, :, None, None] - src_rho[:, None, :, None]
        M = N + N_WALLS
        ex = lambda t: t[:, :, None].expand(B, N, M, t.shape[-1])  # noqa: E731 - query features per pair
        es = lambda t: t[:, None].expand(B, N, M, t.shape[-1])  # noqa: E731 - source features per pair
        query = obj[..., :N_COLORS + N_WALLS + ctx["emb"].shape[-1] + 2]  # kind, embedding, log area, ρ
        pair = torch.cat([d, dist, ex(qd[..., :2]) - es(src_vel), ex(phi.cos()[..., None]), ex(phi.sin()[..., None]),
                          ex(omega[..., None]), es(src_omega[..., None]), es(src_phi.cos()[..., None]),
                          es(src_phi.sin()[..., None]), gap, gap.clamp(max=0), ex(query), es(src_rho[..., None])],
                         -1)  # [B, Nq, M, Fp]
        valid = ctx["valid"]
        src_valid = torch.cat([valid, torch.ones(B, N_WALLS, dtype=torch.bool, device=dev)], 1)
        near = gap[..., 0] < self.cfg.contact_margin
        self_pair = torch.eye(N, M, dtype=torch.bool, device=dev)[None]
        mask = (ctx["movable"] > 0)[:, :, None] & src_valid[:, None, :] & near & ~self_pair  # [B, N, M]
        # DeepONetField expects square [B, M, M] masks: walls are sources only
        sq = torch.zeros(B, M, M, dtype=torch.bool, device=dev)
        sq[:, :N] = mask
        pair_sq = torch.zeros(B, M, M, pair.shape[-1], device=dev, dtype=pair.dtype)
        pair_sq[:, :N] = pair
        acc = self.field(source, pair_sq, sq)[:, :N]  # [B, N, 3] per unit mass / inertia
        acc = acc + torch.stack([torch.zeros_like(self.gravity), self.gravity, torch.zeros_like(self.gravity)])
        acc = acc * torch.stack([torch.ones_like(rho), torch.ones_like(rho), rho], -1)  # angle coordinate ρθ
        return acc * ctx["mass"]  # LearnedSimulator divides by the mass again


class PhyreSimulator(LearnedSimulator):
    """``LearnedSimulator`` whose context is completed from the attached mask bank before each rollout."""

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
        out["emb"] = self.force.embed(ids)
        return out

    def rollout(self, q0, qd0, ctx, times):
        return super().rollout(q0, qd0, self.prepare(ctx, q0), times)

    def simulate(self, traj, frames=None, start=0):
        # padding objects must not act as sources: the force model reads them from ctx
        return super().simulate(dataclasses.replace(traj, ctx={**traj.ctx, "valid": traj.valid}), frames, start)


@register_model("phyre_nff", PhyreNFFConfig)
def build_phyre_nff(cfg: PhyreNFFConfig) -> PhyreSimulator:
    return PhyreSimulator(PhyreForce(cfg), dims=3, integrator=cfg.integrator, mass="explicit")
