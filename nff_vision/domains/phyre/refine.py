"""Refining the vision NFF on a test task's own failed attempts (PHYRE's online setting).

Every failed attempt the real simulator runs shows the agent the true rollout of that action on the test
task: how the task's unseen objects really move. ``observed_shard`` turns such a rollout into a one-rollout
``Shard``; ``refine`` fine-tunes a copy of the NFF on the task's failed rollouts so far with the one
trainer (``core.fit``), on the same 1-frame segments and loss it was trained with; the planner
(``planning.planners.refined_attempts``) then re-scores the candidates it has not tried. PHYRE's
evaluation allows this (its "-O" online agents update on test attempts); the NFF paper does it for I-PHYRE
(Table A5), not for PHYRE.
"""
from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import torch

from ...config import to_dict
from ...core.train import TrainConfig, fine_tune
from .dataset import Shard, shard_arrays
from .states import states_from_shards


@dataclasses.dataclass
class RefineConfig:
    steps: int = 20  # optimiser steps per refinement, each on every segment of the observed rollouts
    lr: float = 3e-4  # cosine to lr / 10 over the steps
    segment: int = 2  # frames per segment: 2 = 1-s steps from true states, as the NFF was trained
    robust_scale: float = 0.01  # the trained NFF's loss (models/phyre/config.json)
    grad_clip: float = 1.0

    def __post_init__(self) -> None:
        if self.steps < 1 or not self.lr > 0 or self.segment < 2:
            raise ValueError(f"refine: steps={self.steps} must be >= 1, lr={self.lr} > 0, segment={self.segment} >= 2")


def observed_shard(worker, handle: int, task_id: str, action: np.ndarray, frames: int) -> Shard:
    """The real rollout of ``action`` [3] on the task behind ``handle`` (``frames`` frames 1 s apart) as a
    one-rollout ``Shard``; ``ValueError`` if phyre rejects the action."""
    roll = worker.collect_one(handle, 0, np.asarray(action, np.float64))
    if roll is None:
        raise ValueError(f"task {task_id}: action {np.asarray(action).tolist()} is invalid, so nothing was observed")
    arrays = shard_arrays(task_id, roll, np.asarray(action).reshape(1, 3), np.array([-1]), frames)
    return Shard(Path(f"<{task_id} attempt {np.round(action, 4).tolist()}>"), arrays)


def refine(nff: torch.nn.Module, observed: list[Shard], cfg: RefineConfig, seed: int = 0) -> torch.nn.Module:
    """A copy of ``nff`` fine-tuned on the rollouts of ``observed`` (``cfg.steps`` full-batch steps)."""
    if not observed:
        raise ValueError("refine: no observed rollouts")
    tuned = copy.deepcopy(nff)
    traj, bank, _ = states_from_shards(observed)
    tuned.attach(bank.build())
    n_seg = int(sum(max(0, int(n) - cfg.segment + 1) for n in traj.length))
    tc = TrainConfig(epochs=cfg.steps, segment=cfg.segment, segment_stride=1, batch_size=max(1, n_seg),
                     lr=cfg.lr, lr_min=cfg.lr / 10, weight_decay=0.0, velocity_weight=1.0, grad_clip=cfg.grad_clip,
                     robust_scale=cfg.robust_scale, seed=seed, checkpoint_every=cfg.steps)
    return fine_tune(tuned, traj, tc, meta={"refine": to_dict(cfg)})

