"""N-body experiments as functions: train, evaluate (Table 1), plan (Table 3 / A3), force-field probe."""
from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path
from typing import Any

import torch

from ...core import runner
from ...core.checkpoint import load_model
from ...core.experiment import Experiment, read_experiment
from ...core.integrate import IntegratorConfig
from ...core.metrics import mean_sem, summarize, trajectory_metrics
from ...core.runner import Domain, split_files
from ...io import DataFileError
from .data import load_trajectories


@dataclasses.dataclass
class ExperimentConfig(Experiment):
    """What ``nff nbody train`` runs: a registered model, its config and the trainer's config."""

    model: str = "nbody_nff"


def load_experiment(path: str | os.PathLike | None, overrides: list[str] = ()) -> ExperimentConfig:
    return read_experiment(ExperimentConfig, path, overrides)


DOMAIN = Domain("nbody", load_trajectories)  # NaN or inf is a diverged rollout; 64 trajectories at a time


def train(data_dir: str | os.PathLike, out_dir: str | os.PathLike, exp: ExperimentConfig,
          progress: bool = True, device: str = "cpu") -> Path:
    """Trains on ``train.npz`` of ``data_dir`` (validating on ``val.npz`` when present), or on ``data_dir``
    itself when it is one file (no validation); returns the final checkpoint path."""
    return runner.train(DOMAIN, data_dir, out_dir, exp, progress, device)


def evaluate(ckpt: str | os.PathLike, data_dir: str | os.PathLike, horizon: int = 50,
             device: str = "cpu", integrator: IntegratorConfig | None = None, n: int | None = None,
             settings: tuple[str, ...] = ("within_T", "within_3T", "cross_3T")) -> dict[str, dict[str, float]]:
    """Table 1 N-body columns: within [0,T], within [0,3T], cross [0,3T] (``T = horizon`` frames).

    ``integrator`` replaces the checkpoint's at test time (Table A2's methods on one trained field);
    ``n`` keeps the first n trajectories of each split. Each setting also reports ``nfe_per_frame``, and
    ``diverged``: rollouts that reached NaN or inf are counted there and left out of the metrics.
    """
    known = {"within_T": ("within", 1), "within_3T": ("within", 3), "cross_3T": ("cross", 3)}
    bad = [s for s in settings if s not in known]
    if bad:
        raise ValueError(f"unknown evaluation settings {bad}; valid: {list(known)}")
    if horizon < 1:
        raise ValueError(f"--horizon must be >= 1 frame, got {horizon}")
    files = split_files(data_dir, tuple(dict.fromkeys(known[s][0] for s in settings)))
    if Path(data_dir).is_file():  # one file: under its own name, at each horizon the settings ask for
        (label, path), = files.items()
        runs = {f"{label}_{'T' if m == 1 else f'{m}T'}": (path, m * horizon) for m in sorted({known[s][1] for s in settings})}
    else:
        runs = {s: (files[known[s][0]], known[s][1] * horizon) for s in settings}
    model = load_model(ckpt, device, integrator, domain="nbody")
    out = {}
    for name, (path, frames) in runs.items():
        traj = load_trajectories(path)
        if traj.n_frames < frames:
            raise DataFileError(f"{path}: {traj.n_frames} frames, fewer than the {frames} of {name} "
                                f"(--horizon {horizon}); pass a smaller --horizon")
        traj = traj.truncate(frames)
        traj = traj.select(slice(0, n)) if n else traj
        t0 = time.perf_counter()
        pred, nfe = runner.rollout(model, traj, traj.n_frames, DOMAIN.rollout_batch)
        wall = time.perf_counter() - t0
        finite = DOMAIN.stayed(pred, traj)  # [S]
        if not finite.any():
            raise FloatingPointError(f"{path}: every rollout of {ckpt} contains NaN or inf")
        diverged = int((~finite).sum())
        if diverged:  # counted and reported; the metrics cover the trajectories that stayed finite
            pred, traj = pred[finite], traj.select(finite)
        res = summarize(trajectory_metrics(pred, traj.q, traj.valid, traj.length))
        res["rollout_s"], res["nfe_per_frame"], res["n"], res["diverged"] = wall, nfe, len(finite), diverged
        out[name] = res
    return out


