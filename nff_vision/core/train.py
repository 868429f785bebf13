"""The one trainer: autoregressive rollouts on short segments, masked MSE, Adam + cosine, resumable.

Every domain and model trains through ``fit``. A model only has to provide
``simulate(traj: Trajectories) -> (q, qd)`` of shape ``[B, T, N, D]``: the rollout of each segment from its
first true frame. The loss is the MSE of positions (plus ``velocity_weight`` times that of velocities) over
valid objects of every predicted frame.
"""
from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import time
import warnings
from pathlib import Path
from typing import Any, Callable

import torch
from torch import nn
from tqdm.auto import tqdm

from ..config import to_dict
from ..io import atomic_path, sha256_file
from ..runtime import model_device
from .augment import get_augment
from .checkpoint import read_checkpoint, save_checkpoint
from .data import Trajectories, Windows
from .parallel import any_rank, average_gradients, barrier, rank_world, sum_over_ranks


@dataclasses.dataclass
class TrainConfig:
    """Defaults are the paper's N-body settings (Appendix C.1)."""

    epochs: int = 5000
    segment: int = 5  # frames per training segment (paper: 50-step trajectories -> 5-step segments)
    segment_stride: int = 1  # frames between segment starts: 1 = every window; segment - 1 = every transition once
    batch_size: int = 2250  # segments per step (paper: 50 trajectories x 45 segments)
    lr: float = 5e-4
    lr_min: float = 1e-7
    # steps over which the learning rate ramps linearly up to the cosine schedule (lr/W at the first step,
    # the full schedule from step W on), e.g. for a fine-tune whose optimiser starts fresh; 0 = none (the
    # paper's). Not in the paper.
    warmup_steps: int = 0
    weight_decay: float = 1e-5
    velocity_weight: float = 1.0
    grad_clip: float = 0.0  # max gradient norm; 0 disables
    autocast_bf16: bool = False  # bf16 matmuls (CPU AMX / GPU); integration stays fp32
    seed: int = 0
    checkpoint_every: int = 10  # epochs
    # also keep the weights of every this many epochs as out_dir/snapshots/epoch_NNNNN.pt (loadable models),
    # so that an epoch can be chosen afterwards by a metric other than the validation loss; 0 = none
    snapshot_every: int = 0
    # decay of an exponential moving average of the weights, updated after every step (e.g. 0.999: the
    # last ~1000 steps). Validation, best.pt, snapshots and the final weights are the average's; last.pt
    # keeps both, so a resumed run continues the same average. 0 = none. Not in the paper.
    ema: float = 0.0
    max_minutes: float = 0.0  # stop (with a checkpoint, mid-epoch if need be) after this wall time; 0 = no limit
    group: str = ""  # ctx key: batches are cut from a group-wise shuffled order (e.g. one task's segments
    # together, so a vision model encodes each task's masks once per step); "" = plain shuffle
    augment: str = ""  # a registered augmentation applied to every training batch (core.augment); "" = none
    # Cauchy scale c of a robust loss: each segment's own error e (position MSE + velocity_weight x velocity
    # MSE) enters as c * log(1 + e / c), which is e for e << c and grows only logarithmically above it, so a
    # few unlearnable segments (N-body close encounters) stop dominating the gradient. 0 = the plain MSE over
    # the batch (the paper's). Not in the paper; ablation in docs/RESULTS.md.
    robust_scale: float = 0.0
    # a checkpoint whose weights a new run starts from (fine-tuning, e.g. on longer segments); "" = fresh
    # weights. A resumed run continues from its own last.pt and ignores it.
    init: str = ""
    # a guard against a run that diverges (its loss jumping by orders of magnitude and staying there, as
    # PHYRE runs have): when a validation loss exceeds this many times the best so far, the weights and
    # optimiser state go back to those of the best epoch (out_dir/rollback.pt) and the learning rate of the
    # rest of the schedule is halved; the epoch's steps stay spent, so the schedule's length is unchanged.
    # Until it triggers a run is the same as without it. 0 = none. Not in the paper.
    rollback: float = 0.0
    # training noise: Gaussian noise of this std (the state's position units; velocities: ``input_noise_velocity``,
    # per second) on the first frame of every training segment, movable objects only, while the targets stay
    # the real frames, so the model learns to bring a slightly wrong state back onto the real motion (as
    # learning_to_simulate's noise keeps long rollouts stable); validation is never perturbed. 0 = none (the
    # paper's). Not in the paper.
    input_noise: float = 0.0
    input_noise_velocity: float = 0.0

    def __post_init__(self) -> None:
        for name, low in (("epochs", 1), ("segment", 2), ("segment_stride", 1), ("batch_size", 1)):
            if getattr(self, name) < low:
                raise ValueError(f"train.{name} must be >= {low}, got {getattr(self, name)}")
        if not self.lr >= 0:
            raise ValueError(f"train.lr must be >= 0, got {self.lr}")
        if not 0.0 <= self.ema < 1.0:
            raise ValueError(f"train.ema must lie in [0, 1) (0 = no weight average), got {self.ema}")
        if self.warmup_steps < 0:
            raise ValueError(f"train.warmup_steps must be >= 0 (0 = no warmup), got {self.warmup_steps}")
        if self.snapshot_every < 0:
            raise ValueError(f"train.snapshot_every must be >= 0 (0 = no snapshots), got {self.snapshot_every}")
        if self.rollback and not self.rollback > 1:
            raise ValueError(f"train.rollback must be 0 (none) or > 1 (a factor over the best validation loss), "
                             f"got {self.rollback}")
        if not self.robust_scale >= 0:
            raise ValueError(f"train.robust_scale must be >= 0 (0 = plain MSE), got {self.robust_scale}")
        for name in ("input_noise", "input_noise_velocity"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"train.{name} must be >= 0 (0 = no noise), got {getattr(self, name)}")


