"""The N-body Neural Force Field: source mass -> branch; receiver mass and relative position -> trunk."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from ...core.augment import random_rotations, register_augment
from ...core.data import Trajectories
from ...core.dynamics import LearnedSimulator
from ...core.force_field import DeepONetField, PairMLPField, gather_pairs, rows
from ...core.integrate import IntegratorConfig
from ...core.registry import register_model


@dataclasses.dataclass
class NBodyNFFConfig:
    """Paper defaults (Appendix C.1; Table 2's main column integrates with Euler at 1e-3)."""

    hidden: int = 256
    # linear layers per network: the official implementation's "3-layer MLP" is Linear(in, H) + 3 x [ReLU,
    # Linear(H, H)] (397k parameters in all), so 4 here. Trained 700 epochs without augmentation it overfits
    # (validation loss rises from epoch 50); with rotated segments (train.augment=rotate) it does not, and
    # that is the shipped checkpoint (docs/RESULTS.md, "rotation augmentation").
    layers: int = 4
    newton3: bool = False  # antisymmetric pair forces (momentum conserved); not in the paper
    operator: str = "deeponet"  # "mlp" = the paper's "w/o NOL" ablation (one MLP per pair, no branch x trunk)
    # what the trunk sees of a pair besides the receiver's mass: "relative" = x_q - x_s (the paper's state);
    # "distance" = that plus |x_q - x_s| and the unit vector (x_q - x_s) / |x_q - x_s| (not in the paper);
    # "inverse" = "distance" plus 1/r and (x_q - x_s) / r^3, with r clamped below at INVERSE_MIN_R (not in
    # the paper): a ReLU network extrapolates linearly in its inputs, so a force that is linear in these
    # features at the training distances stays so at the short range the training split rarely shows
    pair_features: str = "relative"
    # what the DeepONet's output is: "force" (the paper's: dv/dt = F / m of the receiver) or "field", the force
    # per unit receiver mass (F = m_q x output, so dv/dt = output). Gravity's acceleration does not depend on
    # the receiver's own mass; as a force the network must learn F proportional to m_q, and it extrapolated
    # that badly to the cross split's heavier receivers (0.05-0.15; training 0.05-0.1). Not in the paper; the
    # shipped checkpoint uses "field" (docs/RESULTS.md, N-body ablations).
    output: str = "force"
    # multiply the branch's output by the source's mass, so that a pair's force is m_s times a function the
    # networks learn (gravity is proportional to the source's mass; cross has orbiting sources up to 0.15,
    # training 0.05-0.1). Not in the paper; the receiver-side counterpart is output="field"
    source_scaled: bool = False

    def __post_init__(self) -> None:
        if self.operator not in ("deeponet", "mlp"):
            raise ValueError(f"operator must be 'deeponet' or 'mlp', got {self.operator!r}")
        if self.pair_features not in PAIR_FEATURES:
            raise ValueError(f"pair_features must be one of {list(PAIR_FEATURES)}, got {self.pair_features!r}")
        if self.output not in ("force", "field"):
            raise ValueError(f"output must be 'force' or 'field', got {self.output!r}")
        if self.output == "field" and self.newton3:
            raise ValueError("newton3 needs output='force' (an antisymmetric field times unequal masses is not)")
        if self.source_scaled and self.operator != "deeponet":
            raise ValueError("source_scaled scales the DeepONet's branch; operator='mlp' has none")
        if self.operator == "mlp" and self.newton3:
            raise ValueError("newton3 is implemented for the DeepONet operator only")
    integrator: IntegratorConfig = dataclasses.field(default_factory=IntegratorConfig)


def not_in_paper(mc: dict) -> list[str]:
    """The structural settings of a saved ``NBodyNFFConfig`` dict that depart from the paper's, in words (for
    model cards and ablation tables): trunk features and source-mass scaling."""
    parts = []
    if mc.get("pair_features", "relative") != "relative":
        parts.append(f"{mc['pair_features']} pair features")
    if mc.get("source_scaled"):
        parts.append("branch scaled by the source mass")
    return parts


PAIR_FEATURES = {"relative": 3, "distance": 7, "inverse": 11}  # features per pair, besides the receiver's mass
INVERSE_MIN_R = 0.01  # below this separation the "inverse" features stop growing (bodies are points here)


def pair_features(rel: torch.Tensor, kind: str) -> torch.Tensor:
    """``[..., F]`` trunk features of relative positions ``rel`` ``[..., 3]`` (see ``NBodyNFFConfig``)."""
    if kind == "relative":
        return rel
    r = rel.norm(dim=-1, keepdim=True)
    near = [rel, r, rel / r.clamp(min=1e-6)]
    if kind == "inverse":
        rc = r.clamp(min=INVERSE_MIN_R)
        near += [1.0 / rc, rel / rc**3]
    return torch.cat(near, -1)


def interaction_mask(valid: torch.Tensor) -> torch.Tensor:
    """``[B, N, N]``: every real body attracts every other real body (no self-pairs, no padding)."""
    eye = torch.eye(valid.shape[1], dtype=torch.bool, device=valid.device)
    return valid[:, :, None] & valid[:, None, :] & ~eye


def pairs_of(ctx: dict[str, torch.Tensor]) -> torch.Tensor:
    """``[B, N, N]`` (query, source) pairs a force law sums over: ``ctx["pairs"]`` where a caller restricts
    them (``MixedForce``), every pair of real bodies otherwise."""
    return ctx["pairs"] if "pairs" in ctx else interaction_mask(ctx["movable"] > 0)


class NBodyForce(nn.Module):
    """Force on each body: ``sum_s W(f_theta(m_s) * f_phi(m_q, x_q - x_s)) + b`` (times ``m_q`` for a field)."""

    def __init__(self, hidden: int = 256, layers: int = 3, newton3: bool = False, operator: str = "deeponet",
                 features: str = "relative", output: str = "force", source_scaled: bool = False):
        super().__init__()
        self.features, self.per_unit_mass, self.source_scaled = features, output == "field", source_scaled
        trunk_in = 1 + PAIR_FEATURES[features]
        if operator == "mlp":
            self.field = PairMLPField(branch_in=1, trunk_in=trunk_in, out_dim=3, hidden=hidden, layers=layers)
        else:
            self.field = DeepONetField(branch_in=1, trunk_in=trunk_in, out_dim=3, hidden=hidden, layers=layers,
                                       antisymmetric=newton3)

    def prepare(self, ctx: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Once per rollout: the branch sees only the source's mass, which never changes."""
        if isinstance(self.field, DeepONetField):
            ctx = {**ctx, "branch": self.branch(ctx["mass"])}
        return ctx

    def branch(self, m: torch.Tensor) -> torch.Tensor:
        """``[B, N, H]`` f_theta over each source's mass ``m`` ``[B, N]`` (times ``m`` where source-scaled)."""
        out = self.field.branch(m[..., None])
        return out * m[..., None] if self.source_scaled else out

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        f = self.pair_sum(q, ctx)  # [B, N, 3]
        return f * ctx["mass"][..., None] if self.per_unit_mass else f

    def pair_sum(self, q: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[B, N, 3]``: the DeepONet's output summed over each body's sources."""
        m = ctx["mass"]  # [B, N]
        B, N = m.shape
        mask = pairs_of(ctx)
        field = self.field
        if isinstance(field, DeepONetField) and not field.antisymmetric:  # only the interacting pairs
            b, qi, si = gather_pairs(mask)
            iq, is_ = b * N + qi, b * N + si
            rel = rows(q, iq) - rows(q, is_)  # [P, 3]: query minus source
            pair = torch.cat([rows(m[..., None], iq), pair_features(rel, self.features)], -1)  # [P, 1 + F]
            branch = ctx["branch"] if "branch" in ctx else self.branch(m)
            return field.forward_pairs(m[..., None], pair, b, qi, si, N, branch=branch)  # [B, N, 3]
        rel = pair_features(q[:, :, None, :] - q[:, None, :, :], self.features)  # [B, Nq, Ns, F]: query - source
        pair = torch.cat([m[:, :, None, None].expand(B, N, N, 1), rel], -1)  # [B, Nq, Ns, 1 + F]
        if isinstance(field, DeepONetField):
            return field(m[..., None], pair, mask, branch=ctx["branch"] if "branch" in ctx else self.branch(m))
        return field(m[..., None], pair, mask)


@register_model("nbody_nff", NBodyNFFConfig, domain="nbody")
def build_nbody_nff(cfg: NBodyNFFConfig) -> LearnedSimulator:
    force = NBodyForce(cfg.hidden, cfg.layers, cfg.newton3, cfg.operator, cfg.pair_features, cfg.output,
                       cfg.source_scaled)
    return LearnedSimulator(force, dims=3, integrator=cfg.integrator, mass="explicit")


class NewtonForce(nn.Module):
    """The exact law, ``F_q = sum_s G m_q m_s (x_s - x_q) / |x_s - x_q|^3`` (G = 1): an oracle for tests and plots."""

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        m = ctx["mass"]
        d = q[:, None, :, :] - q[:, :, None, :]  # [B, Nq, Ns, 3]: source minus query
        r = d.norm(dim=-1, keepdim=True).clamp(min=1e-12)
        mask = pairs_of(ctx)[..., None]
        return (m[:, :, None, None] * m[:, None, :, None] * d / r ** 3 * mask).sum(2)


def central_pairs(ctx: dict[str, torch.Tensor]) -> torch.Tensor:
    """``[B, N, N]`` the pairs that involve each scene's heaviest body (the central mass), either way round."""
    heavy = torch.nn.functional.one_hot(ctx["mass"].argmax(1), ctx["mass"].shape[1]).bool()  # [B, N]
    return heavy[:, :, None] | heavy[:, None, :]


class MixedForce(nn.Module):
    """Two pairwise force laws on complementary pairs: ``first`` where ``select(ctx)`` ``[B, N, N]`` holds,
    ``second`` on every other pair of real bodies. E.g. a learned central pull with Newton's law between the
    orbiting bodies, to see which pairs a model's error comes from (``scripts/studies/nbody_plan_floor.py``).

    Only ``first`` may precompute per rollout (``prepare``); ``second`` must need no preparation.
    """

    def __init__(self, first: nn.Module, second: nn.Module, select):
        super().__init__()
        if hasattr(second, "prepare"):
            raise ValueError("MixedForce: the second force law must not need prepare(); pass it first")
        self.first, self.second, self.select = first, second, select

    def prepare(self, ctx: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return self.first.prepare(ctx) if hasattr(self.first, "prepare") else ctx

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        every = interaction_mask(ctx["movable"] > 0)
        chosen = every & self.select(ctx)
        return (self.first(q, qd, {**ctx, "pairs": chosen}).to(q.dtype)
                + self.second(q, qd, {**ctx, "pairs": every & ~chosen}).to(q.dtype))


@register_augment("rotate")
def rotate_segments(batch: Trajectories, gen: torch.Generator) -> Trajectories:
    """Each segment turned by its own random rotation (Haar on SO(3)); masses unchanged.

    Gravity is isotropic, so a rotated trajectory is as real as the one REBOUND produced: the field sees
    every direction of every separation instead of the planes of 200 orbits (not in the paper).
    """
    rot = random_rotations(len(batch), 3, gen).to(batch.q)  # [S, 3, 3]
    turn = lambda x: torch.einsum("sij,stnj->stni", rot, x)  # noqa: E731
    return dataclasses.replace(batch, q=turn(batch.q), qd=turn(batch.qd))
