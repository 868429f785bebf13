"""The N-body Neural Force Field: source mass -> branch; receiver mass and relative position -> trunk."""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from ...core.dynamics import LearnedSimulator
from ...core.force_field import DeepONetField, PairMLPField
from ...core.integrate import IntegratorConfig
from ...core.registry import register_model


@dataclasses.dataclass
class NBodyNFFConfig:
    """Paper defaults (Appendix C.1; Table 2's main column integrates with Euler at 1e-3)."""

    hidden: int = 256
    layers: int = 3
    newton3: bool = False  # antisymmetric pair forces (momentum conserved); not in the paper
    operator: str = "deeponet"  # "mlp" = the paper's "w/o NOL" ablation (one MLP per pair, no branch x trunk)

    def __post_init__(self) -> None:
        if self.operator not in ("deeponet", "mlp"):
            raise ValueError(f"operator must be 'deeponet' or 'mlp', got {self.operator!r}")
        if self.operator == "mlp" and self.newton3:
            raise ValueError("newton3 is implemented for the DeepONet operator only")
    integrator: IntegratorConfig = dataclasses.field(default_factory=IntegratorConfig)


def interaction_mask(valid: torch.Tensor) -> torch.Tensor:
    """``[B, N, N]``: every real body attracts every other real body (no self-pairs, no padding)."""
    eye = torch.eye(valid.shape[1], dtype=torch.bool, device=valid.device)
    return valid[:, :, None] & valid[:, None, :] & ~eye


class NBodyForce(nn.Module):
    """Force on each body: ``sum_s W(f_theta(m_s) * f_phi(m_q, x_q - x_s)) + b``."""

    def __init__(self, hidden: int = 256, layers: int = 3, newton3: bool = False, operator: str = "deeponet"):
        super().__init__()
        if operator == "mlp":
            self.field = PairMLPField(branch_in=1, trunk_in=4, out_dim=3, hidden=hidden, layers=layers)
        else:
            self.field = DeepONetField(branch_in=1, trunk_in=4, out_dim=3, hidden=hidden, layers=layers,
                                       antisymmetric=newton3)

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        m = ctx["mass"]  # [B, N]
        B, N = m.shape
        rel = q[:, :, None, :] - q[:, None, :, :]  # [B, Nq, Ns, 3]: query minus source
        pair = torch.cat([m[:, :, None, None].expand(B, N, N, 1), rel], -1)  # [B, Nq, Ns, 4]
        return self.field(m[..., None], pair, interaction_mask(ctx["movable"] > 0))  # [B, N, 3]


@register_model("nbody_nff", NBodyNFFConfig)
def build_nbody_nff(cfg: NBodyNFFConfig) -> LearnedSimulator:
    return LearnedSimulator(NBodyForce(cfg.hidden, cfg.layers, cfg.newton3, cfg.operator), dims=3, integrator=cfg.integrator,
                            mass="explicit")


class NewtonForce(nn.Module):
    """The exact law, ``F_q = sum_s G m_q m_s (x_s - x_q) / |x_s - x_q|^3`` (G = 1): an oracle for tests and plots."""

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        m = ctx["mass"]
        d = q[:, None, :, :] - q[:, :, None, :]  # [B, Nq, Ns, 3]: source minus query
        r = d.norm(dim=-1, keepdim=True).clamp(min=1e-12)
        mask = interaction_mask(ctx["movable"] > 0)[..., None]
        return (m[:, :, None, None] * m[:, None, :, None] * d / r ** 3 * mask).sum(2)
