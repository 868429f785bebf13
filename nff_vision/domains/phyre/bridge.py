"""The only module that knows phyre runs in a second interpreter (Python 3.9, ``.venv-phyre``).

``PhyreWorker`` owns one long-lived worker process and speaks the binary protocol of ``worker.py`` over
its pipes; ``PhyrePool`` runs several for parallel work. A worker that dies is restarted and the request
retried once (simulators it had initialised are re-created from the recorded ``init`` calls).
"""
from __future__ import annotations

import dataclasses
import os
import subprocess
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import worker as protocol
from .masks import ObjectShapes  # the wire format is shared; the worker's phyre imports are lazy

ROOT = Path(__file__).resolve().parents[3]
WORKER = Path(__file__).with_name("worker.py")


class PhyreUnavailable(RuntimeError):
    """The Python 3.9 phyre environment is missing or broken."""


class PhyreError(RuntimeError):
    """phyre raised inside the worker; the message carries its error."""


def phyre_python() -> Path:
    """The interpreter of the phyre environment: ``$NFF_PHYRE_PYTHON`` or ``<repo>/.venv-phyre/bin/python``."""
    path = Path(os.environ.get("NFF_PHYRE_PYTHON", ROOT / ".venv-phyre" / "bin" / "python"))
    if not path.exists():
        raise PhyreUnavailable(
            f"phyre's Python 3.9 environment was not found at {path}. Create it with `make setup` (it needs a "
            "Python 3.9: pyenv's 3.9, or PYTHON39=/path/to/python3.9), or point NFF_PHYRE_PYTHON at a Python "
            "with phyre==0.2.2 installed.")
    return path


@dataclasses.dataclass
class Rollouts:
    """Results of ``simulate`` for K actions of one task.

    Attributes:
        statuses: ``[K]`` int, phyre's SimulationStatus (-1 not solved, 0 invalid, 1 solved).
        lengths: ``[K]`` frames returned per action (0 for invalid actions).
        images: ``[sum(lengths), 256, 256]`` uint8 colour codes, row 0 at the bottom, or None.
        features: ``[sum(lengths), n_obj, 14]`` featurized objects, or None.
    """

    statuses: np.ndarray
    lengths: np.ndarray
    images: np.ndarray | None
    features: np.ndarray | None

    def split(self, name: str) -> list[np.ndarray]:
        """Per-action arrays of ``images`` or ``features``."""
        arr = getattr(self, name)
        return np.split(arr, np.cumsum(self.lengths)[:-1]) if arr is not None else []


@dataclasses.dataclass
class TaskRollouts:
    """Rollouts ``collect`` chose for one task (K actions, L = sum of their lengths, N objects).

    Attributes:
        chosen: ``[K]`` indices into the candidate actions, in candidate order.
        statuses: ``[K]`` 1 solved, -1 not solved.
        lengths: ``[K]`` true frame counts (solved rollouts stop early).
        images: ``[L, 256, 256]`` uint8 colour codes, row 0 at the bottom.
        features: ``[L, N, 14]`` featurized objects (jars at their centre of mass; the red ball last).
        poses: ``[L, N, 3]`` body origin x, y (px) and angle (rad), for rasterising masks.
        velocities: ``[L, N, 3]`` vx, vy (px/s) and angular velocity (rad/s) at each frame.
        scene_shapes: body-frame geometry of the N - 1 scene objects (the same for every action).
        ball_radius: ``[K]`` radius (px) of the placed red ball of each action.
        scanned: how many candidates were simulated to find them.
    """

    chosen: np.ndarray
    statuses: np.ndarray
    lengths: np.ndarray
    images: np.ndarray
    features: np.ndarray
    poses: np.ndarray
    velocities: np.ndarray
    scene_shapes: ObjectShapes
    ball_radius: np.ndarray
    scanned: int

    def shapes(self, k: int) -> ObjectShapes:
        """Geometry of all N objects of rollout ``k`` (scene objects, then its ball)."""
        return self.scene_shapes.with_ball(float(self.ball_radius[k]))


