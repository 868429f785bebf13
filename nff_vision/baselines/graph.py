"""What every baseline reads from a scene: per-object scalars from the context, and the interacting pairs.

The baselines are domain-agnostic: a domain names the per-object context fields that describe an object
(N-body: its mass; I-PHYRE: ball, size, dynamic, present), the coordinates of ``q`` a node sees as absolute
values (I-PHYRE: a bar's angle), the per-pair fields an edge sees (I-PHYRE: joint, spring, rest length), the
field that says which objects exist (N-body: ``movable``; I-PHYRE: ``present``) and the one that says which
receive messages (default: every existing object). Pairs are every ordered pair of distinct existing objects
with a receiving receiver, evaluated sparsely like the NFF's (no dense ``[B, N, N]`` work).

A field name is a ctx key, ``key=k`` (1 where ``ctx[key] == k``: I-PHYRE's ``bond=1`` is a pin joint), or
``present``: the object has not been removed yet, ``ctx['elim_time'] > ctx['t0'] + ctx['t']``, which needs
the time; a model whose config reads it sets ``uses_time`` so that the simulator passes ``ctx['t']``.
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
    node_ctx: tuple[str, ...] = ("mass",)  # per-object scalar fields [B, N] fed to the network
    node_q: tuple[int, ...] = ()  # coordinates of q a node sees as absolute values (pairs see differences)
    edge_ctx: tuple[str, ...] = ()  # per-pair fields [B, N, N] an edge sees (message-passing models)
    exists: str = "movable"  # field [B, N], > 0 for objects that exist (padding = 0)
    receivers: str = ""  # field [B, N], > 0 for objects whose messages matter ("": every existing one)

    def __post_init__(self) -> None:
        self.node_ctx, self.edge_ctx = tuple(self.node_ctx), tuple(self.edge_ctx)  # JSON gives lists
        self.node_q = tuple(int(k) for k in self.node_q)
        if self.dims < 1 or self.hidden < 1 or self.layers < 1:
            raise ValueError(f"dims, hidden and layers must be >= 1, got {self.dims}, {self.hidden}, {self.layers}")
        if any(not 0 <= k < self.dims for k in self.node_q):
            raise ValueError(f"node_q {self.node_q} names coordinates outside 0..{self.dims - 1}")

    def only_basic(self, model: str) -> None:
        """Refuses the options a model does not read (so that none is silently ignored)."""
        extra = [k for k in ("node_q", "edge_ctx", "receivers") if getattr(self, k)]
        if extra:
            raise ValueError(f"{model} does not support {extra}; only interaction_network does")

    @property
    def uses_time(self) -> bool:
        return "present" in (*self.node_ctx, self.exists, self.receivers)


def field(ctx: dict[str, torch.Tensor], key: str) -> torch.Tensor:
    """The named field: a ctx entry, ``key=k`` (equality with k, as 0/1) or ``present`` (see the module)."""
    name, eq, value = key.partition("=")
    if key == "present" and "present" not in ctx:
        missing = [k for k in ("elim_time", "t0", "t") if k not in ctx]
        if missing:
            raise KeyError(f"field 'present' needs ctx {missing} (removal times, frame-0 time, current time)")
        return ctx["elim_time"] > ctx["t0"][:, None] + ctx["t"]
    if name not in ctx:
        raise KeyError(f"baseline reads ctx[{name!r}], which this data does not have; available: {sorted(ctx)}")
    return ctx[name] == float(value) if eq else ctx[name]


def node_scalars(ctx: dict[str, torch.Tensor], keys: tuple[str, ...], like: torch.Tensor) -> torch.Tensor:
    """``[B, N, K]`` the named per-object ctx fields side by side (``like`` ``[B, N, D]`` gives B, N, dtype)."""
    B, N = like.shape[:2]
    cols = []
    for k in keys:
        v = field(ctx, k).to(like.dtype)
        if v.shape != (B, N):
            raise ValueError(f"ctx[{k!r}] must be one scalar per object [B={B}, N={N}], got {tuple(v.shape)}")
        cols.append(v[..., None])
    return torch.cat(cols, -1) if cols else like.new_zeros(B, N, 0)


def node_features(q: torch.Tensor, qd: torch.Tensor, ctx: dict[str, torch.Tensor], cfg: GraphConfig) -> torch.Tensor:
    """``[B, N, D + |node_q| + K]``: velocity, the absolute coordinates ``cfg.node_q`` and the object scalars."""
    return torch.cat([qd, q[..., list(cfg.node_q)], node_scalars(ctx, cfg.node_ctx, q)], -1)


def node_width(cfg: GraphConfig) -> int:
    return cfg.dims + len(cfg.node_q) + len(cfg.node_ctx)


def edge_scalars(ctx: dict[str, torch.Tensor], keys: tuple[str, ...], b, i, j, like: torch.Tensor) -> torch.Tensor:
    """``[P, K]`` the named per-pair fields of pairs ``(b, i, j)``."""
    B, N = like.shape[:2]
    cols = []
    for k in keys:
        v = field(ctx, k)
        if v.shape != (B, N, N):
            raise ValueError(f"ctx[{k!r}] must be one scalar per pair [B={B}, N={N}, N={N}], got {tuple(v.shape)}")
        cols.append(v[b, i, j].to(like.dtype)[:, None])
    return torch.cat(cols, -1) if cols else like.new_zeros(len(b), 0)


def pairs(ctx: dict[str, torch.Tensor], exists_key: str, like: torch.Tensor,
          receivers_key: str = "") -> tuple[torch.Tensor, ...]:
    """``(b, i, j)`` ``[P]``: receiver i and sender j of every ordered pair of distinct existing objects
    whose receiver is one of ``receivers_key`` (every existing object when empty)."""
    exists = field(ctx, exists_key) > 0 if exists_key in ctx or exists_key == "present" else \
        torch.ones(like.shape[:2], dtype=torch.bool, device=like.device)
    recv = exists & (field(ctx, receivers_key) > 0) if receivers_key else exists
    eye = torch.eye(like.shape[1], dtype=torch.bool, device=like.device)
    return (recv[:, :, None] & exists[:, None, :] & ~eye).nonzero(as_tuple=True)


def scatter_sum(values: torch.Tensor, b: torch.Tensor, i: torch.Tensor, B: int, N: int) -> torch.Tensor:
    """``[B, N, C]``: ``values`` ``[P, C]`` summed per receiver ``(b, i)``."""
    values = values.float()
    return values.new_zeros(B * N, values.shape[-1]).index_add_(0, b * N + i, values).view(B, N, -1)


def degree(b: torch.Tensor, i: torch.Tensor, B: int, N: int, like: torch.Tensor) -> torch.Tensor:
    """``[B, N, 1]`` number of senders of every receiver (at least 1, to divide by)."""
    ones = like.new_ones(len(b), 1)
    return scatter_sum(ones, b, i, B, N).clamp(min=1)