def lr_schedule(opt: torch.optim.Optimizer, cfg: TrainConfig, total_steps: int,
                scale: list[float] | None = None) -> torch.optim.lr_scheduler.LRScheduler:
    """Cosine from ``cfg.lr`` to ``cfg.lr_min`` over ``total_steps`` steps; with ``cfg.warmup_steps`` = W its
    values times a linear ramp min(1, (step + 1) / W); with ``scale`` (a one-element list the caller may
    change, ``train.rollback``) times ``scale[0]``."""
    if not cfg.warmup_steps and scale is None:
        return torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=total_steps, eta_min=cfg.lr_min)
    scale = scale if scale is not None else [1.0]

    def factor(step: int) -> float:
        cosine = cfg.lr_min + (cfg.lr - cfg.lr_min) * (1 + math.cos(math.pi * min(step, total_steps) / total_steps)) / 2
        ramp = min(1.0, (step + 1) / cfg.warmup_steps) if cfg.warmup_steps else 1.0
        return ramp * cosine / cfg.lr * scale[0]

    return torch.optim.lr_scheduler.LambdaLR(opt, factor)


def masked_mse(pred: torch.Tensor, true: torch.Tensor, valid: torch.Tensor, per_segment: bool = False) -> torch.Tensor:
    """MSE over ``[B, T, N, D]`` entries of valid objects (``valid`` ``[B, N]``); ``[B]`` if ``per_segment``."""
    m = valid[:, None, :, None].to(pred.dtype).expand_as(pred)
    dims = (1, 2, 3) if per_segment else tuple(range(pred.dim()))
    return ((pred - true) ** 2 * m).sum(dims) / m.sum(dims).clamp(min=1)


def robust_mean(err: torch.Tensor, scale: float) -> torch.Tensor:
    """Mean of ``scale * log(1 + err / scale)`` over per-segment errors ``[B]`` (Cauchy loss; see TrainConfig)."""
    return (scale * torch.log1p(err / scale)).mean()


def native_bf16_cpu() -> bool:
    """Whether this CPU computes bf16 matmuls natively (AVX-512 BF16 or AMX); elsewhere torch emulates them."""
    probe = getattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", None)
    return bool(probe()) if probe is not None else True


def warn_if_emulated_bf16(cfg: TrainConfig, device: torch.device) -> None:
    """``autocast_bf16`` on a CPU without native bf16 trains many times slower (an I-PHYRE Interaction Network
    step: 3.1 s against 0.17 s in fp32 on an AVX2-only AMD EPYC, 2026-12-18): say so, once, before training."""
    if cfg.autocast_bf16 and device.type == "cpu" and not native_bf16_cpu():
        warnings.warn(f"bf16 autocast is on, but this CPU ({torch.backends.cpu.get_cpu_capability()}) has no native "
                      "bf16: matmuls are emulated and training runs many times slower than in fp32; consider "
                      "--set train.autocast_bf16=false (in I-PHYRE planning's refinement: --refine-bf16 false)", RuntimeWarning,
                      stacklevel=3)


