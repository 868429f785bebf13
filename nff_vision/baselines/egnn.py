"""E(n)-equivariant graph networks: EGNN (Satorras et al., 2021) as a discrete transition, and SEGNO
(Yang et al., 2024), a second-order equivariant graph neural ODE.

Messages see only invariants (``|x_i - x_j|^2``, ``|v_i - v_j|^2``, speeds, object scalars); vectors are
built from ``x_i - x_j`` and ``v_i``, so both models commute with rotations, reflections and translations.

- EGNN, per layer l (step ``h / L``):  ``m_ij = phi_e(h_i, h_j, |x_i - x_j|^2, |v_i - v_j|^2)``,
  ``v_i <- phi_v(h_i) v_i + mean_j (x_i - x_j) phi_x(m_ij)``, ``x_i <- x_i + (h / L) v_i``,
  ``h_i <- h_i + phi_h(h_i, sum_j m_ij)``; the state after L layers is the next frame's.
- SEGNO: L - 1 such layers update ``h`` at fixed ``x, v``; the last gives the acceleration
  ``a_i = phi_v(h_i) v_i + mean_j (x_i - x_j) phi_x(m_ij)``, integrated by the core's ODE solver.
"""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from ..core.dynamics import DiscreteSimulator, LearnedSimulator
from ..core.force_field import mlp
from ..core.integrate import IntegratorConfig
from ..core.registry import register_model
from .graph import GraphConfig, degree, node_scalars, pairs, scatter_sum


class EquivariantLayer(nn.Module):
    """One message-passing layer: invariant messages, equivariant vector update, residual node update."""

    def __init__(self, hidden: int):
        super().__init__()
        self.edge = nn.Sequential(mlp(2 * hidden + 2, hidden, hidden, 2), nn.SiLU())
        self.coord = mlp(hidden, hidden, 1, 2)
        self.vel = mlp(hidden, hidden, 1, 2)
        self.node = mlp(2 * hidden, hidden, hidden, 2)
        for head in (self.coord[-1], self.vel[-1]):  # start near v' = v, no pair term
            nn.init.zeros_(head.bias)
            head.weight.data.mul_(0.01)

    def messages(self, h, x, v, b, i, j):
        d = x[b, i] - x[b, j]  # [P, D] receiver minus sender
        inv = torch.cat([(d ** 2).sum(-1, keepdim=True), ((v[b, i] - v[b, j]) ** 2).sum(-1, keepdim=True)], -1)
        return d, self.edge(torch.cat([h[b, i], h[b, j], inv.to(h.dtype)], -1))

    def vector(self, h, v, d, m, b, i, deg):
        """``[B, N, D]``: ``phi_v(h) v + mean_j d_ij phi_x(m_ij)``."""
        B, N = v.shape[:2]
        pair = scatter_sum(d * self.coord(m).float(), b, i, B, N) / deg
        return (1 + self.vel(h).float()) * v + pair

    def update(self, h, m, b, i):
        B, N = h.shape[:2]
        return h + self.node(torch.cat([h, scatter_sum(m, b, i, B, N).to(h.dtype)], -1))


def embed_invariants(embed: nn.Module, qd: torch.Tensor, ctx, keys) -> torch.Tensor:
    return embed(torch.cat([qd.norm(dim=-1, keepdim=True), node_scalars(ctx, keys, qd)], -1))


@dataclasses.dataclass
class EGNNConfig(GraphConfig):
    layers: int = 4  # the EGNN paper's N-body setting
    substeps: int = 1


class EGNNTransition(nn.Module):
    def __init__(self, cfg: EGNNConfig):
        super().__init__()
        self.cfg, self.uses_time = cfg, cfg.uses_time
        self.embed = nn.Linear(1 + len(cfg.node_ctx), cfg.hidden)
        self.layers = nn.ModuleList(EquivariantLayer(cfg.hidden) for _ in range(cfg.layers))

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor], h: float):
        B, N, _ = q.shape
        b, i, j = pairs(ctx, self.cfg.exists, q)
        deg = degree(b, i, B, N, q)
        feat, x, v = embed_invariants(self.embed, qd, ctx, self.cfg.node_ctx), q, qd
        for layer in self.layers:
            d, m = layer.messages(feat, x, v, b, i, j)
            v = layer.vector(feat, v, d, m, b, i, deg)
            x = x + (h / len(self.layers)) * v
            feat = layer.update(feat, m, b, i)
        return x, v


@register_model("egnn", EGNNConfig)
def build_egnn(cfg: EGNNConfig) -> DiscreteSimulator:
    cfg.only_basic("egnn")
    return DiscreteSimulator(EGNNTransition(cfg), cfg.dims, cfg.substeps)


@dataclasses.dataclass
class SEGNOConfig(GraphConfig):
    integrator: IntegratorConfig = dataclasses.field(
        default_factory=lambda: IntegratorConfig(method="verlet", step_size=0.1))  # as the NFF checkpoint


class SEGNOAcceleration(nn.Module):
    def __init__(self, cfg: SEGNOConfig):
        super().__init__()
        self.cfg, self.uses_time = cfg, cfg.uses_time
        self.embed = nn.Linear(1 + len(cfg.node_ctx), cfg.hidden)
        self.layers = nn.ModuleList(EquivariantLayer(cfg.hidden) for _ in range(cfg.layers))

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        B, N, _ = q.shape
        b, i, j = pairs(ctx, self.cfg.exists, q)
        feat = embed_invariants(self.embed, qd, ctx, self.cfg.node_ctx)
        for layer in self.layers[:-1]:
            feat = layer.update(feat, layer.messages(feat, q, qd, b, i, j)[1], b, i)
        last = self.layers[-1]
        d, m = last.messages(feat, q, qd, b, i, j)
        return last.vector(feat, qd, d, m, b, i, degree(b, i, B, N, q)) - qd  # phi_v v - v + pair term


@register_model("segno", SEGNOConfig)
def build_segno(cfg: SEGNOConfig) -> LearnedSimulator:
    cfg.only_basic("segno")
    return LearnedSimulator(SEGNOAcceleration(cfg), cfg.dims, cfg.integrator, mass="none")
