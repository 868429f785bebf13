"""Interaction Network (Battaglia et al., 2016): a learned discrete state transition, the paper's "w/o ODE".

    e_ij = phi_R([h_i, h_j, x_i - x_j, v_i - v_j])       relation model, once per ordered pair
    (r_x, r_v)_i = phi_O([h_i, sum_j e_ij])             object model
    x_i' = x_i + h r_x,   v_i' = v_i + h r_v           one step of size h (no ODE: r_x is learned, not v)

with ``h_i = [v_i, absolute coordinates, object scalars]`` and the pair's own fields (I-PHYRE: joint,
spring, rest length) beside the differences. Paper sizes: 3-layer MLPs of width 256 (Appendix C.1).
"""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from ..core.dynamics import DiscreteSimulator
from ..core.force_field import mlp
from ..core.registry import register_model
from .graph import GraphConfig, edge_scalars, node_features, node_width, pairs, scatter_sum


@dataclasses.dataclass
class InteractionNetworkConfig(GraphConfig):
    substeps: int = 1  # transitions per frame (the paper's w/o-ODE column: 20, a 5e-3 step on 0.1 frames)


class InteractionTransition(nn.Module):
    def __init__(self, cfg: InteractionNetworkConfig):
        super().__init__()
        node, d = node_width(cfg), cfg.dims
        self.cfg, self.uses_time = cfg, cfg.uses_time
        self.relation = mlp(2 * node + 2 * d + len(cfg.edge_ctx), cfg.hidden, cfg.hidden, cfg.layers)
        self.object = mlp(node + cfg.hidden, cfg.hidden, 2 * d, cfg.layers)

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor], h: float):
        B, N, D = q.shape
        node = node_features(q, qd, ctx, self.cfg)  # [B, N, F]
        b, i, j = pairs(ctx, self.cfg.exists, q, self.cfg.receivers)
        edge = edge_scalars(ctx, self.cfg.edge_ctx, b, i, j, q)
        e = self.relation(torch.cat([node[b, i], node[b, j], q[b, i] - q[b, j], qd[b, i] - qd[b, j], edge], -1))
        rate = self.object(torch.cat([node, scatter_sum(e, b, i, B, N).to(node.dtype)], -1)).float()
        return q + h * rate[..., :D], qd + h * rate[..., D:]


@register_model("interaction_network", InteractionNetworkConfig)
def build_interaction_network(cfg: InteractionNetworkConfig) -> DiscreteSimulator:
    return DiscreteSimulator(InteractionTransition(cfg), cfg.dims, cfg.substeps)
