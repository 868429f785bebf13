"""Training on a compute budget: a number of minutes turned into a number of epochs, so that every model of a
comparison gets the same wall time and still runs its cosine schedule to the end.

The epochs are chosen once, by timing a few training steps of the model on the real data, and stored in
``<run>/budget.json``: a resumed run keeps them whatever the machine's speed is on the day.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import tempfile
import time
from pathlib import Path
from typing import Callable

import torch

from ..config import to_dict
from ..io import read_json, write_json
from .checkpoint import read_checkpoint
from .data import Trajectories, Windows
from .parallel import average_gradients, is_main, launch, rank_world
from .train import LossFn, TrainConfig, segment_loss


def seconds_per_step(model: torch.nn.Module, train: Trajectories, cfg: TrainConfig, steps: int = 3,
                     loss_fn: LossFn = segment_loss) -> float:
    """Median wall time of one training step of ``model`` (a copy: the real run starts from the same weights).

    Inside a ``core.parallel`` group, a step as ``fit`` takes it there: this rank's share of the batch,
    gradients averaged over ranks.
    """
    model = copy.deepcopy(model)
    segs = Windows(train, cfg.segment, cfg.segment_stride)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(0)
    rank, world = rank_world()
    times = []
    for k in range(steps + 1):  # the first step warms up
        idx = torch.randperm(len(segs), generator=gen)[:cfg.batch_size]  # the same draw on every rank
        batch = segs.select(idx[rank::world]).compact()
        t0 = time.perf_counter()
        loss = loss_fn(model, batch, cfg)
        opt.zero_grad()
        loss.backward()
        average_gradients(model.parameters())
        opt.step()
        if k:
            times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]


def parallel_seconds_per_step(procs: int, model: torch.nn.Module, train: Trajectories, cfg: TrainConfig,
                              steps: int = 3, loss_fn: LossFn = segment_loss) -> float:
    """``seconds_per_step`` of data-parallel training over ``procs`` one-thread processes (rank 0's time)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "step.json"
        launch(procs, _timed_rank, model, train, cfg, steps, loss_fn, str(out))
        return float(read_json(out)["seconds"])


def _timed_rank(model, train, cfg, steps, loss_fn, out: str) -> None:
    sec = seconds_per_step(model, train, cfg, steps, loss_fn)
    if is_main():
        write_json(out, {"seconds": sec})


def budget_config(run_dir: str | Path, model: torch.nn.Module, train: Trajectories, cfg: TrainConfig,
                  minutes: float, max_epochs: int | None = None,
                  loss_fn: LossFn = segment_loss) -> tuple[TrainConfig, float]:
    """``cfg`` with the epochs that ``minutes`` of this model's training buy (at least 1, at most
    ``max_epochs``), and the timed seconds per epoch; read back from ``run_dir/budget.json`` when it exists.

    A stored budget of other minutes is refused by name (its checkpoints belong to that budget).
    """
    path = Path(run_dir) / "budget.json"
    if path.exists():
        b = read_json(path)
        if b.get("minutes") != minutes:
            raise ValueError(f"{path} holds a {b.get('minutes')}-minute budget, not {minutes}; pass that budget "
                             "or use another run directory")
        return TrainConfig(**b["train_config"]), b["timed_epoch_s"]
    s = seconds_per_step(model, train, cfg, loss_fn=loss_fn)
    epoch_s = s * math.ceil(len(Windows(train, cfg.segment, cfg.segment_stride)) / cfg.batch_size)
    epochs = max(1, int(minutes * 60 / epoch_s))
    if max_epochs is not None:
        epochs = min(epochs, max_epochs)
    out = dataclasses.replace(cfg, epochs=epochs, max_minutes=1.5 * minutes + 0.5,  # a safety stop only
                              checkpoint_every=max(1, epochs // 10))
    write_json(path, {"train_config": to_dict(out), "timed_epoch_s": epoch_s, "minutes": minutes})
    return out, epoch_s


def stored_result(path: str | Path, minutes: float) -> dict | None:
    """A comparison entry's result JSON, if written, refused by name when it belongs to another budget."""
    path = Path(path)
    if not path.exists():
        return None
    res = read_json(path)
    if res.get("budget_minutes") != minutes:
        raise ValueError(f"{path} was trained on a {res.get('budget_minutes')}-minute budget, not {minutes}; "
                         "pass that --minutes, or use new --runs and --results directories")
    return res


def training_record(ckpt_meta: dict) -> dict:
    """What a results table states about a trained checkpoint (``read_checkpoint``'s dict): its model config,
    epochs run, training wall time and parameter count."""
    hist = ckpt_meta["history"]
    return {"model_config": ckpt_meta["model_config"], "epochs_run": hist["epoch"][-1] if hist["epoch"] else 0,
            "train_wall_s": ckpt_meta["meta"]["wall_s"],
            "parameters": sum(v.numel() for v in ckpt_meta["state_dict"].values())}


def budgeted_run(run_dir: str | Path, model: torch.nn.Module, train: Trajectories, cfg: TrainConfig, minutes: float,
                 fit_run: Callable[[TrainConfig], None], evaluate: Callable[[Path], dict],
                 max_epochs: int | None = None, loss_fn: LossFn = segment_loss) -> dict:
    """One entry of a comparison table under a fixed compute budget: ``model`` (freshly built, seeded by the
    caller) gets the epochs ``minutes`` buy (``budget_config``); ``fit_run(cfg)`` trains it into
    ``run_dir`` unless ``run_dir/model.pt`` exists (a killed run resumes there); ``evaluate(ckpt)`` measures
    it. Returns what a results table states: the training record, the budget and the evaluation."""
    cfg, epoch_s = budget_config(run_dir, model, train, cfg, minutes, max_epochs=max_epochs, loss_fn=loss_fn)
    ckpt = Path(run_dir) / "model.pt"
    if not ckpt.exists():
        fit_run(cfg)
    return {**training_record(read_checkpoint(ckpt)), "train_config": to_dict(cfg), "budget_minutes": minutes,
            "timed_epoch_s": epoch_s, "threads": torch.get_num_threads(), "eval": evaluate(ckpt)}
