"""I-PHYRE experiments as functions: train, evaluate (Table 1 I-PHYRE columns), rollouts for planning."""
from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path
from typing import Any

import torch

from ...core import runner
from ...core.data import Trajectories
from ...core.experiment import Experiment, read_experiment
from ...core.metrics import mean_sem, summarize, trajectory_metrics
from ...core.train import TrainConfig, segment_loss
from .data import ANGLE_SCALE, load, load_trajectories, to_trajectories


def iphyre_train_config() -> TrainConfig:
    """Appendix C.1: 6-frame segments, lr 5e-4 → 1e-5 (cosine), weight decay 1e-5, 3000 epochs; a batch is
    six trajectories' worth of segments. Ours: an epoch visits every frame transition once (segments
    start 5 frames apart), and matmuls run in bf16 (integration stays fp32)."""
    return TrainConfig(epochs=3000, segment=6, segment_stride=5, batch_size=150, lr=5e-4, lr_min=1e-5,
                       weight_decay=1e-5, autocast_bf16=True, checkpoint_every=25, grad_clip=1.0)


@dataclasses.dataclass
class ExperimentConfig(Experiment):
    """What ``nff iphyre train`` runs."""

    model: str = "iphyre_nff"
    train: TrainConfig = dataclasses.field(default_factory=iphyre_train_config)


def load_experiment(path: str | os.PathLike | None, overrides: list[str] = ()) -> ExperimentConfig:
    return read_experiment(ExperimentConfig, path, overrides)


def dynamic_only(traj: Trajectories) -> Trajectories:
    """The same trajectories with only their moving objects counted as valid (losses and metrics)."""
    return dataclasses.replace(traj, valid=traj.valid & (traj.ctx["dynamic"] > 0))


def dynamic_loss(model: torch.nn.Module, batch: Trajectories, cfg: TrainConfig) -> torch.Tensor:
    """The core's rollout MSE over moving objects only (static ones are exact by construction)."""
    return segment_loss(model, dynamic_only(batch), cfg)


def train(data_dir: str | os.PathLike, out_dir: str | os.PathLike, exp: ExperimentConfig, progress: bool = True,
          device: str = "cpu") -> Path:
    """Trains on ``train.npz`` (validating on ``val.npz`` when present); returns ``out_dir/model.pt``."""
    return runner.train(DOMAIN, data_dir, out_dir, exp, progress, device)


def rollout(model: torch.nn.Module, traj: Trajectories, frames: int | None = None) -> torch.Tensor:
    """``[S, T, N, 3]`` predicted ``q`` of every trajectory from its first frame (everything at rest), on the
    model's device, returned on the CPU."""
    return runner.rollout(model, traj, frames, DOMAIN.rollout_batch)[0]


FAR = 10.0  # canvas widths: no object gets there within a play's recorded frames (a recording ends when
# something leaves the canvas), so a predicted centre this far off the canvas is a rollout blown up


def stayed(pred: torch.Tensor, traj: Trajectories) -> torch.Tensor:
    """``[S]`` True where a rollout ``pred`` ``[S, T, N, 3]`` is finite and, within each play's recorded
    frames (``traj.length``), no centre is ``FAR`` canvas widths or more off the canvas's centre."""
    length = traj.length.to(pred.device)
    frames = torch.arange(pred.shape[1], device=pred.device)[None, :] < length[:, None]  # [S, T]
    off = (pred[..., :2] - 0.5).abs().amax((-1, -2)).nan_to_num(0.0)  # [S, T]
    return runner.finite_rollouts(pred, traj) & ~((off >= FAR) & frames).any(1)


DOMAIN = runner.Domain("iphyre", load_trajectories, loss=dynamic_loss, stayed=stayed, rollout_batch=200)


def predicted_success(pred: torch.Tensor, ball: torch.Tensor) -> torch.Tensor:
    """``[S]`` the game's outcome read off rollouts ``pred`` ``[S, T, N, 3]``, as the planner reads it: every
    ball (``ball`` ``[S, N]``) has its centre below the canvas (y > 1, y down) at some frame."""
    deepest = pred[..., 1].nan_to_num(-math.inf).amax(1)  # [S, N]
    return torch.where(ball > 0.5, deepest > 1.0, True).all(1)


