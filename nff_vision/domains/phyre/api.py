"""PHYRE vision-NFF experiments as functions: train, predict a rollout from the initial scene, evaluate
(centre error and mask IoU against the real simulator), and true-vs-predicted pictures."""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import torch

from ...config import to_dict
from ...core.checkpoint import load_model, read_checkpoint
from ...core.runner import save_best, save_final
from ...core.data import Trajectories
from ...core.experiment import Experiment, read_experiment
from ...core.registry import create_model
from ...core.train import TrainConfig, fit
from ...runtime import model_device
from .dataset import STEPS_PER_S, GenerateConfig, PhyreDataset, Shard, shard_arrays, template_of
from .render import iou, render_rollout
from .states import SCENE, BankBuilder, is_movable, shard_motion, shard_states, states_from_shards


def phyre_train_config() -> TrainConfig:
    """The paper's PHYRE schedule (2-frame segments, batch 8, cosine 3e-4 → 5e-5, 500 epochs)."""
    return TrainConfig(epochs=500, segment=2, batch_size=8, lr=3e-4, lr_min=5e-5, weight_decay=0.0,
                       velocity_weight=0.1, grad_clip=1.0, checkpoint_every=1)


@dataclasses.dataclass
class PhyreExperiment(Experiment):
    """What ``nff phyre train`` runs."""

    model: str = "phyre_nff"
    train: TrainConfig = dataclasses.field(default_factory=phyre_train_config)
    val_tasks: int = 2  # tasks per template held out for validation (by task, never by action)
    # "i/k" (--set experiment.template_fold=i/k): train without the i-th of k groups of the data's templates
    # (sorted, every k-th from the i-th), so that its predictions of those templates show the errors of
    # unseen templates (the classifier's rollouts="unseen"); "" = every template
    template_fold: str = ""

    def __post_init__(self) -> None:
        if self.template_fold:
            fold_of(self.template_fold)


def fold_of(spec: str) -> tuple[int, int]:
    """``(i, k)`` of a template fold ``"i/k"`` (``0 <= i < k``, ``k >= 2``)."""
    try:
        i, k = (int(x) for x in str(spec).split("/"))
    except ValueError:
        raise ValueError(f"template_fold={spec!r} must be i/k, e.g. 0/4") from None
    if not 0 <= i < k or k < 2:
        raise ValueError(f"template_fold={spec!r}: needs 0 <= i < k and k >= 2")
    return i, k


def held_out_templates(ds: PhyreDataset, spec: str) -> list[str]:
    """The templates of ``ds`` that template fold ``spec`` (``"i/k"``) leaves out."""
    i, k = fold_of(spec)
    templates = sorted({template_of(e["task"]) for e in ds.entries})
    if len(templates) < k:
        raise ValueError(f"template_fold={spec!r}: {ds.root} has only {len(templates)} templates")
    return templates[i::k]


def load_experiment(path: str | os.PathLike | None, overrides: list[str] = ()) -> PhyreExperiment:
    return read_experiment(PhyreExperiment, path, overrides)


def split_tasks(ds: PhyreDataset, per_template: int) -> tuple[list[int], list[int]]:
    """Shard indices for training and validation: the last ``per_template`` tasks of each template."""
    by_template: dict[str, list[int]] = {}
    for i, e in enumerate(ds.entries):
        by_template.setdefault(template_of(e["task"]), []).append(i)
    train, val = [], []
    for idx in by_template.values():
        k = min(per_template, len(idx) - 1) if len(idx) > 1 else 0
        train += idx[: len(idx) - k]
        val += idx[len(idx) - k:]
    return sorted(train), sorted(val)


