"""GraphODE (Poli et al., 2019; second order as in HOPE, Luo et al., 2023): a message-passing GNN gives
each object's acceleration, integrated by the core's ODE solver.

    h^0_i = W [v_i, scalars];  e_ij = phi_e([h_i, h_j, x_i - x_j, v_i - v_j]);  h_i <- h_i + phi_h([h_i, sum_j e_ij])
    a_i = W_out h^L_i

Unlike the NFF it passes messages over L rounds and predicts accelerations directly (no per-pair force,
no mass); unlike SEGNO it is not equivariant.
"""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from ..core.dynamics import LearnedSimulator
from ..core.force_field import mlp
from ..core.integrate import IntegratorConfig
from ..core.registry import register_model
from .graph import GraphConfig, node_scalars, pairs, scatter_sum


@dataclasses.dataclass
class GraphODEConfig(GraphConfig):
    integrator: IntegratorConfig = dataclasses.field(
        default_factory=lambda: IntegratorConfig(method="verlet", step_size=0.1))


class GraphODEAcceleration(nn.Module):
    def __init__(self, cfg: GraphODEConfig):
        super().__init__()
        self.cfg, d, hid, self.uses_time = cfg, cfg.dims, cfg.hidden, cfg.uses_time
        self.embed = nn.Linear(d + len(cfg.node_ctx), hid)
        self.edges = nn.ModuleList(nn.Sequential(mlp(2 * hid + 2 * d, hid, hid, 2), nn.ReLU()) for _ in range(cfg.layers))
        self.nodes = nn.ModuleList(mlp(2 * hid, hid, hid, 2) for _ in range(cfg.layers))
        self.out = nn.Linear(hid, d)

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor]) -> torch.Tensor:
        B, N, _ = q.shape
        b, i, j = pairs(ctx, self.cfg.exists, q)
        h = self.embed(torch.cat([qd, node_scalars(ctx, self.cfg.node_ctx, q)], -1))
        rel = torch.cat([q[b, i] - q[b, j], qd[b, i] - qd[b, j]], -1)
        for edge, node in zip(self.edges, self.nodes):
            e = edge(torch.cat([h[b, i], h[b, j], rel.to(h.dtype)], -1))
            h = h + node(torch.cat([h, scatter_sum(e, b, i, B, N).to(h.dtype)], -1))
        return self.out(h)


@register_model("graph_ode", GraphODEConfig)
def build_graph_ode(cfg: GraphODEConfig) -> LearnedSimulator:
    cfg.only_basic("graph_ode")
    return LearnedSimulator(GraphODEAcceleration(cfg), cfg.dims, cfg.integrator, mass="none")