def outcome(pred: torch.Tensor, traj: Trajectories, success: torch.Tensor) -> dict[str, Any]:
    """How often rollouts ``pred`` get each play's recorded outcome ``success`` ``[S]`` right (``outcome_accuracy``),
    and how many they call solved that failed (``false_success``) or failed that were solved (``false_failure``)."""
    said = predicted_success(pred, traj.ctx["ball"]).cpu()
    success = success.cpu().bool()
    return {"outcome_accuracy": float((said == success).double().mean()),
            "false_success": int((said & ~success).sum()), "false_failure": int((~said & success).sum())}


def metrics(pred: torch.Tensor, traj: Trajectories) -> dict[str, Any]:
    """Table 1 metrics on the centres (canvas units) of moving objects, each trajectory's own length; plus
    the RMSE of moving bars' orientations (rad, unwrapped, never clipped)."""
    dyn = dynamic_only(traj)
    per_play = trajectory_metrics(pred[..., :2], traj.q[..., :2], dyn.valid, traj.length)
    res = summarize(per_play)
    res["rmse_per_play"] = per_play["rmse"].tolist()
    bars = dyn.valid & (traj.ctx["ball"] < 0.5)
    frames = torch.arange(traj.n_frames)[None, :, None] < traj.length[:, None, None]
    m = (frames & bars[:, None]).double()
    keep = m.sum((1, 2)) > 0
    err = ((pred[..., 2] - traj.q[..., 2]).double() / ANGLE_SCALE) ** 2
    per = (err * m).sum((1, 2))[keep] / m.sum((1, 2))[keep]
    res["angle_rmse"], res["angle_rmse_sem"] = mean_sem(per.sqrt())
    return res


def official_metrics(pred: torch.Tensor, traj: Trajectories) -> dict[str, Any]:
    """RMSE, PCE and R counted as the official NFF code counts them (../shared/notes/official_nff.md), so that
    our rollouts can stand beside the paper's Table 1 on its own terms; ``metrics`` is our count of record.

    The official count differs from ours in four ways, each kept here:
    - entries are ``[x, y, θ/10]`` per object and frame (our ``q`` is that already), balls' angle held at 0;
    - predicted and true entries are clipped to [0, 1] first, so a ball falling off the canvas, or a rollout
      running away, costs at most one canvas, and a negative angle counts as 0;
    - moving objects over each play's recorded frames, every entry (three per object and frame) in the
      denominator, so the angle channel dilutes the centres' error;
    - R is taken over all ``[T, N, 3]`` entries with the masked ones set to 0 in both, divided by the count of
      unmasked ones (the defect noted there; it lifts R towards 1).
    No play is left out for diverging (clipping bounds every finite entry); NaN plays are counted in ``nan``.
    ``pred`` ``[S, T, N, 3]``; returns mean, SEM and median over plays of each metric, ``n`` and ``nan``.
    """
    keep = ~torch.isnan(pred).flatten(1).any(1)
    pred, traj = pred[keep].double(), traj.select(keep)
    S, T, N, _ = pred.shape
    frames = torch.arange(T)[None, :] < traj.length[:, None]  # [S, T]
    m = (frames[:, :, None] & (dynamic_only(traj).valid[:, None, :])).double()[..., None]  # [S, T, N, 1]
    ball = (traj.ctx["ball"] > 0.5)[:, None, :]  # [S, 1, N]

    def entries(q: torch.Tensor) -> torch.Tensor:
        q = torch.cat([q[..., :2], torch.where(ball, 0.0, q[..., 2])[..., None]], -1)
        return q.clamp(0.0, 1.0) * m  # [S, T, N, 3]

    p, t = entries(pred), entries(traj.q.double())
    count = m.sum((1, 2, 3)) * 3
    rmse = ((p - t) ** 2).sum((1, 2, 3)).div(count).sqrt()
    dm = m[:, 1:]
    pce = ((p[:, 1:] - p[:, :-1]) - (t[:, 1:] - t[:, :-1])).abs().mul(dm).sum((1, 2, 3)) / (dm.sum((1, 2, 3)) * 3)
    dp = p - (p.sum((1, 2, 3)) / count)[:, None, None, None]
    dt = t - (t.sum((1, 2, 3)) / count)[:, None, None, None]
    cov, vp, vt = ((dp * dt).sum((1, 2, 3)), (dp ** 2).sum((1, 2, 3)), (dt ** 2).sum((1, 2, 3)))
    r = (cov / count / ((vp / count).sqrt() * (vt / count).sqrt() + 1e-8)).clamp(-1.0, 1.0)
    return {**summarize({"rmse": rmse, "pce": pce, "r": r}), "nan": int((~keep).sum())}