def train(data_dir: str | os.PathLike, out_dir: str | os.PathLike, exp: PhyreExperiment, progress: bool = True,
          device: str = "cpu", shards: list[int] | None = None) -> Path:
    """Trains on a generated dataset (validation on held-out tasks); returns the final checkpoint."""
    ds = PhyreDataset(data_dir)
    tr_idx, val_idx = split_tasks(ds, exp.val_tasks)
    held = held_out_templates(ds, exp.template_fold) if exp.template_fold else []
    last = Path(out_dir) / "last.pt"
    was = read_checkpoint(last).get("meta", {}).get("held_out_templates", []) if last.exists() else held
    if was != held:
        raise ValueError(f"{last} belongs to a run that left out templates {was}, this one leaves out {held}: "
                         "resume it with its template_fold, or train into a new --out directory")
    keep = lambda i: (shards is None or i in shards) and template_of(ds.entries[i]["task"]) not in held  # noqa: E731
    tr_idx, val_idx = [i for i in tr_idx if keep(i)], [i for i in val_idx if keep(i)]
    return train_on_shards((ds.shard(i, images=False) for i in tr_idx), out_dir, exp,
                           (ds.shard(i, images=False) for i in val_idx),
                           progress, device,
                           meta={"data": str(data_dir), "data_digest": ds.digest(), "train_tasks": len(tr_idx),
                                 "val_tasks": len(val_idx),
                                 "val_task_ids": [ds.entries[i]["task"] for i in val_idx],
                                 "held_out_templates": held})


def train_on_shards(shards, out_dir: str | os.PathLike, exp: PhyreExperiment, val_shards=(), progress: bool = True,
                    device: str = "cpu", meta: dict | None = None) -> Path:
    """Trains on the rollouts of ``shards`` (an iterable of ``Shard``, at their own frame interval); returns
    the final checkpoint."""
    torch.manual_seed(exp.train.seed)
    bank = BankBuilder()
    tr, bank, _ = states_from_shards(shards, bank)
    val_shards = list(val_shards)
    val = states_from_shards(val_shards, bank)[0] if val_shards else None
    if val is not None and val.dt != tr.dt:
        raise ValueError(f"validation frames {val.dt:g} s apart, training frames {tr.dt:g} s")
    model = create_model(exp.model, exp.model_config).to(device).attach(bank.build())
    meta = {**(meta or {}), "experiment": to_dict(exp)}
    hist = fit(model, tr, exp.train, out_dir, val=val, progress=progress, meta=meta)
    if (Path(out_dir) / "best.pt").exists():
        return save_best(out_dir, hist, {"n_train": len(tr)})  # the mask bank is data, not model: not saved
    model.force.bank = None  # stopped for time before any epoch was validated: the weights as they are
    return save_final(out_dir, model, exp, hist, {**meta, "n_train": len(tr)})


@torch.no_grad()
def predict_states(model, st: dict[str, np.ndarray], bank: BankBuilder, frames: int, dt: float = 1.0,
                   batch: int = 1000, allow_nonfinite: bool = False, overlap: bool = False) -> dict[str, np.ndarray]:
    """Predicted rollouts from frame 0 of ``st`` (``shard_states`` arrays: what an agent sees, the initial
    scene with the placed ball, everything at rest), ``frames`` frames ``dt`` s apart, ``batch`` rollouts at a
    time. Returns com ``[K, T, N, 2]`` px and rotation ``[K, T, N]`` rad since frame 0, and ``finite`` ``[K]``.
    A rollout with NaN or inf raises, unless ``allow_nonfinite`` (a planner then ranks it last). With
    ``overlap``, also ``overlap_px`` ``[K]``: the deepest overlap of a movable object over the frames.
    Rolled out on the model's device."""
    model.attach(bank.build())
    dev = model_device(model)
    K, N = st["obj_id"].shape
    times = torch.arange(frames, dtype=torch.float32, device=dev) * dt
    out, depth = [], []
    for lo in range(0, K, batch):
        sl = slice(lo, lo + batch)
        q0 = torch.from_numpy(st["q"][sl, 0]).float().to(dev)
        ctx = states_context(st, sl, dev)
        q = model.rollout(q0, torch.zeros_like(q0), ctx, times)[0]
        out.append(q.cpu())
        if overlap:
            depth.append((model.overlap(torch.nan_to_num(q), ctx) * SCENE).cpu())
    q = torch.cat(out).double().numpy()
    finite = np.isfinite(q).reshape(K, -1).all(1)
    if not finite.all():
        if not allow_nonfinite:
            bad = np.flatnonzero(~finite)
            raise FloatingPointError(f"the predicted rollouts {bad[:5].tolist()} contain NaN or inf")
        q[~finite] = st["q"][~finite, :1]  # frozen at the start, so that scorers see finite numbers
    extent = bank.extent(st["obj_id"])[:, None]
    res = {"com": q[..., :2] * SCENE, "rotation": q[..., 2] / extent - st["theta0"][:, None], "finite": finite}
    if overlap:
        res["overlap_px"] = torch.cat(depth).double().numpy()
    return res


