"""PHYRE rollout datasets: sampled from the real simulator, stored as one shard per task plus a manifest.

Protocol (paper, Appendix B "PHYRE"): for a setup and fold, ``templates`` templates of the train + dev
tasks (published methods train on both), ``tasks_per_template`` tasks of each, and ``actions_per_task``
actions per task drawn from the 100k action cache, half solved and half not. Each task's candidates are
the cache in an order fixed by ``(seed, template, task)``, scanned until both quotas are met, so the
result does not depend on the order or the number of workers.

Layout of a dataset directory::

    manifest.json          config, cache checksum, the task plan and one entry per finished shard
    shards/00008-012.npz   all rollouts of task 00008:012

Shard fields (K actions, T = 1 + 1000 // stride frames, N objects with the red ball last; px, rad, s):

===================  ===================  ===============================================================
field                shape / dtype        meaning
===================  ===================  ===============================================================
task_id              [] str               e.g. ``00008:012``
actions              [K, 3] f4            (x, y, r) in [0, 1]
cache_index          [K] i8               row of the action cache
statuses             [K] i1               1 solved, -1 not solved
lengths              [K] i2               true frames; frames >= length repeat the last one
images               [K, T, 256, 256] u1  phyre colour codes, row 0 at the bottom
features             [K, T, N, 14] f4     phyre's featurized objects (jars at their centre of mass)
poses                [K, T, N, 3] f8      body origin x, y and angle, for rasterising masks
velocities           [K, T, N, 3] f4      vx, vy, angular velocity at each frame (chunk start)
ball_radius          [K] f8               radius of the placed ball
scene_*              see ObjectShapes     body-frame geometry of the N - 1 scene objects
scanned              [] i8                candidates simulated to fill the quotas
object_masks         [K, T, N, 256, 32]   imported videos only (``mask_video.py``; no ``scene_*``): the
                     u1                   per-object masks, bit-packed along rows
===================  ===================  ===============================================================

Masks of generated shards are not stored: ``Shard.masks(k)`` rasterises them exactly from ``poses`` and
the geometry. An imported shard has no actions (zeros; ``cache_index`` -1) and may hold status 0 (unknown).
Padding repeats the last frame, so a solved rollout does not end in a tell-tale blank; use ``lengths``
(never the padding) to know which frames are real.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from ...config import from_dict, to_dict
from ...io import DataFileError, atomic_path, read_npz, sha256_file, write_json, write_npz
from .masks import SIZE, ObjectShapes, object_colors, rasterize

FORMAT = 1
MAX_STEPS = 1000  # phyre simulates at most 1000 steps
STEPS_PER_S = 60  # phyre's steps per second; a stride is a whole number of them
TIME_FIELDS = ("images", "features", "poses", "velocities", "object_masks")  # [K, T, ...]: one row per frame
SHARD_FIELDS = ("task_id", "actions", "cache_index", "statuses", "lengths", "images", "features", "poses",
                "velocities", "ball_radius", "scanned")
GEOMETRY_FIELDS = tuple("scene_" + f for f in ObjectShapes.FIELDS)  # a generated shard's (absent if imported)


def user_cache_dir() -> Path:
    """Where phyre's action cache is kept: ``$NFF_VISION_CACHE``, else ``$XDG_CACHE_HOME/nff_vision`` (by
    default ``~/.cache/nff_vision``), then ``phyre/``; never the install tree, which may be read-only."""
    base = os.environ.get("NFF_VISION_CACHE") or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "nff_vision"
    return Path(base) / "phyre"


CACHE_DIR = user_cache_dir()


@dataclasses.dataclass
class GenerateConfig:
    """What to sample; the defaults are the paper's 12,000 trajectories of cross-template fold 1."""

    setup: str = "ball_cross_template"
    fold: int = 1
    split: str = "train"  # "train" = phyre's train + dev tasks (what published methods train on), or "test"
    templates: int = 20  # how many templates of the train + dev tasks (all if fewer); 0 = all
    template_ids: tuple[str, ...] = ()  # explicit templates instead (must occur in train + dev)
    tasks_per_template: int = 20
    actions_per_task: int = 30
    solved_fraction: float = 0.5
    fill_unsolved: bool = True  # when a task has too few solved actions within max_scan, take unsolved ones
    max_scan: int = 20_000  # candidates simulated per task at most
    cache_size: int = 100_000
    cache_seed: int = 42
    seed: int = 0
    stride: int = 60

    def __post_init__(self) -> None:
        self.template_ids = tuple(self.template_ids)
        if self.split not in ("train", "test"):
            raise ValueError(f"split must be 'train' (train + dev tasks) or 'test', got {self.split!r}")
        if not 0 <= self.solved_fraction <= 1:
            raise ValueError(f"solved_fraction must be in [0, 1], got {self.solved_fraction}")
        for name in ("tasks_per_template", "actions_per_task", "max_scan", "cache_size", "stride"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    @property
    def frames(self) -> int:
        return 1 + MAX_STEPS // self.stride

    @property
    def quotas(self) -> tuple[int, int]:
        solved = int(round(self.actions_per_task * self.solved_fraction))
        return solved, self.actions_per_task - solved


def action_cache_path(size: int, seed: int, tier: str = "ball", cache_dir: Path = CACHE_DIR) -> Path:
    return Path(cache_dir) / f"action_cache_{tier}_{size}_{seed}.npy"


def action_cache(worker, size: int = 100_000, seed: int = 42, tier: str = "ball",
                 cache_dir: Path = CACHE_DIR) -> np.ndarray:
    """phyre's discrete action cache (the official one is size 100000, seed 42), regenerated offline with
    phyre's own sampler and kept on disk; ``[size, 3]`` float32."""
    path = action_cache_path(size, seed, tier, cache_dir)
    if path.is_file():
        try:
            arr = np.load(path, allow_pickle=False)
            if arr.shape == (size, 3):
                return arr
        except ValueError:
            pass  # a corrupt cache file is simply rebuilt
    arr = worker.action_cache(size, seed, tier)
    with atomic_path(path, suffix=".npy") as tmp:
        np.save(tmp, arr)
    return arr


def template_of(task: str) -> str:
    """The template id of a phyre task id (``"00012:345"`` → ``"00012"``)."""
    return task.split(":")[0]


def by_template(tasks) -> dict[str, list[str]]:
    """``tasks`` grouped by template, in the order given (templates in order of first appearance)."""
    out: dict[str, list[str]] = {}
    for t in tasks:
        out.setdefault(template_of(t), []).append(t)
    return out


def plan_tasks(fold: dict, cfg: GenerateConfig) -> list[str]:
    """The task ids to sample, template by template, from a ``get_fold`` result (train + dev, or test)."""
    pool = sorted(set(fold["train"]) | set(fold["dev"])) if cfg.split == "train" else sorted(fold["test"])
    groups = by_template(pool)
    if cfg.template_ids:
        unknown = [t for t in cfg.template_ids if t not in groups]
        if unknown:
            raise ValueError(f"templates {unknown} have no {cfg.split} tasks in {cfg.setup} fold {cfg.fold}; "
                             f"available: {sorted(groups)}")
        templates = list(cfg.template_ids)
    else:
        templates = sorted(groups)
        if 0 < cfg.templates < len(templates):
            rng = np.random.default_rng([cfg.seed, 0])
            templates = sorted(rng.choice(templates, cfg.templates, replace=False).tolist())
    tasks = []
    for tpl in templates:
        rng = np.random.default_rng([cfg.seed, int(tpl)])
        ids = groups[tpl]
        k = min(cfg.tasks_per_template, len(ids))
        tasks += sorted(rng.choice(ids, k, replace=False).tolist())
    return tasks


def candidate_order(task_id: str, cfg: GenerateConfig) -> np.ndarray:
    """The cache rows a task's sampling scans, in order (depends only on the seed and the task)."""
    template, task = (int(x) for x in task_id.split(":"))
    rng = np.random.default_rng([cfg.seed, template, task])
    return rng.permutation(cfg.cache_size)[: cfg.max_scan]


def shard_name(task_id: str) -> str:
    return f"shards/{task_id.replace(':', '-')}.npz"


def _pad(per_action: Sequence[np.ndarray], frames: int) -> np.ndarray:
    """Stacks ragged ``[L_k, ...]`` arrays to ``[K, frames, ...]``, repeating each one's last frame."""
    out = []
    for a in per_action:
        extra = frames - len(a)
        out.append(np.concatenate([a, np.repeat(a[-1:], extra, 0)]) if extra > 0 else a[:frames])
    return np.stack(out)


def collect_task(worker, handle: int, index: int, task_id: str, cache: np.ndarray,
                 cfg: GenerateConfig) -> dict[str, np.ndarray]:
    """Samples one task's rollouts through ``worker`` and returns its shard arrays."""
    order = candidate_order(task_id, cfg)
    n_solved, n_unsolved = cfg.quotas
    roll = worker.collect(handle, index, cache[order], n_solved, n_unsolved, cfg.stride, cfg.max_scan,
                          cfg.fill_unsolved)
    if len(roll.statuses) == 0:
        raise RuntimeError(f"task {task_id}: no valid action among the first {cfg.max_scan} candidates")
    return shard_arrays(task_id, roll, cache[order[roll.chosen]], order[roll.chosen], cfg.frames)


def shard_arrays(task_id: str, roll, actions: np.ndarray, cache_index: np.ndarray, frames: int) -> dict[str, np.ndarray]:
    """A task's ``TaskRollouts`` as shard arrays (module docstring), ragged rollouts padded to ``frames``."""
    split = np.cumsum(roll.lengths)[:-1]
    arrays = {
        "task_id": np.array(task_id),
        "actions": np.asarray(actions, np.float32).reshape(-1, 3),
        "cache_index": np.asarray(cache_index, np.int64),
        "statuses": roll.statuses.astype(np.int8),
        "lengths": roll.lengths.astype(np.int16),
        "scanned": np.array(roll.scanned, np.int64),
        "ball_radius": roll.ball_radius.astype(np.float64),
    }
    for name in ("images", "features", "poses", "velocities"):
        arrays[name] = _pad(np.split(getattr(roll, name), split), frames)
    arrays.update(roll.scene_shapes.to_arrays(prefix="scene_"))
    return arrays


# ---------------------------------------------------------------------------------------------------------
# reading


@dataclasses.dataclass
class Shard:
    """The rollouts of one task (see the module docstring for the fields), recorded every ``stride`` simulator
    steps (``frame_dt`` seconds apart)."""

    path: Path
    arrays: dict[str, np.ndarray]
    stride: int = 60

    def __post_init__(self) -> None:
        if not isinstance(self.stride, (int, np.integer)) or self.stride < 1:
            raise ValueError(f"{self.path}: stride={self.stride!r} must be a whole number of simulator steps >= 1")

    @property
    def frame_dt(self) -> float:
        """Seconds between two of its frames."""
        return self.stride / STEPS_PER_S

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.__dict__["arrays"][name]
        except KeyError:
            raise AttributeError(name) from None

    def __len__(self) -> int:
        return len(self.arrays["statuses"])

    @property
    def task(self) -> str:
        return str(self.arrays["task_id"])

    @property
    def imported(self) -> bool:
        """Whether the shard holds imported mask videos (``mask_video.py``) rather than phyre's geometry."""
        return "object_masks" in self.arrays

    def shapes(self, k: int) -> ObjectShapes:
        if self.imported:
            raise ValueError(f"{self.path}: an imported mask video has masks, not body geometry")
        return ObjectShapes.from_arrays(self.arrays, prefix="scene_").with_ball(float(self.ball_radius[k]))

    def masks(self, k: int, frames: slice | None = None) -> np.ndarray:
        """Per-object masks ``[T, N, 256, 256]`` bool of rollout ``k`` (exactly phyre's per-object rasters, or
        an imported video's own masks)."""
        if self.imported:
            packed = self.object_masks[k] if frames is None else self.object_masks[k][frames]
            return np.unpackbits(packed, axis=-1, count=SIZE).astype(bool)
        poses = self.poses[k] if frames is None else self.poses[k][frames]
        return rasterize(self.shapes(k), poses)

    def every(self, k: int) -> "Shard":
        """Every ``k``-th frame from frame 0, as if recorded at ``k`` times the stride (``lengths`` counting
        the real frames kept)."""
        if k < 1:
            raise ValueError(f"{self.path}: every({k}) needs k >= 1")
        if k == 1:
            return self
        arrays = {n: (v[:, ::k] if n in TIME_FIELDS else v) for n, v in self.arrays.items()}
        arrays["lengths"] = ((self.lengths.astype(np.int64) - 1) // k + 1).astype(self.lengths.dtype)
        return Shard(self.path, arrays, self.stride * k)

    def colors(self) -> np.ndarray:
        """Colour code of each object ``[N]``."""
        return object_colors(self.features[0, 0])


def check_shard(arrays: dict[str, np.ndarray], where: str) -> None:
    """Shape checks of one shard; ``DataFileError`` naming the file and field."""
    K = len(arrays["statuses"])
    T, N = arrays["features"].shape[1:3]
    expect = {"actions": (K, 3), "cache_index": (K,), "lengths": (K,), "images": (K, T, 256, 256),
              "features": (K, T, N, 14), "poses": (K, T, N, 3), "velocities": (K, T, N, 3), "ball_radius": (K,)}
    for name, shape in expect.items():
        if name == "images" and name not in arrays:  # not read (PhyreDataset.shard(images=False))
            continue
        if arrays[name].shape != shape:
            raise DataFileError(f"{where}: field {name!r} has shape {arrays[name].shape}, expected {shape}")
    imported = "object_masks" in arrays
    if imported and arrays["object_masks"].shape != (K, T, N, 256, 32):
        raise DataFileError(f"{where}: field 'object_masks' has shape {arrays['object_masks'].shape}, "
                            f"expected {(K, T, N, 256, 32)}")
    missing = [f for f in GEOMETRY_FIELDS if f not in arrays]
    if not imported and missing:
        raise DataFileError(f"{where}: missing field(s) {missing}")
    labels = {-1, 0, 1} if imported else {-1, 1}  # 0: an imported video without a label
    if not set(np.unique(arrays["statuses"]).tolist()) <= labels:
        raise DataFileError(f"{where}: field 'statuses' holds values other than {sorted(labels)}")
    if ((arrays["lengths"] < 1) | (arrays["lengths"] > T)).any():
        raise DataFileError(f"{where}: field 'lengths' outside [1, {T}]")
    for name in ("features", "poses", "velocities"):
        if not np.isfinite(arrays[name]).all():
            raise DataFileError(f"{where}: field {name!r} contains NaN or inf")


class PhyreDataset:
    """A generated dataset directory: its manifest and lazily loaded, checksum-verified shards."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        path = self.root / "manifest.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no PHYRE dataset manifest (create one with `nff phyre generate`)")
        try:
            self.manifest = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise DataFileError(f"{path}: not valid JSON ({e})") from e
        if self.manifest.get("format") != FORMAT:
            raise DataFileError(f"{path}: field 'format' is {self.manifest.get('format')!r}, expected {FORMAT}")
        self.config = from_dict(GenerateConfig, self.manifest["config"])
        self.entries = self.manifest["shards"]

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def complete(self) -> bool:
        return len(self.entries) == len(self.manifest["tasks"])

    def require_complete(self) -> None:
        """Refuses, naming the directory, a dataset whose generation has not finished."""
        if not self.complete:
            raise DataFileError(f"{self.root}: incomplete dataset, {len(self.entries)} of "
                                f"{len(self.manifest['tasks'])} task shards written; finish it by running the "
                                "same `nff phyre generate --out` again (it resumes)")

    def require_labels(self) -> None:
        """Refuses, naming the first such task, a dataset with rollouts of unknown outcome (status 0: mask
        videos imported without ``status``), which a solved/not-solved scorer cannot learn from or be judged on."""
        unknown = [e["task"] for e in self.entries if 0 in e["statuses"]]
        if unknown:
            raise DataFileError(f"{self.root}: task {unknown[0]} ({len(unknown)} task(s) in all) has rollouts of "
                                "unknown outcome (status 0); import them with a 'status' field")

    def shard(self, i: int, verify: bool = True, images: bool = True) -> Shard:
        """Task shard ``i``, checksum-verified; without ``images`` its rendered frames (most of its bytes, which
        states and masks do not need) are not read."""
        e = self.entries[i]
        path = self.root / e["file"]
        arrays = read_npz(path, SHARD_FIELDS, e["sha256"] if verify else None, skip=() if images else ("images",))
        check_shard(arrays, str(path))
        return Shard(path, arrays, self.config.stride)

    def __iter__(self) -> Iterator[Shard]:
        for i in range(len(self)):
            yield self.shard(i)

    def summary(self) -> dict:
        st = np.concatenate([np.asarray(e["statuses"]) for e in self.entries]) if self.entries else np.zeros(0)
        return {"tasks": len(self.entries), "planned_tasks": len(self.manifest["tasks"]),
                "trajectories": int(len(st)), "solved": int((st == 1).sum()), "unsolved": int((st == -1).sum()),
                "bytes": int(sum(e["bytes"] for e in self.entries)), "digest": self.digest()}

    def digest(self) -> str:
        """sha256 over the finished shards' task ids and checksums, in the manifest's order: equal for two
        generations exactly when they hold the same shards byte for byte (a regenerated dataset is checked
        against the digest a run recorded)."""
        return hashlib.sha256("".join(e["task"] + e["sha256"] for e in self.entries).encode()).hexdigest()


# ---------------------------------------------------------------------------------------------------------
# writing


def _manifest(cfg: GenerateConfig, cache_sha: str, tasks: list[str], done: dict[str, dict]) -> dict:
    return {"format": FORMAT, "config": to_dict(cfg), "cache_sha256": cache_sha, "tasks": tasks,
            "shards": [done[t] for t in tasks if t in done]}


def manifest_entry(task_id: str, arrays: dict[str, np.ndarray], sha: str, size: int) -> dict:
    return {"task": task_id, "file": shard_name(task_id), "sha256": sha, "bytes": size,
            "actions": arrays["actions"].tolist(), "cache_index": arrays["cache_index"].tolist(),
            "statuses": arrays["statuses"].tolist(), "lengths": arrays["lengths"].tolist(),
            "scanned": int(arrays["scanned"])}


def _resume_state(out: Path, cfg: GenerateConfig) -> dict[str, dict]:
    """Finished shards of an earlier run of the same config whose files still verify; removes the temporary
    files a killed run can leave behind (``atomic_path`` names them ``.<name>.<random><suffix>``)."""
    for stale in list(out.glob(".manifest.json.*")) + list((out / "shards").glob(".*.npz.*")):
        stale.unlink()
    path = out / "manifest.json"
    if not path.is_file():
        return {}
    old = json.loads(path.read_text())
    try:  # fields added since that run take their defaults
        same = to_dict(from_dict(GenerateConfig, old.get("config", {}))) == to_dict(cfg)
    except (KeyError, TypeError, ValueError):
        same = False
    if not same:
        raise ValueError(f"{path} was generated with a different config; use another --out or delete it.\n"
                         f"  on disk: {old.get('config')}\n  asked:   {to_dict(cfg)}")
    done = {}
    for e in old.get("shards", []):
        f = out / e["file"]
        if f.is_file() and sha256_file(f) == e["sha256"]:
            done[e["task"]] = e
        else:
            print(f"warning: shard {f} is missing or corrupt; regenerating it")
    return done


def generate(out: str | os.PathLike, cfg: GenerateConfig, workers: int = 2, progress: bool = True,
             limit: int | None = None) -> PhyreDataset:
    """Generates (or resumes) a dataset in ``out``; returns it. ``limit`` stops after that many new shards.

    Each shard is written atomically and then recorded in the manifest (also atomically), so a run killed
    at any point resumes with nothing lost or duplicated, and the result is byte-identical to an
    uninterrupted run.
    """
    from tqdm import tqdm

    from .bridge import PhyrePool

    out = Path(out)
    done = _resume_state(out, cfg)
    with PhyrePool(workers) as pool:
        w0 = pool.workers[0]
        fold = w0.get_fold(cfg.setup, cfg.fold)
        tasks = plan_tasks(fold, cfg)
        cache = action_cache(w0, cfg.cache_size, cfg.cache_seed, fold["tier"])
        cache_sha = sha256_file(action_cache_path(cfg.cache_size, cfg.cache_seed, fold["tier"]))
        todo = [t for t in tasks if t not in done][: limit if limit is not None else None]
        handles: dict[int, int] = {}
        index = {t: i for i, t in enumerate(tasks)}

        def work(worker, task_id):
            key = id(worker)
            if key not in handles:
                handles[key] = worker.init(tasks, fold["tier"])[0]
            arrays = collect_task(worker, handles[key], index[task_id], task_id, cache, cfg)
            path = out / shard_name(task_id)
            sha = write_npz(path, arrays)
            return task_id, manifest_entry(task_id, arrays, sha, path.stat().st_size)

        write_json(out / "manifest.json", _manifest(cfg, cache_sha, tasks, done))
        bar = tqdm(total=len(tasks), initial=len(done), desc=f"phyre {cfg.setup} fold {cfg.fold}", unit="task",
                   disable=not progress)
        for task_id, entry in pool.map(work, todo):
            done[task_id] = entry
            write_json(out / "manifest.json", _manifest(cfg, cache_sha, tasks, done))
            bar.update(1)
        bar.close()
    return PhyreDataset(out)
