"""Graph Convolutional Network (Kipf & Welling, 2017) as a discrete state transition.

GCN layers have no edge features, so the absolute state enters the nodes: ``h^0 = W_in [x, v, scalars]``,
``h^{l+1} = h^l + relu(W_l A h^l)`` with the symmetric normalised adjacency with self-loops
``A = D^-1/2 (Adj + I) D^-1/2`` over existing objects, then ``(r_x, r_v) = W_out h^L`` and one step
``x' = x + h r_x, v' = v + h r_v``.
"""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from ..core.dynamics import DiscreteSimulator
from ..core.registry import register_model
from .graph import GraphConfig, degree, node_scalars, pairs, scatter_sum


@dataclasses.dataclass
class GCNConfig(GraphConfig):
    substeps: int = 1


class GCNTransition(nn.Module):
    def __init__(self, cfg: GCNConfig):
        super().__init__()
        self.cfg, self.uses_time = cfg, cfg.uses_time
        self.inp = nn.Linear(2 * cfg.dims + len(cfg.node_ctx), cfg.hidden)
        self.convs = nn.ModuleList(nn.Linear(cfg.hidden, cfg.hidden) for _ in range(cfg.layers))
        self.out = nn.Linear(cfg.hidden, 2 * cfg.dims)

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor], h: float):
        B, N, D = q.shape
        x = self.inp(torch.cat([q, qd, node_scalars(ctx, self.cfg.node_ctx, q)], -1))  # [B, N, H]
        b, i, j = pairs(ctx, self.cfg.exists, q)
        deg = degree(b, i, B, N, q) + 1  # with the self-loop
        norm = deg.rsqrt()  # [B, N, 1]
        for conv in self.convs:
            y = x * norm
            agg = (scatter_sum(y[b, j], b, i, B, N).to(y.dtype) + y) * norm  # D^-1/2 (Adj + I) D^-1/2 x
            x = x + torch.relu(conv(agg))
        rate = self.out(x).float()
        return q + h * rate[..., :D], qd + h * rate[..., D:]


@register_model("gcn", GCNConfig)
def build_gcn(cfg: GCNConfig) -> DiscreteSimulator:
    cfg.only_basic("gcn")
    return DiscreteSimulator(GCNTransition(cfg), cfg.dims, cfg.substeps)