def states_context(st: dict[str, np.ndarray], sl: slice = slice(None),
                   device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """The model context of the rollouts ``sl`` of ``shard_states`` arrays ``st``, on ``device``."""
    ctx = {"obj_id": torch.from_numpy(st["obj_id"][sl]), "color": torch.from_numpy(st["color"][sl].astype(np.int64)),
           "theta0": torch.from_numpy(st["theta0"][sl]).float(),
           "movable": torch.from_numpy(is_movable(st["color"][sl])).float()}
    return {k: v.to(device) for k, v in ctx.items()}


@torch.no_grad()
def overlap_shard(model, shard: Shard) -> dict[str, np.ndarray]:
    """The deepest overlap (px) of a moving object in another object or a wall over each rollout's frames
    (a solved real rollout's last frame repeats), ``[K]`` each: ``real`` (the simulator's states, measured
    with the model's contact geometry) and ``predicted`` (the model's rollout from frame 0, as
    ``predict_shard``)."""
    bank = BankBuilder()
    st = shard_states(shard, bank)
    pred = predict_states(model, st, bank, shard.images.shape[1], overlap=True)
    dev = model_device(model)
    q = torch.from_numpy(st["q"]).float().to(dev)
    real = model.overlap(q, states_context(st, device=dev)).double().cpu().numpy() * SCENE
    return {"real": real, "predicted": pred["overlap_px"]}


def predict_shard(model, shard: Shard, frames: int | None = None) -> dict[str, np.ndarray]:
    """``predict_states`` for every action of a shard, ``frames`` (default all of the shard's) at its frame
    interval (``Shard.frame_dt``)."""
    bank = BankBuilder()
    st = shard_states(shard, bank)
    try:
        return predict_states(model, st, bank, frames or shard.images.shape[1], shard.frame_dt)
    except FloatingPointError as e:
        raise FloatingPointError(f"{shard.path}: {e}") from None


def evaluate_shard(model, shard: Shard) -> dict[str, np.ndarray]:
    """Per rollout and frame: mean centre error (px) over dynamic objects and mean mask IoU, against the
    real simulator; also the same for the "nothing moves" baseline. Arrays ``[K, T]`` with NaN after a
    rollout's true length."""
    pred = predict_shard(model, shard)
    K, T = shard.lengths.shape[0], shard.images.shape[1]
    colors = shard.colors()
    dyn = ~np.isin(colors, (4, 6))
    out = {k: np.full((K, T), np.nan) for k in ("center_err", "iou", "center_err_static", "iou_static")}
    for k in range(K):
        n = int(shard.lengths[k])
        true_masks = shard.masks(k, slice(0, n))
        com0 = shard.features[k, 0, :, :2].astype(np.float64) * SCENE
        _, pm = render_rollout(true_masks[0], com0, pred["com"][k, :n], pred["rotation"][k, :n], colors)
        true_com = shard.features[k, :n, :, :2].astype(np.float64) * SCENE
        out["center_err"][k, :n] = np.linalg.norm(pred["com"][k, :n] - true_com, axis=-1)[:, dyn].mean(1)
        out["center_err_static"][k, :n] = np.linalg.norm(com0[None] - true_com, axis=-1)[:, dyn].mean(1)
        out["iou"][k, :n] = iou(pm[:, dyn], true_masks[:, dyn]).mean(1)
        out["iou_static"][k, :n] = iou(np.repeat(true_masks[:1, dyn], n, 0), true_masks[:, dyn]).mean(1)
    return out


def held_out_shards(ckpt: str | os.PathLike, ds: PhyreDataset) -> list[int]:
    """Shards of ``ds`` whose tasks the checkpoint's training run held out for validation (new tasks of the
    templates it trained on: the within-template test)."""
    ids = read_checkpoint(ckpt).get("meta", {}).get("val_task_ids")
    if not ids:
        raise ValueError(f"{ckpt} records no held-out tasks (it was not trained by `nff phyre train`)")
    tasks = [e["task"] for e in ds.entries]
    missing = [t for t in ids if t not in tasks]
    if missing:
        raise ValueError(f"held-out tasks {missing[:3]} of {ckpt} are not in {ds.root}")
    return [tasks.index(t) for t in ids]


def evaluate(ckpt: str | os.PathLike, data_dir: str | os.PathLike, shards: list[int] | None = None,
             progress: bool = True, held_out: bool = False, integrator=None,
             device: str = "cpu") -> dict[str, list[float]]:
    """Centre error (mean and median over rollouts) and IoU (mean) per frame, model and "nothing moves", and
    the fraction of diverged rollouts, on ``shards`` (or on the tasks the checkpoint's training held out, with
    ``held_out``). ``integrator`` (``IntegratorConfig``) replaces the checkpoint's at test time; rollouts run
    on ``device``."""
    from tqdm import tqdm

    model = load_model(ckpt, device, integrator=integrator, domain="phyre")
    ds = PhyreDataset(data_dir)
    ds.require_complete()
    if held_out:
        shards = held_out_shards(ckpt, ds)
    shards = list(range(len(ds))) if shards is None else shards
    rows = [evaluate_shard(model, one_second_shard(ds, i)) for i in tqdm(shards, desc="evaluate", disable=not progress)]
    cat = {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}  # [rollouts, T]
    res = {k: np.nanmean(v, 0).tolist() for k, v in cat.items()}
    res["center_err_median"] = np.nanmedian(cat["center_err"], 0).tolist()
    res["center_err_static_median"] = np.nanmedian(cat["center_err_static"], 0).tolist()
    alive = ~np.isnan(cat["center_err"])
    # rollouts whose predicted objects left the scene on average (> 256 px off): a diverged integration
    res["diverged"] = ((cat["center_err"] > 256) & alive).sum(0) / np.maximum(alive.sum(0), 1)
    res["diverged"] = res["diverged"].tolist()
    res["rollouts"] = int(len(cat["iou"]))
    return res


def action_shard(worker, task_id: str, action: np.ndarray, stride: int = 60) -> Shard:
    """The real simulator's rollout of one action on one task, as a one-rollout shard (frames ``stride``
    simulator steps apart; the default, 1 s)."""
    handle, _, _ = worker.init([task_id])
    roll = worker.collect_one(handle, 0, action, stride=stride)
    if roll is None:
        raise ValueError(f"action {list(action)} is invalid for task {task_id} (the ball overlaps an object)")
    frames = GenerateConfig(stride=stride).frames
    return Shard(Path(task_id), shard_arrays(task_id, roll, action, np.array([-1]), frames), stride=stride)


def rollout_frames(model, worker, task_id: str, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """True (real phyre) and predicted colour-code frames ``[T, 256, 256]`` of one action on one task."""
    shard = action_shard(worker, task_id, action)
    pred = predict_shard(model, shard)
    masks0 = shard.masks(0, slice(0, 1))[0]
    com0 = shard.features[0, 0, :, :2].astype(np.float64) * SCENE
    images, _ = render_rollout(masks0, com0, pred["com"][0], pred["rotation"][0], shard.colors())
    return shard.images[0], images, int(shard.statuses[0])


# the rollout classifier ---------------------------------------------------------------------------------
def classifier_train_config() -> TrainConfig:
    """Whole 17-frame rollouts (one "segment" each), Adam, cosine 1e-3 → 1e-5."""
    return TrainConfig(epochs=4, segment=17, batch_size=64, lr=1e-3, lr_min=1e-5, weight_decay=1e-4,
                       velocity_weight=0.0, grad_clip=1.0, checkpoint_every=1)


ROLLOUT_SOURCES = ("true", "nff", "both", "unseen")  # what the classifier can learn from (ClassifierExperiment.rollouts)


@dataclasses.dataclass
class ClassifierExperiment(Experiment):
    """What ``nff phyre train-classifier`` runs: rollouts of the training tasks (real ones by default), label
    solved."""

    model: str = "phyre_classifier"
    train: TrainConfig = dataclasses.field(default_factory=classifier_train_config)
    val_tasks: int = 1  # tasks per template held out (the same split rule as the NFF's)
    # which rollouts it learns from: "true" (the real simulator's), "nff" (the NFF checkpoint ``nff``
    # predicting them from frame 0, as planning shows them), "both", or "unseen": each rollout predicted by
    # the one of the checkpoints in ``nff`` (comma-separated, each trained with a template_fold) that never
    # saw its template, as planning on new templates shows them; the label is always the real one
    rollouts: str = "true"
    nff: str = ""

    def __post_init__(self) -> None:
        if self.rollouts not in ROLLOUT_SOURCES:
            raise ValueError(f"rollouts={self.rollouts!r} must be one of {ROLLOUT_SOURCES}")
        if self.rollouts != "true" and not self.nff:
            raise ValueError(f"rollouts={self.rollouts!r} needs the NFF checkpoint that predicts them (nff)")
        if self.rollouts != "unseen" and "," in self.nff:
            raise ValueError(f"nff={self.nff!r}: several checkpoints only with rollouts='unseen'")


def load_classifier_experiment(path: str | os.PathLike | None, overrides: list[str] = ()) -> ClassifierExperiment:
    return read_experiment(ClassifierExperiment, path, overrides)


def classifier_loss(model, batch, cfg) -> torch.Tensor:
    """The trainer's loss hook for the classifier (``cfg`` is unused: the loss is the model's own BCE)."""
    return model.loss(batch)


def one_second_step(stride: int, where: str | os.PathLike) -> int:
    """How many of a dataset's frames (``stride`` simulator steps apart) make 1 s, the frame interval that
    planning, the classifier and the prediction metrics read (``Shard.every``)."""
    if stride <= 0 or STEPS_PER_S % stride:
        raise ValueError(f"{where}: reading frames 1 s apart (60 simulator steps) needs a stride that divides "
                         f"60, not {stride}")
    return STEPS_PER_S // stride


def one_second_shard(ds: PhyreDataset, i: int) -> Shard:
    """Shard ``i`` of ``ds`` at frames 1 s apart (dense data thinned), as the model predicts and scorers read."""
    return ds.shard(i).every(one_second_step(ds.config.stride, ds.root))


def train_classifier(data_dir: str | os.PathLike, out_dir: str | os.PathLike, exp: ClassifierExperiment,
                     progress: bool = True, shards: list[int] | None = None, device: str = "cpu") -> Path:
    """Trains the rollout classifier on the real rollouts of a dataset's training tasks (validation on the
    held-out tasks, by the NFF's split rule); returns ``model.pt``, the best validation epoch's weights.
    Solved rollouts end early in phyre; the classifier sees them padded with their last frame."""
    ds = PhyreDataset(data_dir)
    ds.require_labels()
    tr_idx, val_idx = split_tasks(ds, exp.val_tasks)
    if shards is not None:
        tr_idx, val_idx = [i for i in tr_idx if i in shards], [i for i in val_idx if i in shards]
    torch.manual_seed(exp.train.seed)
    k = one_second_step(ds.config.stride, data_dir)
    tr, bank, tr_tasks = states_from_shards(ds.shard(i, images=False) for i in tr_idx)
    val, _, val_tasks = (states_from_shards((ds.shard(i, images=False) for i in val_idx), bank) if val_idx
                         else (None, bank, []))
    tr, val = (None if t is None else t.every(k) for t in (tr, val))  # the classifier's frames are 1 s apart
    for t in (tr, val):
        if t is not None:
            t.length.fill_(t.q.shape[1])  # padded frames repeat the last real one
    if exp.rollouts == "unseen":
        unseen_template_models(exp.nff.split(","), tr_tasks + val_tasks)  # fails before any rollout
        loaded: dict[str, torch.nn.Module] = {}  # each checkpoint read once for both splits
        tr, val = (None if t is None else unseen_predictions(exp.nff.split(","), t, bank, tasks, device, loaded)
                   for t, tasks in ((tr, tr_tasks), (val, val_tasks)))
    elif exp.rollouts != "true":
        nff = load_model(exp.nff, device, domain="phyre").eval()
        tr, val = (None if t is None else with_predictions(nff, t, bank, exp.rollouts == "both") for t in (tr, val))
    model = create_model(exp.model, exp.model_config).to(device).attach(bank.build())
    meta = {"data": str(data_dir), "experiment": to_dict(exp), "train_tasks": len(tr_idx),
            "val_task_ids": [ds.entries[i]["task"] for i in val_idx], "n_train": len(tr),
            "solved_fraction": float((tr.ctx["status"] > 0).float().mean())}
    hist = fit(model, tr, exp.train, out_dir, val=val, progress=progress, meta=meta, loss_fn=classifier_loss)
    return save_best(out_dir, hist)


@torch.no_grad()
def predicted_rollouts(nff, traj: Trajectories, bank: BankBuilder, batch: int = 500) -> Trajectories:
    """``traj`` with its positions ``q`` replaced by the NFF's rollouts from frame 0 at rest, what a planner
    sees (``predict_states``); a rollout that diverges stays at frame 0, as the planner ranks it. Padding
    objects keep their (ignored) values."""
    nff.attach(bank.build())
    dev = model_device(nff)
    q = traj.q.clone()
    times = traj.times().to(dev)
    for lo in range(0, len(traj), batch):  # shards are contiguous: a slice's padding is mostly shared
        part = traj.select(slice(lo, lo + batch)).compact().to(dev)
        n = part.q.shape[2]
        ctx = {**part.ctx, "valid": part.valid}
        pred = nff.rollout(part.q[:, 0], torch.zeros_like(part.q[:, 0]), ctx, times)[0].float()
        bad = ~torch.isfinite(pred).flatten(1).all(1)
        pred[bad] = part.q[bad, :1].expand(-1, traj.n_frames, -1, -1)
        q[lo:lo + len(part), :, :n] = pred.to(q.device)
    return dataclasses.replace(traj, q=q, qd=torch.zeros_like(q))


def unseen_template_models(ckpts: list[str], tasks: list[str]) -> dict[str, str]:
    """For every template of ``tasks``, the one checkpoint of ``ckpts`` whose training left it out (its
    ``template_fold``, recorded as ``held_out_templates``).

    Raises:
        ValueError: a checkpoint left no template out, or a template is left out by none or by several.
    """
    by_template: dict[str, str] = {}
    for c in ckpts:
        held = read_checkpoint(c).get("meta", {}).get("held_out_templates") or []
        if not held:
            raise ValueError(f"{c} was trained on every template (train it with template_fold=i/k)")
        for t in held:
            if t in by_template:
                raise ValueError(f"template {t} is left out by both {by_template[t]} and {c}")
            by_template[t] = c
    missing = sorted({template_of(t) for t in tasks} - set(by_template))
    if missing:
        raise ValueError(f"no checkpoint of {ckpts} left out template(s) {missing}")
    return by_template


@torch.no_grad()
def unseen_predictions(ckpts: list[str], traj: Trajectories, bank: BankBuilder, tasks: list[str],
                       device: str = "cpu", loaded: dict[str, torch.nn.Module] | None = None) -> Trajectories:
    """``traj`` with each rollout (of task ``tasks[s]``) predicted by the checkpoint of ``ckpts`` that never
    saw its template (``unseen_template_models``, ``predicted_rollouts``). ``loaded`` (checkpoint -> model)
    holds the models already read and gains the ones read here."""
    by_template = unseen_template_models(ckpts, tasks)
    loaded = {} if loaded is None else loaded
    q = traj.q.clone()
    for c in sorted(set(by_template.values())):
        idx = torch.tensor([s for s, t in enumerate(tasks) if by_template[template_of(t)] == c], dtype=torch.long)
        if len(idx):
            if c not in loaded:
                loaded[c] = load_model(c, device, domain="phyre").eval()
            q[idx] = predicted_rollouts(loaded[c], traj.select(idx), bank).q
    return dataclasses.replace(traj, q=q, qd=torch.zeros_like(q))


def with_predictions(nff, traj: Trajectories, bank: BankBuilder, keep_true: bool) -> Trajectories:
    """The NFF-predicted versions of ``traj``'s rollouts (``predicted_rollouts``), after the true ones if
    ``keep_true`` (twice the rollouts; ctx and labels repeated)."""
    pred = predicted_rollouts(nff, traj, bank)
    if not keep_true:
        return pred
    cat = lambda a, b: torch.cat([a, b])  # noqa: E731
    return Trajectories(cat(traj.q, pred.q), cat(traj.qd, pred.qd), cat(traj.length, pred.length),
                        cat(traj.valid, pred.valid), traj.dt, {k: cat(v, pred.ctx[k]) for k, v in traj.ctx.items()})


def roc_auc(score: np.ndarray, y: np.ndarray) -> float:
    """ROC AUC of ``score`` for labels ``y`` (bool): the chance that a positive scores above a negative, ties
    counting half (-inf allowed); nan without both labels."""
    score, y = np.asarray(score, np.float64), np.asarray(y, bool)
    order = np.argsort(score, kind="stable")
    ranks = np.empty(len(score))
    ranks[order] = np.arange(1, len(score) + 1)
    for v in np.unique(score):  # average ranks over ties
        ranks[score == v] = ranks[score == v].mean()
    n1, n0 = int(y.sum()), int((~y).sum())
    return float((ranks[y].sum() - n1 * (n1 + 1) / 2) / (n1 * n0)) if n1 and n0 else float("nan")


def binary_metrics(p: np.ndarray, y: np.ndarray, bins: int = 10) -> dict[str, float]:
    """Accuracy (threshold 0.5), ROC AUC, Brier score and expected calibration error (``bins`` equal-width
    bins) of probabilities ``p`` for labels ``y`` (bool)."""
    p, y = np.asarray(p, np.float64), np.asarray(y, bool)
    n1 = int(y.sum())
    auc = roc_auc(p, y)
    which = np.minimum((p * bins).astype(int), bins - 1)
    ece = sum(abs(p[which == b].mean() - y[which == b].mean()) * (which == b).mean()
              for b in range(bins) if (which == b).any())
    return {"accuracy": float(((p >= 0.5) == y).mean()), "auc": float(auc), "brier": float(((p - y) ** 2).mean()),
            "ece": float(ece), "n": int(len(p)), "positives": n1}


def score_shard(nff, classifier, shard: Shard) -> dict[str, np.ndarray]:
    """Both scorers on a shard's rollouts, real and NFF-predicted: classifier P(solved) and the analytic
    goal score (minus the best-window gap, px), each ``[K]``; plus the true labels."""
    from .goal import goal_gap, goal_score

    bank = BankBuilder()
    st = shard_states(shard, bank)
    b = bank.build()
    classifier.attach(b)
    obj_id, color = torch.from_numpy(st["obj_id"]), torch.from_numpy(st["color"].astype(np.int64))
    motions = {"true": shard_motion(shard)}
    pred = predict_states(nff, st, bank, shard.images.shape[1], allow_nonfinite=True)
    motions["nff"] = (pred["com"], pred["rotation"])
    out = {"label": shard.statuses > 0}
    for name, (com, rot) in motions.items():
        out[f"classifier_{name}"] = classifier.predict(obj_id, color, torch.from_numpy(com).float(),
                                                       torch.from_numpy(rot).float()).numpy()
        out[f"analytic_{name}"] = goal_score(goal_gap(b, st["obj_id"], shard.colors(), com, rot))
    return out


def evaluate_scorers(nff_ckpt, classifier_ckpt, data_dir, shards: list[int] | None = None, held_out: bool = False,
                     progress: bool = True, device: str = "cpu") -> dict[str, dict[str, float]]:
    """Accuracy, AUC and calibration of the classifier and the analytic scorer on real and NFF-predicted
    rollouts of ``shards`` (or, with ``held_out``, of the tasks the classifier's training held out); both
    models run on ``device``."""
    from tqdm import tqdm

    from .goal import TOLERANCE_PX

    nff, clf = (load_model(c, device, domain="phyre") for c in (nff_ckpt, classifier_ckpt))
    ds = PhyreDataset(data_dir)
    ds.require_complete()
    ds.require_labels()
    if held_out:
        shards = held_out_shards(classifier_ckpt, ds)
    shards = list(range(len(ds))) if shards is None else shards
    rows = [score_shard(nff, clf, one_second_shard(ds, i)) for i in tqdm(shards, desc="score", disable=not progress)]
    cat = {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}
    res = {}
    for name in ("classifier_true", "classifier_nff", "analytic_true", "analytic_nff"):
        s = cat[name]
        # the analytic score as a probability-like number for the same metrics: 1 when touching held
        p = s if name.startswith("classifier") else 1.0 / (1.0 + np.exp(-(s + TOLERANCE_PX)))
        res[name] = binary_metrics(p, cat["label"])
    res["rollouts"] = int(len(cat["label"]))
    res["tasks"] = len(shards)
    return res