def noisy_start(batch: Trajectories, std_q: float, std_qd: float) -> Trajectories:
    """``batch`` with Gaussian noise of std ``std_q`` on the first frame's positions ``q[:, 0]`` and ``std_qd``
    on its velocities, on valid objects that can move (``ctx["movable"]`` where the domain has it); the
    later frames are the same tensors' values, unchanged."""
    moving = batch.valid.to(batch.q.dtype)
    if "movable" in batch.ctx:
        moving = moving * (batch.ctx["movable"] > 0).to(moving.dtype)
    m = moving[..., None]  # [B, N, 1]
    q, qd = batch.q.clone(), batch.qd.clone()
    q[:, 0] += std_q * torch.randn_like(q[:, 0]) * m
    qd[:, 0] += std_qd * torch.randn_like(qd[:, 0]) * m
    return dataclasses.replace(batch, q=q, qd=qd)


def segment_loss(model: nn.Module, batch: Trajectories, cfg: TrainConfig) -> torch.Tensor:
    ctx = torch.autocast(batch.q.device.type, dtype=torch.bfloat16) if cfg.autocast_bf16 else contextlib.nullcontext()
    start = batch
    if model.training and (cfg.input_noise or cfg.input_noise_velocity):
        start = noisy_start(batch, cfg.input_noise, cfg.input_noise_velocity)
    with ctx:
        q, qd = model.simulate(start)
    per_segment = cfg.robust_scale > 0
    loss = masked_mse(q.float(), batch.q, batch.valid, per_segment)
    if cfg.velocity_weight:
        loss = loss + cfg.velocity_weight * masked_mse(qd.float(), batch.qd, batch.valid, per_segment)
    return robust_mean(loss, cfg.robust_scale) if per_segment else loss


LossFn = Callable[[nn.Module, Trajectories, TrainConfig], torch.Tensor]


@torch.no_grad()
def evaluate_loss(model: nn.Module, segs: Trajectories | Windows, cfg: TrainConfig, loss_fn: LossFn = segment_loss) -> float:
    model.eval()
    total, count = 0.0, 0
    for i in range(0, len(segs), cfg.batch_size):
        b = segs.select(slice(i, i + cfg.batch_size)).compact()
        total += float(loss_fn(model, b, cfg)) * len(b)
        count += len(b)
    model.train()
    return total / max(count, 1)


def epoch_order(segs: Trajectories | Windows, cfg: TrainConfig, epoch: int) -> torch.Tensor:
    """Segment order of one epoch, fixed by (seed, epoch) so that a resumed run repeats it exactly.

    With ``cfg.group`` the groups (values of ``ctx[cfg.group]``) are shuffled and each group's segments
    follow each other in shuffled order; batches are consecutive runs of this order.
    """
    gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + epoch)
    perm = torch.randperm(len(segs), generator=gen)
    if not cfg.group:
        return perm
    if cfg.group not in segs.ctx:
        raise KeyError(f"train.group={cfg.group!r} is not a context field; available: {sorted(segs.ctx)}")
    key = segs.ctx[cfg.group].cpu()
    if key.dim() != 1:
        raise ValueError(f"train.group={cfg.group!r} must name a per-trajectory id [S], got shape {tuple(key.shape)}")
    groups, inverse = torch.unique(key, return_inverse=True)
    rank = torch.randperm(len(groups), generator=gen)[inverse]  # shuffled group order
    return perm[torch.argsort(rank[perm], stable=True)]


def init_weights(model: nn.Module, path: str | Path) -> None:
    """Loads the weights of checkpoint ``path`` into ``model`` (``train.init``); they must fit it exactly."""
    state = read_checkpoint(path)["state_dict"]
    try:
        model.load_state_dict(state)
    except RuntimeError as e:
        raise ValueError(f"train.init={str(path)!r}: its weights do not fit this model "
                         f"({str(e).splitlines()[0]}); start from a checkpoint of the same model config") from None


