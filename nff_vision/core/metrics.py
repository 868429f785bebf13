"""Trajectory metrics of Appendix C.2, per trajectory over valid objects and valid frames only.

For a trajectory with valid objects n in V and valid frames t < L (positions z in R^D):

- ``rmse``: sqrt(mean_{t<L, n in V, d} (z_hat - z)^2)
- ``fpe``:  mean_{n in V} || z_hat[L-1, n] - z[L-1, n] ||_2  (each trajectory's own last valid frame)
- ``pce``:  mean_{1<=t<L, n in V} || (z_hat[t] - z_hat[t-1]) - (z[t] - z[t-1]) ||_2
- ``r``:    Pearson correlation between z_hat and z over the entries (t<L, n in V, d) of that trajectory

``summarize`` reports mean and standard error of the mean (ddof=1) over trajectories, as ``name`` and
``name_sem`` (the paper's statistics), plus ``name_median``: chaotic close encounters make a few N-body
trajectories dominate the means. Padding never enters a sum or a denominator.
"""
from __future__ import annotations

import math

import torch

NAMES = ("rmse", "fpe", "pce", "r")


def _entry_mask(valid: torch.Tensor, length: torch.Tensor, T: int) -> torch.Tensor:
    frames = torch.arange(T, device=valid.device)[None, :] < length[:, None]  # [S, T]
    return frames[:, :, None] & valid[:, None, :]  # [S, T, N]


def trajectory_metrics(pred: torch.Tensor, true: torch.Tensor, valid: torch.Tensor,
                       length: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-trajectory metrics.

    Args:
        pred, true: ``[S, T, N, D]`` positions.
        valid: ``[S, N]`` bool, real objects.
        length: ``[S]`` valid frames per trajectory (>= 1; ``pce`` needs >= 2).

    Returns:
        dict of ``[S]`` float64 tensors keyed by ``NAMES``.
    """
    if pred.shape != true.shape or pred.dim() != 4:
        raise ValueError(f"pred and true must both be [S, T, N, D]; got {tuple(pred.shape)}, {tuple(true.shape)}")
    if not torch.isfinite(pred).all():
        raise ValueError("predicted trajectory contains NaN or inf values")
    S, T, N, D = pred.shape
    pred, true = pred.double(), true.double()
    length = length.clamp(max=T)
    if (length < 1).any():
        raise ValueError("every trajectory needs at least one valid frame")
    m = _entry_mask(valid, length, T).double()  # [S, T, N]
    count = m.sum((1, 2))  # valid (frame, object) entries
    if (count == 0).any():
        raise ValueError("a trajectory has no valid object")
    err = pred - true
    rmse = ((err ** 2).sum(-1) * m).sum((1, 2)).div(count * D).sqrt()

    last = (length - 1).long()
    ar = torch.arange(S, device=pred.device)
    vn = valid.double()
    fpe = (err[ar, last].norm(dim=-1) * vn).sum(1) / vn.sum(1)

    dm = m[:, 1:] * m[:, :-1]  # both frames valid
    dcount = dm.sum((1, 2))
    derr = (err[:, 1:] - err[:, :-1]).norm(dim=-1)
    pce = torch.where(dcount > 0, (derr * dm).sum((1, 2)) / dcount.clamp(min=1), torch.nan)

    me = m[..., None].expand(-1, -1, -1, D)
    n = me.sum((1, 2, 3))
    mp = (pred * me).sum((1, 2, 3)) / n
    mt = (true * me).sum((1, 2, 3)) / n
    cp = (pred - mp[:, None, None, None]) * me
    ct = (true - mt[:, None, None, None]) * me
    r = (cp * ct).sum((1, 2, 3)) / ((cp ** 2).sum((1, 2, 3)) * (ct ** 2).sum((1, 2, 3))).sqrt()
    return {"rmse": rmse, "fpe": fpe, "pce": pce, "r": r}


def mean_sem(values: torch.Tensor) -> tuple[float, float]:
    """Mean and standard error of the mean (ddof=1) of the finite entries."""
    v = values[torch.isfinite(values)].double()
    if v.numel() == 0:
        return math.nan, math.nan
    sem = float(v.std(unbiased=True) / math.sqrt(v.numel())) if v.numel() > 1 else math.nan
    return float(v.mean()), sem


def summarize(per_traj: dict[str, torch.Tensor]) -> dict[str, float]:
    """``{name: mean, name_sem: sem, name_median: median}`` for every metric, plus ``n`` trajectories."""
    out: dict[str, float] = {}
    for name, vals in per_traj.items():
        out[name], out[f"{name}_sem"] = mean_sem(vals)
        finite = vals[torch.isfinite(vals)]
        out[f"{name}_median"] = float(finite.median()) if finite.numel() else math.nan
    out["n"] = int(next(iter(per_traj.values())).numel())
    return out
