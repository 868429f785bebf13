"""What every baseline reads from a scene: per-object scalars from the context, and the interacting pairs.

The baselines are domain-agnostic: a domain names the per-object context fields that describe an object
(N-body: its mass) and the field that says which objects exist (N-body: ``movable``). Pairs are every
ordered pair of distinct existing objects, evaluated sparsely like the NFF's (no dense ``[B, N, N]`` work).
"""
from __future__ import annotations

import dataclasses

import torch


@dataclasses.dataclass
class GraphConfig:
    """Fields shared by every baseline's config (defaults: N-body, paper sizes of Appendix C.1)."""

    dims: int = 3  # generalised coordinates per object
    hidden: int = 256
    layers: int = 3
    node_ctx: tuple[str, ...] = ("mass",)  # per-object scalar ctx fields [B, N] fed to the network
    exists: str = "movable"  # ctx field [B, N], > 0 for objects that exist (padding = 0)

    def __post_init__(self) -> None:
        self.node_ctx = tuple(self.node_ctx)  # JSON gives lists
        if self.dims < 1 or self.hidden < 1 or self.layers < 1:
            raise ValueError(f"dims, hidden and layers must be >= 1, got {self.dims}, {self.hidden}, {self.layers}")


def node_scalars(ctx: dict[str, torch.Tensor], keys: tuple[str, ...], like: torch.Tensor) -> torch.Tensor:
    """``[B, N, K]`` the named per-object ctx fields side by side (``like`` ``[B, N, D]`` gives B, N, dtype)."""
    B, N = like.shape[:2]
    cols = []
    for k in keys:
        if k not in ctx:
            raise KeyError(f"baseline reads ctx[{k!r}], which this data does not have; available: {sorted(ctx)}")
        v = ctx[k].to(like.dtype)
        if v.shape != (B, N):
            raise ValueError(f"ctx[{k!r}] must be one scalar per object [B={B}, N={N}], got {tuple(v.shape)}")
        cols.append(v[..., None])
    return torch.cat(cols, -1) if cols else like.new_zeros(B, N, 0)


def pairs(ctx: dict[str, torch.Tensor], exists_key: str, like: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """``(b, i, j)`` ``[P]``: receiver i and sender j of every ordered pair of distinct existing objects."""
    exists = ctx[exists_key] > 0 if exists_key in ctx else torch.ones(like.shape[:2], dtype=torch.bool, device=like.device)
    eye = torch.eye(like.shape[1], dtype=torch.bool, device=like.device)
    return (exists[:, :, None] & exists[:, None, :] & ~eye).nonzero(as_tuple=True)


def scatter_sum(values: torch.Tensor, b: torch.Tensor, i: torch.Tensor, B: int, N: int) -> torch.Tensor:
    """``[B, N, C]``: ``values`` ``[P, C]`` summed per receiver ``(b, i)``."""
    values = values.float()
    return values.new_zeros(B * N, values.shape[-1]).index_add_(0, b * N + i, values).view(B, N, -1)


def degree(b: torch.Tensor, i: torch.Tensor, B: int, N: int, like: torch.Tensor) -> torch.Tensor:
    """``[B, N, 1]`` number of senders of every receiver (at least 1, to divide by)."""
    ones = like.new_ones(len(b), 1)
    return scatter_sum(ones, b, i, B, N).clamp(min=1)