def backward_plan(model, traj, target_frame: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Integrates the true state at ``target_frame`` back to t = 0; returns recovered ``q0, qd0`` ``[B, N, 3]``."""
    times = torch.arange(target_frame, -1, -1, dtype=traj.q.dtype, device=traj.q.device) * traj.dt  # decreasing
    with torch.no_grad():
        q, qd = model.rollout(traj.q[:, target_frame], traj.qd[:, target_frame], traj.ctx, times)
    return q[:, -1], qd[:, -1]


def gradient_plan(model, traj, target_frame: int, iters: int = 100, lr: float = 0.1,
                  chunk: int = 50) -> tuple[torch.Tensor, torch.Tensor]:
    """Optimises the initial state with Adam so that the forward rollout hits the target (baselines' planner).

    Starts from the target state itself; the loss is the MSE of the state at ``target_frame``. Scenarios
    are independent, so they are optimised ``chunk`` at a time to bound the memory of backpropagation.
    """
    if len(traj) > chunk:
        parts = [gradient_plan(model, traj.select(slice(i, i + chunk)), target_frame, iters, lr, chunk)
                 for i in range(0, len(traj), chunk)]
        return torch.cat([p[0] for p in parts]), torch.cat([p[1] for p in parts])
    q0 = traj.q[:, target_frame].clone().requires_grad_(True)
    qd0 = traj.qd[:, target_frame].clone().requires_grad_(True)
    opt = torch.optim.Adam([q0, qd0], lr=lr)
    times = traj.times(target_frame + 1)
    m = traj.valid[..., None].float()
    for _ in range(iters):
        q, qd = model.rollout(q0, qd0, traj.ctx, times)
        loss = (((q[:, -1] - traj.q[:, target_frame]) ** 2 + (qd[:, -1] - traj.qd[:, target_frame]) ** 2) * m).sum() / m.sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return q0.detach(), qd0.detach()


def plan(ckpt: str | os.PathLike, data_dir: str | os.PathLike, target_frame: int = 50, n: int = 200,
         method: str = "backward", iters: int = 100, lr: float = 0.1, device: str = "cpu",
         splits: tuple[str, ...] = ("within", "cross"),
         integrator: IntegratorConfig | None = None) -> dict[str, dict[str, float]]:
    """Initial-condition recovery for ``n`` scenarios per split: MSE over positions and velocities, wall time.

    ``mse`` averages each scenario over its own bodies; ``mse_padded`` over every body slot of the file, padding
    included, as the official planning script does (a 10-slot file's 8-body scenarios count 8/10 of theirs).
    ``integrator`` replaces the checkpoint's at test time (e.g. a finer step for backward integration)."""
    if n < 1 or target_frame < 1:
        raise ValueError(f"--n and --target-frame must be >= 1, got {n} and {target_frame}")
    files = split_files(data_dir, splits)
    model = load_model(ckpt, device, integrator, domain="nbody").requires_grad_(False)  # planners differentiate states, not weights
    out = {}
    for split, path in files.items():
        traj = load_trajectories(path).select(slice(0, n)).to(device)
        short = int((traj.length <= target_frame).sum())
        if short:
            raise DataFileError(f"{path}: --target-frame {target_frame} lies beyond {short} of the first {len(traj)} "
                                f"trajectories (their length is <= {target_frame} frames)")
        t0 = time.perf_counter()
        if method == "backward":
            q0, qd0 = backward_plan(model, traj, target_frame)
        elif method == "gradient":
            q0, qd0 = gradient_plan(model, traj, target_frame, iters, lr)
        else:
            raise ValueError(f"unknown planning method {method!r}; valid: ['backward', 'gradient']")
        wall = time.perf_counter() - t0
        m = traj.valid.float()
        err = ((q0 - traj.q[:, 0]) ** 2).sum(-1) + ((qd0 - traj.qd[:, 0]) ** 2).sum(-1)  # [B, N]
        mse = (err * m).sum(1) / (m.sum(1) * 6)
        finite = torch.isfinite(mse)  # a planner whose rollout diverged recovers nothing: counted apart
        stats = dict.fromkeys(("mse", "mse_sem", "mse_median", "mse_padded"), math.nan)
        if finite.any():
            kept = mse[finite]
            stats["mse"], stats["mse_sem"] = mean_sem(kept)
            stats["mse_median"] = float(kept.median())
            stats["mse_padded"] = float((kept * m.sum(1)[finite] / m.shape[1]).mean())
        out[split] = {**stats, "wall_s": wall, "n": len(traj), "method": method, "diverged": int((~finite).sum())}
    return out


def newton_field(ckpt: str | os.PathLike, central: float = 5.0, test_mass: float = 0.075,
                 distances: torch.Tensor | None = None) -> dict[str, Any]:
    """Learned force on a test body at distance r from a central mass vs Newton's G m1 m2 / r^2 (G = 1).

    The test body sits on the +x axis; the reported ``radial`` force is the component toward the centre.
    """
    model = load_model(ckpt, domain="nbody")
    r = torch.linspace(0.5, 6.0, 45) if distances is None else distances
    q = torch.zeros(len(r), 2, 3)
    q[:, 1, 0] = r
    ctx = {"mass": torch.tensor([central, test_mass]).repeat(len(r), 1), "movable": torch.ones(len(r), 2)}
    with torch.no_grad():
        f = model.force(q, torch.zeros_like(q), ctx)[:, 1]  # [R, 3] on the test body
    radial = -f[:, 0]
    newton = central * test_mass / r ** 2
    rel = (radial - newton).abs() / newton
    return {"distance": r.tolist(), "learned_radial": radial.tolist(), "learned_tangential": f[:, 1:].norm(dim=-1).tolist(),
            "newton": newton.tolist(), "relative_error": rel.tolist(), "central_mass": central, "test_mass": test_mass}
