"""SlotFormer (Wu et al., 2023) fed with encoded object states instead of slot-attention slots (as in the paper).

Each object's state ``[x, v, scalars]`` is one token; a transformer encoder (paper: 3 layers, 4 heads,
feed-forward 256) attends across the objects of a frame and a linear read-out gives ``(r_x, r_v)``,
one discrete step ``x' = x + h r_x, v' = v + h r_v``, applied autoregressively. Evaluation here starts
from a single frame, so the history (burn-in) is that one frame.
"""
from __future__ import annotations

import dataclasses

import torch
from torch import nn

from ..core.dynamics import DiscreteSimulator
from ..core.registry import register_model
from .graph import GraphConfig, field, node_scalars


@dataclasses.dataclass
class SlotFormerConfig(GraphConfig):
    d_model: int = 128  # token width (the paper gives heads and feed-forward size only)
    heads: int = 4
    substeps: int = 1

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.edge_ctx or self.receivers or self.node_q:
            raise ValueError("slotformer's tokens hold each object's whole state and attend over every existing "
                             "object: node_q, edge_ctx and receivers do not apply")
        if self.d_model % self.heads:
            raise ValueError(f"d_model {self.d_model} must be divisible by heads {self.heads}")


class SlotTransition(nn.Module):
    def __init__(self, cfg: SlotFormerConfig):
        super().__init__()
        self.cfg, self.uses_time = cfg, cfg.uses_time
        self.embed = nn.Linear(2 * cfg.dims + len(cfg.node_ctx), cfg.d_model)
        layer = nn.TransformerEncoderLayer(cfg.d_model, cfg.heads, dim_feedforward=cfg.hidden, dropout=0.0,
                                           batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)
        self.out = nn.Linear(cfg.d_model, 2 * cfg.dims)

    def forward(self, q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor], h: float):
        D = q.shape[-1]
        tokens = self.embed(torch.cat([q, qd, node_scalars(ctx, self.cfg.node_ctx, q)], -1))  # [B, N, C]
        exists = self.cfg.exists in ctx or self.cfg.exists == "present"
        pad = ~(field(ctx, self.cfg.exists) > 0) if exists else None
        rate = self.out(self.encoder(tokens, src_key_padding_mask=pad)).float()
        return q + h * rate[..., :D], qd + h * rate[..., D:]


@register_model("slotformer", SlotFormerConfig)
def build_slotformer(cfg: SlotFormerConfig) -> DiscreteSimulator:
    return DiscreteSimulator(SlotTransition(cfg), cfg.dims, cfg.substeps)