@dataclasses.dataclass
class CandidateScene:
    """A task's initial scene and K candidate actions placed on it the way phyre places them.

    Attributes:
        actions: ``[K, 3]`` (x, y, r) in [0, 1].
        valid: ``[K]`` bool: phyre would simulate the action (in range, inside the scene, no occlusion).
        ball: ``[K, 3]`` the placed ball's centre x, y and radius (px), zeros where invalid.
        features: ``[N - 1, 14]`` featurized scene objects at rest.
        poses: ``[N - 1, 3]`` their body origins (px) and angles (rad).
        scene_shapes: their body-frame geometry.
    """

    actions: np.ndarray
    valid: np.ndarray
    ball: np.ndarray
    features: np.ndarray
    poses: np.ndarray
    scene_shapes: ObjectShapes


class PhyreWorker:
    """One phyre worker process."""

    def __init__(self) -> None:
        self._python = phyre_python()
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._inits: list[dict[str, Any]] = []  # replayed after a restart, so handles stay valid
        self._start()

    def _start(self) -> None:
        self._proc = subprocess.Popen([str(self._python), str(WORKER)], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=None)
        for req in self._inits:
            self._roundtrip(req, {})

    def _roundtrip(self, req: dict[str, Any], arrays: dict[str, np.ndarray]) -> tuple[dict, dict]:
        proc = self._proc
        protocol.write_message(proc.stdin, req, arrays)
        header, out = protocol.read_message(proc.stdout)
        if header is None:
            raise BrokenPipeError("phyre worker closed its output")
        return header, out

    def call(self, method: str, arrays: dict[str, np.ndarray] | None = None, **kwargs: Any) -> tuple[dict, dict]:
        """Sends one request; restarts a dead worker and retries once. Returns (header, arrays)."""
        req = {"method": method, **kwargs}
        with self._lock:
            for attempt in (0, 1):
                try:
                    header, out = self._roundtrip(req, arrays or {})
                    break
                except (OSError, EOFError):
                    if attempt:
                        raise PhyreUnavailable(f"phyre worker died twice running {method!r}")
                    self._restart()
            if not header.get("ok"):
                raise PhyreError(f"phyre {method}: {header.get('error')}")
            if method == "init":
                self._inits.append(req)
            return header, out

    def _restart(self) -> None:
        self.close()
        self._start()

    @property
    def pid(self) -> int:
        return self._proc.pid

    def close(self) -> None:
        if self._proc is not None:
            for s in (self._proc.stdin, self._proc.stdout):
                try:
                    s.close()
                except OSError:
                    pass
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
            self._proc = None

    def __enter__(self) -> "PhyreWorker":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # typed API ---------------------------------------------------------------------------------------
    def ping(self) -> dict[str, str]:
        return self.call("ping")[0]

    def get_fold(self, setup: str, fold: int) -> dict[str, Any]:
        """``{'train', 'dev', 'test': [task ids], 'tier': str}`` of ``phyre.get_fold(setup, fold)``."""
        h, _ = self.call("get_fold", setup=setup, fold=int(fold))
        return {k: h[k] for k in ("train", "dev", "test", "tier")}

    def init(self, task_ids: Sequence[str], tier: str = "ball") -> tuple[int, np.ndarray, list[np.ndarray]]:
        """Initialises a simulator; returns (handle, initial scenes ``[N, 256, 256]``, features per task)."""
        h, out = self.call("init", task_ids=list(task_ids), tier=tier)
        feats = np.split(out["features"], np.cumsum(out["object_counts"])[:-1])
        return h["handle"], out["scenes"], feats

    def relationships(self, task_ids: Sequence[str], tier: str = "ball") -> list[list[int]]:
        """phyre's goal relations of each task (``phyre.SpatialRelationship`` codes; 6 = TOUCHING)."""
        return self.call("relationships", task_ids=list(task_ids), tier=tier)[0]["relationships"]

    def simulate(self, handle: int, task_index: int, actions: np.ndarray, stride: int = 60,
                 need_images: bool = True, need_featurized_objects: bool = False) -> Rollouts:
        actions = np.asarray(actions, dtype=np.float64).reshape(-1, 3)
        h, out = self.call("simulate", {"actions": actions}, handle=handle, task_index=int(task_index),
                           stride=int(stride), need_images=need_images, need_featurized_objects=need_featurized_objects)
        return Rollouts(out["statuses"], out["lengths"], out.get("images"), out.get("features"))

    def geometry(self, features: np.ndarray) -> dict[str, np.ndarray]:
        """Body-frame shapes of objects ``[N, 14]`` as phyre rebuilds them (see ``masks.ObjectShapes``)."""
        return self.call("geometry", {"features": np.asarray(features, np.float32)})[1]

    def raster(self, features: np.ndarray) -> np.ndarray:
        """phyre's own raster of each object alone: ``[N, 256, 256]`` uint8 colour codes."""
        return self.call("raster", {"features": np.asarray(features, np.float32)})[1]["rasters"]

    def collect(self, handle: int, task_index: int, candidates: np.ndarray, n_solved: int, n_unsolved: int,
                stride: int = 60, max_scan: int = 100_000, fill_unsolved: bool = False) -> TaskRollouts:
        """Scans ``candidates`` [M, 3] in order for ``n_solved`` solved and ``n_unsolved`` unsolved actions and
        returns their full rollouts (invalid actions are skipped). ``fill_unsolved``: if fewer solved ones
        exist within ``max_scan``, unsolved ones take their places."""
        h, out = self.call("collect", {"candidates": np.asarray(candidates, np.float64).reshape(-1, 3)},
                           handle=handle, task_index=int(task_index), n_solved=int(n_solved),
                           n_unsolved=int(n_unsolved), stride=int(stride), max_scan=int(max_scan),
                           fill_unsolved=bool(fill_unsolved))
        shapes = ObjectShapes.from_arrays(out, prefix="scene_")
        rest = {k: v for k, v in out.items() if not k.startswith("scene_")}
        return TaskRollouts(scanned=int(h["scanned"]), scene_shapes=shapes, **rest)

    def collect_one(self, handle: int, task_index: int, action: np.ndarray, stride: int = 60) -> TaskRollouts | None:
        """The full rollout of one given action, or None if phyre rejects it as invalid."""
        roll = self.collect(handle, task_index, np.asarray(action).reshape(1, 3), 1, 1, stride, max_scan=1)
        return roll if len(roll.statuses) else None

    def candidates(self, handle: int, task_index: int, actions: np.ndarray) -> "CandidateScene":
        """phyre's placement of candidate ``actions`` [K, 3] on a task without simulating them (see
        ``CandidateScene``)."""
        _, out = self.call("candidates", {"actions": np.asarray(actions, np.float64).reshape(-1, 3)},
                           handle=handle, task_index=int(task_index))
        return CandidateScene(np.asarray(actions, np.float64).reshape(-1, 3), out["valid"], out["ball"],
                              out["features"], out["poses"], ObjectShapes.from_arrays(out, prefix="scene_"))

    def action_cache(self, n: int = 100_000, seed: int = 42, tier: str = "ball") -> np.ndarray:
        """phyre's discrete action space of ``n`` actions (the official 100k cache is n=100000, seed=42)."""
        return self.call("action_cache", n=int(n), seed=int(seed), tier=tier)[1]["actions"]

    def evaluator_auccess(self, task_ids: Sequence[str], task_index: np.ndarray, status: np.ndarray) -> float:
        """AUCCESS that ``phyre.Evaluator`` computes for this attempt log (for checking our own)."""
        arrays = {"task_index": np.asarray(task_index, np.int64), "status": np.asarray(status, np.int64)}
        return self.call("evaluator", arrays, task_ids=list(task_ids))[0]["auccess"]


class PhyrePool:
    """``n`` workers; ``map(fn, items)`` runs ``fn(worker, item)`` on them in parallel, results in order."""

    def __init__(self, n: int = 2):
        self.workers = [PhyreWorker() for _ in range(n)]
        self._free: list[PhyreWorker] = list(self.workers)
        self._cv = threading.Condition()

    def _run(self, fn, item):
        with self._cv:
            while not self._free:
                self._cv.wait()
            w = self._free.pop()
        try:
            return fn(w, item)
        finally:
            with self._cv:
                self._free.append(w)
                self._cv.notify()

    def map(self, fn, items):
        with ThreadPoolExecutor(len(self.workers)) as ex:
            yield from ex.map(lambda it: self._run(fn, it), items)

    def close(self) -> None:
        for w in self.workers:
            w.close()

    def __enter__(self) -> "PhyrePool":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