class WeightAverage:
    """Exponential moving average of a model's floating-point weights (``TrainConfig.ema``)."""

    def __init__(self, model: nn.Module, decay: float):
        self.model, self.decay = model, decay
        self.avg = {k: v.detach().clone() for k, v in model.state_dict().items()}

    @torch.no_grad()
    def update(self) -> None:
        for k, v in self.model.state_dict().items():
            if v.is_floating_point():
                self.avg[k].lerp_(v, 1.0 - self.decay)
            else:
                self.avg[k].copy_(v)

    @contextlib.contextmanager
    def applied(self):
        """The model holds the averaged weights inside the block, its own again after it."""
        own = {k: v.detach().clone() for k, v in self.model.state_dict().items()}
        self.model.load_state_dict(self.avg)
        try:
            yield
        finally:
            self.model.load_state_dict(own)


def write_curves(path: Path, history: dict[str, Any]) -> None:
    """The training curves as CSV (one row per epoch: train and validation loss, learning rate at its end,
    wall time, whether it was rolled back), rewritten whole and atomically, so a resumed run's file has
    exactly the epochs of its checkpoint."""
    val, rolled = dict(map(tuple, history["val_loss"])), {r[0] for r in history.get("rollbacks", [])}
    lrs = history.get("lr", [])
    lrs = [None] * (len(history["epoch"]) - len(lrs)) + lrs  # a run resumed from before curves were kept
    rows = ["epoch,train_loss,val_loss,lr,wall_s,rolled_back"]
    for e, loss, lr, wall in zip(history["epoch"], history["loss"], lrs, history["wall_s"]):
        rows.append(f"{e},{loss:.6g},{'' if e not in val else f'{val[e]:.6g}'},{'' if lr is None else f'{lr:.6g}'},"
                    f"{wall:.1f},{int(e in rolled)}")
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(rows) + "\n")