def per_game(rmse: list[float], games: list[str]) -> dict[str, dict[str, float]]:
    """Per game: its plays' mean and median RMSE, their number, and its share of the summed RMSE (where the
    split's mean error comes from), the worst share first."""
    total = sum(rmse) or 1.0
    out = {}
    for g in sorted(set(games)):
        v = torch.tensor([r for r, h in zip(rmse, games) if h == g], dtype=torch.float64)
        out[g] = {"rmse": float(v.mean()), "rmse_median": float(v.median()), "n": len(v), "share": float(v.sum()) / total}
    return dict(sorted(out.items(), key=lambda kv: -kv[1]["share"]))


def evaluate(ckpt: str | os.PathLike | torch.nn.Module, data_dir: str | os.PathLike,
             splits: tuple[str, ...] = ("within", "cross"), baseline: bool = True,
             device: str = "cpu") -> dict[str, dict[str, Any]]:
    """Table 1 I-PHYRE columns: every trajectory rolled out from its initial state (the true elimination
    times given); ``<split>_static`` is the constant-velocity baseline (everything starts at rest). Each row
    also says how often the rollouts get the play's outcome right (``outcome``: what planning relies on).

    Plays whose rollout diverged (NaN, inf, or a centre ``FAR`` canvas widths off) are counted and named
    (``diverged``, ``diverged_plays``) and left out of both rows, so that the two rows cover the same plays.
    Each NFF row also has every kept play's RMSE (``rmse_per_play``) and their summary per game (``per_game``).
    Every row's ``official`` is ``official_metrics`` over all plays, diverged ones included.
    """
    from ...core.checkpoint import load_model

    model = load_model(ckpt, device, domain="iphyre") if not isinstance(ckpt, torch.nn.Module) else ckpt
    out: dict[str, dict[str, Any]] = {}
    for split in splits:
        path = Path(data_dir) / f"{split}.npz"
        if not path.exists():
            continue
        arrays = load(path)
        traj = to_trajectories(arrays)
        t0 = time.perf_counter()
        pred = rollout(model, traj)
        wall = time.perf_counter() - t0
        still = traj.constant_velocity()  # plays start at rest: nothing moves
        official = official_metrics(pred, traj)  # every play: the official count leaves none out
        official_still = official_metrics(still, traj) if baseline else None
        finite = DOMAIN.stayed(pred, traj)
        if not finite.any():
            raise FloatingPointError(f"{path}: every rollout of the model diverged (NaN, inf or {FAR} canvases off)")
        diverged = [f"{g}#{i}" for i, g in enumerate(arrays["game"]) if not finite[i]]
        success = torch.as_tensor(arrays["success"])[finite]
        if diverged:  # reported, and both rows below cover the same finite plays
            pred, still, traj = pred[finite], still[finite], traj.select(finite)
        games = [g for g, keep in zip(arrays["game"], finite.tolist()) if keep]
        res = metrics(pred, traj)
        out[split] = {**res, **outcome(pred, traj, success), "rollout_s": wall, "diverged": len(diverged),
                      "diverged_plays": diverged, "per_game": per_game(res["rmse_per_play"], games),
                      "official": official}
        if baseline:
            out[f"{split}_static"] = {**metrics(still, traj), **outcome(still, traj, success), "official": official_still}
    return out
