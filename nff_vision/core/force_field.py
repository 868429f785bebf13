"""The Neural Force Field of eq. (1): a DeepONet summed over each query object's neighbours.

    F(z^q) = W ( sum_{i in G(q)} f_theta(z^i) * f_phi(z^q | z^i) ) + b

``f_theta`` (branch) sees the source object alone, so it runs once per object; ``f_phi`` (trunk) sees the
query in coordinates relative to the source, so it runs once per interacting pair. The domain supplies the
features and the interaction mask G (contact, spring, attraction; padding, static and removed objects
masked); this module knows no physics and no integrator. Only pairs inside G are evaluated.
"""
from __future__ import annotations

import torch
from torch import nn


def mlp(n_in: int, hidden: int, n_out: int, layers: int, act: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """``layers`` linear layers with ``act`` between them (``layers >= 1``)."""
    if layers < 1:
        raise ValueError(f"an MLP needs at least one layer, got {layers}")
    dims = [n_in] + [hidden] * (layers - 1) + [n_out]
    mods: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        if i:
            mods.append(act())
        mods.append(nn.Linear(a, b))
    return nn.Sequential(*mods)


def rows(x: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``[P, C]``: rows ``index`` of ``x`` ``[B, M, C]`` flattened to ``[B * M, C]``. ``index_select``, whose
    gradient is an ``index_add_``: much faster on CPU than advanced indexing's accumulating ``index_put_``."""
    return x.reshape(-1, x.shape[-1]).index_select(0, index)


def gather_pairs(mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Indices ``(b, q, s)`` of the True entries of an interaction mask ``[B, N, N]`` (query, source)."""
    if mask.dim() != 3 or mask.shape[1] != mask.shape[2]:
        raise ValueError(f"interaction mask must be [B, N, N], got {tuple(mask.shape)}")
    b, q, s = mask.nonzero(as_tuple=True)
    return b, q, s


def reverse_pairs(b: torch.Tensor, q: torch.Tensor, s: torch.Tensor, n: int, eligible: torch.Tensor) -> torch.Tensor:
    """``[P]`` for every pair ``(b, q, s)`` (indices ``< n``) that is ``eligible`` ``[P]`` the position of its
    reverse ``(b, s, q)`` in the list, and -1 where it is not eligible or has no reverse there."""
    key = (b * n + q) * n + s
    rkey = (b * n + s) * n + q
    order = key.argsort()
    pos = order[torch.searchsorted(key[order], rkey).clamp(max=max(len(key) - 1, 0))] if len(key) else key
    found = eligible & (key[pos] == rkey) if len(key) else eligible
    return torch.where(found, pos, torch.full_like(key, -1))


def antisymmetric(f: torch.Tensor, rev: torch.Tensor) -> torch.Tensor:
    """Pair forces ``f`` ``[P, D]`` made to obey Newton's third law: where a pair has a reverse (``rev`` ``[P]``
    ``>= 0``, e.g. ``reverse_pairs``), ``(f - f[rev]) / 2``, so the two directions are equal and opposite; the
    others unchanged."""
    return torch.where((rev >= 0)[:, None], 0.5 * (f - f[rev.clamp(min=0)]), f)


class DeepONetField(nn.Module):
    """Pairwise DeepONet force field (eq. 1).

    Args:
        branch_in: features per source object (``f_theta``'s input).
        trunk_in: features per (query, source) pair (``f_phi``'s input).
        out_dim: force dimensions (e.g. 3 for 3-D force, 3 for 2-D force + torque).
        hidden: width of both networks and of the product space.
        layers: linear layers in each network (paper: 3).
        antisymmetric: enforce Newton's third law, ``F_qs = -F_sq`` (pair forces are averaged with their
            reverse, and ``b`` is dropped), so interactions conserve momentum exactly. Needs a symmetric
            mask and pair features whose force is meaningful both ways. Off in the paper.
    """

    def __init__(self, branch_in: int, trunk_in: int, out_dim: int, hidden: int = 256, layers: int = 3,
                 antisymmetric: bool = False):
        super().__init__()
        self.branch = mlp(branch_in, hidden, hidden, layers)
        self.trunk = mlp(trunk_in, hidden, hidden, layers)
        self.out = nn.Linear(hidden, out_dim, bias=not antisymmetric)  # W and b of eq. (1)
        self.antisymmetric = antisymmetric

    def forward(self, source: torch.Tensor, pair: torch.Tensor, mask: torch.Tensor,
                branch: torch.Tensor | None = None) -> torch.Tensor:
        """Force on every query object.

        Args:
            source: ``[B, N, Fb]`` per-object branch features.
            pair: ``[B, N, N, Fp]`` features of query q relative to source s at ``[:, q, s]``.
            mask: ``[B, N, N]`` bool, True where source s acts on query q.
            branch: optional ``self.branch(source)`` ``[B, N, H]`` computed beforehand (a domain whose
                source features do not change during a rollout computes it once per rollout).

        Returns:
            ``[B, N, out_dim]`` summed force (``b`` only where a query has no neighbour).
        """
        b, q, s = gather_pairs(mask)
        if self.antisymmetric:
            branch = self.branch(source) if branch is None else branch
            prod = (self.trunk(pair[b, q, s]) * branch[b, s]).float()
            return self._antisymmetric_sum(prod, b, q, s, mask)
        return self.forward_pairs(source, pair[b, q, s], b, q, s, source.shape[1], branch=branch)

    def query_term(self, query: torch.Tensor) -> torch.Tensor:
        """``[B, Nq, H]``: the share of the trunk's first (linear) layer of the query-only features ``query``
        ``[B, Nq, Fq]`` (the last ``Fq`` trunk inputs; see ``forward_pairs``). A domain whose query features do
        not change during a rollout computes it once per rollout."""
        first = self.trunk[0]
        return query @ first.weight[:, first.in_features - query.shape[-1]:].T

    def forward_pairs(self, source: torch.Tensor, pair: torch.Tensor, b: torch.Tensor, q: torch.Tensor,
                      s: torch.Tensor, n_query: int, query: torch.Tensor | None = None,
                      reduce: bool = True, branch: torch.Tensor | None = None,
                      query_term: torch.Tensor | None = None) -> torch.Tensor:
        """Force on every query object from an explicit list of interacting pairs.

        Args:
            source: ``[B, M, Fb]`` per-object branch features (M sources, e.g. objects and walls).
            pair: ``[P, Fp]`` trunk features of the pairs ``(b[p], q[p], s[p])``.
            b, q, s: ``[P]`` scene, query (``< n_query``) and source (``< M``) of every pair.
            query: optional ``[B, n_query, Fq]`` features of the query alone, appended to every pair's trunk
                input after ``pair``. Its share of the trunk's first (linear) layer is computed once per
                query object and gathered, which is exact and saves a ``[P, Fq]`` copy.
            reduce: sum over each query's pairs (eq. 1). ``False`` returns every pair's own term
                ``W (f_theta * f_phi) + b`` ``[P, out_dim]``, for a domain that shapes each pair's force
                (e.g. a contact law) before summing.
            branch: optional ``self.branch(source)`` ``[B, M, H]`` computed beforehand.
            query_term: optional ``self.query_term(query)`` ``[B, n_query, H]`` computed beforehand (then
                ``query`` is not needed).

        Returns:
            ``[B, n_query, out_dim]`` summed force (``b`` only where a query has no neighbour).
        """
        B, M = source.shape[:2]
        branch = self.branch(source) if branch is None else branch  # [B, M, H], once per object
        if query_term is None and query is not None:
            query_term = self.query_term(query)
        if query_term is None:
            trunk = self.trunk(pair)
        else:
            first, rest = self.trunk[0], self.trunk[1:]
            fp = pair.shape[-1]
            own = rows(query_term, b * query_term.shape[1] + q)
            trunk = rest(pair @ first.weight[:, :fp].T + own + first.bias)  # [P, H], once per interacting pair
        prod = (trunk * rows(branch, b * M + s)).float()  # [P, H]; summed in fp32 even under autocast
        if not reduce:
            return self.out(prod)
        summed = prod.new_zeros(B * n_query, prod.shape[-1]).index_add_(0, b * n_query + q, prod)
        return self.out(summed.view(B, n_query, -1))  # [B, n_query, out_dim]

    def _antisymmetric_sum(self, prod, b, q, s, mask) -> torch.Tensor:
        B, N = mask.shape[:2]
        if not torch.equal(mask, mask.transpose(1, 2)):
            raise ValueError("an antisymmetric force field needs a symmetric interaction mask")
        index = torch.full(mask.shape, -1, dtype=torch.long, device=mask.device)
        index[b, q, s] = torch.arange(len(b), device=mask.device)
        f = self.out(prod.to(self.out.weight.dtype)).float()  # [P, out_dim] force of s on q
        f = antisymmetric(f, index[b, s, q])  # F_qs = -F_sq
        return f.new_zeros(B * N, f.shape[-1]).index_add_(0, b * N + q, f).view(B, N, -1)


class PairMLPField(nn.Module):
    """The paper's "w/o NOL" ablation: one MLP over [source features, pair features] per pair, summed.

    Same interface and inputs as ``DeepONetField.forward``; only the operator structure (branch x trunk
    product) is gone.
    """

    def __init__(self, branch_in: int, trunk_in: int, out_dim: int, hidden: int = 256, layers: int = 3):
        super().__init__()
        self.net = mlp(branch_in + trunk_in, hidden, out_dim, layers)

    def forward(self, source: torch.Tensor, pair: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``[B, N, out_dim]`` summed force; see ``DeepONetField.forward`` for the arguments."""
        b, q, s = gather_pairs(mask)
        f = self.net(torch.cat([source[b, s], pair[b, q, s]], -1)).float()  # [P, out_dim]
        B, N = mask.shape[:2]
        return f.new_zeros(B * N, f.shape[-1]).index_add_(0, b * N + q, f).view(B, N, -1)