def fit(model: nn.Module, train: Trajectories, cfg: TrainConfig, out_dir: str | Path | None,
        val: Trajectories | None = None, resume: bool = True, meta: dict[str, Any] | None = None,
        progress: bool = True, until: int | None = None, until_step: int | None = None,
        loss_fn: LossFn = segment_loss) -> dict[str, Any]:
    """Trains ``model`` on segments of ``train``; writes ``out_dir/last.pt`` (resumable) and ``best.pt``.

    Each epoch also rewrites ``out_dir/metrics.csv``, the training curves (``write_curves``). With
    ``out_dir=None`` nothing is written (a fine-tune in memory, ``fine_tune``): the same steps, no resume state.

    ``loss_fn(model, batch, cfg)`` is the autoregressive rollout MSE of a dynamics model by default; a model
    trained on whole trajectories for another target (the PHYRE rollout classifier) passes its own.

    ``until`` stops after that epoch (with a checkpoint) while the schedule still spans ``cfg.epochs``;
    ``cfg.max_minutes`` stops at the first step past that wall time, mid-epoch included (as does
    ``until_step``, a count of steps since the start of training). A later call with
    ``resume=True`` continues exactly where it stopped (same batches, same schedule).

    In a process group (``core.parallel.launch``) each rank trains on its share of every batch (rows
    ``rank::world``) and gradients are averaged, as DistributedDataParallel does; only rank 0 writes.

    Returns the history: per-epoch train loss, validation loss where computed, wall time; after a
    mid-epoch stop also ``resume_at`` (epoch, step) and ``stopped_wall_s``.
    """
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
    device = model_device(model)
    warn_if_emulated_bf16(cfg, device)
    segs = Windows(train, cfg.segment, cfg.segment_stride).to(device)  # cut per batch: windows overlap
    val_segs = Windows(val, cfg.segment, cfg.segment_stride).to(device) if val is not None else None
    steps_per_epoch = math.ceil(len(segs) / cfg.batch_size)
    augment = get_augment(cfg.augment) if cfg.augment else None
    rank, world = rank_world()
    progress = progress and rank == 0
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    lr_scale = [1.0]  # halved by each rollback (train.rollback)
    sched = lr_schedule(opt, cfg, cfg.epochs * steps_per_epoch, lr_scale if cfg.rollback else None)
    history: dict[str, Any] = {"epoch": [], "loss": [], "val_loss": [], "wall_s": []}
    start_epoch, start_step, partial, best, wall0, init_sha = 0, 0, 0.0, math.inf, 0.0, None
    last = out_dir / "last.pt" if out_dir is not None else None
    average = None
    if resume and last is not None and last.exists():
        ck = read_checkpoint(last)
        saved = {**to_dict(TrainConfig()), **ck.get("train_config", {})}  # fields added since keep their defaults
        if saved != to_dict(cfg):
            raise ValueError(f"{last} belongs to a run with another training config ({ck.get('train_config')}); "
                             "resume it with that config, or train into a new --out directory")
        was, now = ck.get("meta", {}).get("data_digest"), (meta or {}).get("data_digest")
        if was and now and was != now:
            raise ValueError(f"{last} was trained on data with digest {was}, this data's is {now}: regenerate "
                             "the run's data exactly, or train into a new --out directory")
        model.load_state_dict(ck["state_dict"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        start_epoch, history, best = ck["epoch"], ck["history"], ck["best_val"]
        start_step, partial = ck.get("step", 0), ck.get("partial_loss", 0.0)
        lr_scale[0] = ck.get("lr_scale", 1.0)
        wall0 = ck.get("wall_s", history["wall_s"][-1] if history["wall_s"] else 0.0)
        init_sha = ck.get("meta", {}).get("init_sha256")
        if cfg.ema:
            average = WeightAverage(model, cfg.ema)
            average.avg = ck["ema_state_dict"]
    elif cfg.init:
        init_weights(model, cfg.init)
        init_sha = sha256_file(cfg.init)
    if cfg.ema and average is None:
        average = WeightAverage(model, cfg.ema)
    averaged = average.applied if average is not None else contextlib.nullcontext
    meta = {**(meta or {}), **({"init_sha256": init_sha} if init_sha else {})}
    extra = {"train_config": to_dict(cfg), "meta": meta}

    def checkpoint(epoch: int, step: int = 0, partial_loss: float = 0.0) -> None:
        if out_dir is None:
            return
        ema = {"ema_state_dict": average.avg} if average is not None else {}
        scale = {"lr_scale": lr_scale[0]} if cfg.rollback else {}
        save_checkpoint(last, model, optimizer=opt.state_dict(), scheduler=sched.state_dict(), epoch=epoch,
                        step=step, partial_loss=partial_loss, history=history, best_val=best,
                        wall_s=time.perf_counter() - t0, **ema, **scale, **extra)

    kept: dict[str, Any] = {}  # the rollback state of a run that writes nothing

    def keep_for_rollback() -> None:
        ema = {"ema_state_dict": average.avg} if average is not None else {}
        if out_dir is None:
            kept.update(copy.deepcopy({"state_dict": model.state_dict(), "optimizer": opt.state_dict(), **ema}))
            return
        save_checkpoint(out_dir / "rollback.pt", model, optimizer=opt.state_dict(), **ema, **extra)

    def roll_back() -> None:
        """The weights and optimiser state of the best epoch, the rest of the schedule at half the rate."""
        ck = read_checkpoint(out_dir / "rollback.pt") if out_dir is not None else copy.deepcopy(kept)
        model.load_state_dict(ck["state_dict"])
        opt.load_state_dict(ck["optimizer"])
        if average is not None:
            average.avg = ck["ema_state_dict"]
        lr_scale[0] *= 0.5
        for group, base, factor in zip(opt.param_groups, sched.base_lrs, sched.lr_lambdas):
            group["lr"] = base * factor(sched.last_epoch)

    t0 = time.perf_counter() - wall0
    model.train()
    bar = tqdm(total=cfg.epochs * steps_per_epoch, initial=start_epoch * steps_per_epoch + start_step,
               disable=not progress, desc="train", unit="step")
    for epoch in range(start_epoch, cfg.epochs):
        order = epoch_order(segs, cfg, epoch).to(device)
        total = partial if epoch == start_epoch and rank == 0 else 0.0  # the saved sum is over all ranks
        first = start_step if epoch == start_epoch else 0
        for i in range(first, steps_per_epoch):
            batch = segs.select(order[i * cfg.batch_size:(i + 1) * cfg.batch_size][rank::world])
            if len(batch) and augment is not None:  # seeded per step (and rank): a resumed run draws the same
                seed = (cfg.seed * 1_000_003 + epoch) * 100_003 + i + rank * 999_999_937  # transforms
                batch = augment(batch, torch.Generator().manual_seed(seed))
            if len(batch):
                loss = loss_fn(model, batch.compact(), cfg)
            else:  # a last batch smaller than the group: this rank contributes a zero gradient
                loss = sum(p.sum() for p in model.parameters()) * 0.0
            if any_rank(not torch.isfinite(loss)):
                raise FloatingPointError(f"training loss became {float(loss)} at epoch {epoch}, step {i}")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            average_gradients(model.parameters())
            if cfg.grad_clip:
                nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            sched.step()
            if average is not None:
                average.update()
            total += loss.item() * len(batch)
            bar.update(1)
            bar.set_postfix(epoch=epoch + 1, loss=f"{loss.item():.3g}")
            late = bool(cfg.max_minutes and time.perf_counter() - t0 > 60 * cfg.max_minutes)
            late |= until_step is not None and epoch * steps_per_epoch + i + 1 >= until_step
            late = any_rank(late)  # ranks' clocks differ: stop together
            if late and i + 1 < steps_per_epoch:
                checkpoint(epoch, i + 1, sum_over_ranks(total)[0])  # out of time mid-epoch: resume at the next step
                bar.close()
                barrier()
                if average is not None:
                    model.load_state_dict(average.avg)
                return {**history, "resume_at": [epoch, i + 1], "stopped_wall_s": time.perf_counter() - t0}
        history["epoch"].append(epoch + 1)
        history["loss"].append(sum_over_ranks(total)[0] / len(segs))
        history["wall_s"].append(time.perf_counter() - t0)
        history.setdefault("lr", []).append(opt.param_groups[0]["lr"])
        done = epoch + 1 == cfg.epochs
        out_of_time = bool(cfg.max_minutes and history["wall_s"][-1] > 60 * cfg.max_minutes)
        out_of_time |= until is not None and epoch + 1 >= until
        out_of_time |= until_step is not None and (epoch + 1) * steps_per_epoch >= until_step
        out_of_time = any_rank(out_of_time)
        if (epoch + 1) % cfg.checkpoint_every == 0 or done or out_of_time:
            with averaged():
                vl = evaluate_loss(model, val_segs, cfg, loss_fn) if val_segs is not None else history["loss"][-1]
                if vl < best and out_dir is not None:
                    save_checkpoint(out_dir / "best.pt", model, epoch=epoch + 1, val_loss=vl, **extra)
            history["val_loss"].append((epoch + 1, vl))
            if cfg.rollback and vl < best:
                keep_for_rollback()
            elif cfg.rollback and not vl <= cfg.rollback * best:  # NaN included
                barrier()  # rank 0 wrote rollback.pt
                roll_back()
                history.setdefault("rollbacks", []).append([epoch + 1, vl, best])
                if progress:
                    bar.write(f"epoch {epoch + 1}: val {vl:.4g} > {cfg.rollback:g} x best {best:.4g}: back to the "
                              f"best epoch's weights, learning rate x {lr_scale[0]:g}")
            best = min(best, vl)
            checkpoint(epoch + 1)
            if progress:
                bar.write(f"epoch {epoch + 1}: loss {history['loss'][-1]:.4g}, val {vl:.4g}")
        if rank == 0 and out_dir is not None:
            write_curves(out_dir / "metrics.csv", history)
        if cfg.snapshot_every and (epoch + 1) % cfg.snapshot_every == 0 and out_dir is not None:
            with averaged():
                save_checkpoint(out_dir / "snapshots" / f"epoch_{epoch + 1:05d}.pt", model, epoch=epoch + 1, **extra)
        if out_of_time:
            break
    bar.close()
    barrier()
    if average is not None:  # the trained model is the average (its own weights stay in last.pt)
        model.load_state_dict(average.avg)
    return history


def fine_tune(model: nn.Module, train: Trajectories, cfg: TrainConfig, loss_fn: LossFn = segment_loss,
              meta: dict[str, Any] | None = None) -> nn.Module:
    """``model`` trained in place by ``fit`` on ``train`` from its current weights, writing nothing (no
    output directory, no resume state), and returned in eval mode: the planners' refinement on observed
    attempts. Pass a copy to keep the original."""
    fit(model, train, cfg, None, resume=False, meta=meta, progress=False, loss_fn=loss_fn)
    return model.eval()
