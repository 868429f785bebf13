"""The one runner of the state-based domains: train an experiment on a dataset, roll models out in batches.

A domain plugs in through ``Domain``: how it reads one split file, its training loss, and when a rollout
counts as diverged. N-body and I-PHYRE are such domains (``domains/*/api.py``); PHYRE trains from masks
through its own data path and shares the checkpoint steps (``save_final``, ``save_best``).
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Callable

import torch
from torch import nn

from ..config import to_dict
from ..io import DataFileError
from ..runtime import model_device
from .checkpoint import read_checkpoint, save_checkpoint
from .data import Trajectories
from .experiment import Experiment
from .registry import create_model
from .train import LossFn, fit, segment_loss


def finite_rollouts(pred: torch.Tensor, traj: Trajectories) -> torch.Tensor:
    """``[S]`` True where a rollout ``pred`` ``[S, T, N, D]`` holds no NaN or inf: the default rule for a
    rollout that stayed (``Domain.stayed``)."""
    return torch.isfinite(pred).flatten(1).all(1)


@dataclasses.dataclass(frozen=True)
class Domain:
    """What a state-based domain gives the runner.

    ``load(path)`` reads one split file into ``Trajectories``; ``loss`` is the training loss
    (``core.train.LossFn``); ``stayed(pred, traj)`` is ``[S]`` True where a rollout ``[S, T, N, D]`` did not
    diverge (the evaluations count and leave out the others); ``rollout_batch`` is how many trajectories
    an evaluation integrates at once (an adaptive integrator picks one step size per batch, so it is part
    of a result's recipe)."""

    name: str
    load: Callable[[Path], Trajectories]
    loss: LossFn = segment_loss
    stayed: Callable[[torch.Tensor, Trajectories], torch.Tensor] = finite_rollouts
    rollout_batch: int = 64


def split_files(data: str | os.PathLike, splits: tuple[str, ...]) -> dict[str, Path]:
    """The file of each split: ``<split>.npz`` of a dataset directory, every one of them present; or ``data``
    itself when it is one ``.npz`` file, labelled by its own name. Anything else fails naming the path."""
    path = Path(data)
    if path.is_file():
        return {path.stem: path}
    names = [f"{s}.npz" for s in splits]
    if not path.is_dir():
        raise DataFileError(f"{path}: no such file or directory (--data takes a dataset directory with "
                            f"{' and '.join(names)}, or one .npz file)")
    missing = [n for n in names if not (path / n).is_file()]
    if missing:
        found = sorted(p.name for p in path.glob("*.npz"))
        raise DataFileError(f"{path}: no {' or '.join(missing)} (it holds {found or 'no .npz file'}); "
                            "pass one file as --data to use it under its own name")
    return {s: path / f"{s}.npz" for s in splits}


def train_wall_s(hist: dict[str, Any]) -> float:
    """Training wall time of ``fit``'s history, also when it stopped inside its first epoch."""
    if "stopped_wall_s" in hist:
        return hist["stopped_wall_s"]
    return hist["wall_s"][-1] if hist["wall_s"] else 0.0


def save_final(out_dir: str | os.PathLike, model: nn.Module, exp: Experiment, hist: dict[str, Any],
               meta: dict[str, Any]) -> Path:
    """Writes ``out_dir/model.pt``: the trained model with its experiment's configs, the training history,
    and ``meta`` plus the training wall time (``wall_s``). Returns its path."""
    final = Path(out_dir) / "model.pt"
    save_checkpoint(final, model, train_config=to_dict(exp.train), history=hist, **exp.checkpoint_fields(),
                    meta={**meta, "wall_s": train_wall_s(hist)})
    return final


def save_best(out_dir: str | os.PathLike, hist: dict, meta: dict | None = None) -> Path:
    """Writes ``out_dir/model.pt`` from ``fit``'s ``best.pt``: the weights of the epoch with the lowest
    validation loss, with the run's history, its meta plus ``meta``, the training wall time and
    ``selected_epoch``. Returns its path. PHYRE keeps these (a classifier overfits its training tasks within
    a few epochs; the NFF's rare runaway batches can set it back late in a run); N-body's and I-PHYRE's
    recipes keep the last epoch's weights (``save_final``)."""
    best = read_checkpoint(Path(out_dir) / "best.pt")
    model = create_model(best["model_name"], best["model_config"])
    model.load_state_dict(best["state_dict"])
    final = Path(out_dir) / "model.pt"
    meta = {**best["meta"], **(meta or {}), "wall_s": train_wall_s(hist),
            "selected_epoch": best["epoch"]}
    save_checkpoint(final, model, train_config=best["train_config"], history=hist, meta=meta)
    return final


def train(domain: Domain, data: str | os.PathLike, out_dir: str | os.PathLike, exp: Experiment,
          progress: bool = True, device: str = "cpu") -> Path:
    """Trains ``exp`` on ``train.npz`` of the dataset directory ``data`` (validating on ``val.npz`` when it
    is there), or on ``data`` itself when it is one file (no validation); resumes ``out_dir/last.pt``.
    Returns ``out_dir/model.pt``."""
    data = Path(data)
    files = split_files(data, ("train",))
    torch.manual_seed(exp.train.seed)
    model = create_model(exp.model, exp.model_config).to(device)
    tr = domain.load(next(iter(files.values())))
    val = domain.load(data / "val.npz") if data.is_dir() and (data / "val.npz").is_file() else None
    meta = {"data": str(data), "experiment": to_dict(exp), "n_train": len(tr)}
    hist = fit(model, tr, exp.train, out_dir, val=val, progress=progress, meta=meta, loss_fn=domain.loss)
    return save_final(out_dir, model, exp, hist, meta)


@torch.no_grad()
def rollout(model: nn.Module, traj: Trajectories, frames: int | None = None,
            batch: int = 64) -> tuple[torch.Tensor, float]:
    """``model``'s rollouts of every trajectory from its first frame, ``batch`` at a time on the model's
    device: ``q`` ``[S, T, N, D]`` on the CPU, and the mean number of force evaluations per frame."""
    model.eval()
    dev = model_device(model)
    qs, nfe, parts = [], 0, 0
    for i in range(0, len(traj), batch):
        qs.append(model.simulate(traj.select(slice(i, i + batch)).to(dev), frames=frames)[0].cpu())
        nfe, parts = nfe + getattr(model, "last_nfe", 0), parts + 1
    steps = (frames if frames is not None else traj.n_frames) - 1
    return torch.cat(qs), nfe / max(1, parts) / max(1, steps)
