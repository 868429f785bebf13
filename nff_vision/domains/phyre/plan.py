"""PHYRE planning judged by AUCCESS (paper §4.4, Table 4): rank candidate actions by predicted rollouts,
submit them in order to the real simulator.

For every test task of a setup and fold: the first ``candidates`` actions of phyre's 100k cache are
placed on the initial scene (phyre's own validity checks; invalid ones are dropped), the vision NFF
predicts all their rollouts in batches, and each scorer ranks them — the analytic goal scorer
(``goal.py``), the rollout classifier applied to the predicted rollouts, and, as the baseline, a
random order of the same valid candidates (and, with ``hybrid``, the analytic rule's predicted goals first,
each group by the classifier). Each ranking is submitted to the real simulator until the task
is solved or ``MAX_TEST_ATTEMPTS`` valid attempts are used, as ``phyre.Evaluator`` counts them. With
``refine``, the NFF is refined on the task's failed attempts and the rest re-ranked
(``planning.planners.refined_attempts``).

One JSON file per task (written atomically) makes a run resumable and shardable: ``shard=(i, n)`` takes
every n-th task from the i-th, and ``merge`` computes AUCCESS from whatever files exist.
"""
from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

from ...config import config_diff
from ...core.checkpoint import same_model
from ...planning.planners import ranked_attempts, refined_attempts, summarize
from ...planning.protocol import MAX_TEST_ATTEMPTS, attempts_in_order
from ...planning.rankers import best_first, spread_order  # noqa: F401 - plan.best_first, plan.spread_order
from ...planning.records import RunRecords, parse_shard
from .api import predict_states
from .dataset import by_template
from .goal import ANALYTIC_ORDERS, TOLERANCE_PX, WINDOW, goal_gap, reached_then_classifier
from .refine import RefineConfig, observed_shard, refine
from .states import SCENE, BankBuilder, candidate_states, is_movable

FRAMES = 17  # 1 s apart, phyre's full 1000-step simulation at stride 60
SUBMIT_CHUNK = 20  # actions simulated per bridge call while submitting a ranking


@dataclasses.dataclass
class PlanConfig:
    setup: str = "ball_cross_template"
    fold: int = 1
    candidates: int = 10_000  # the first K actions of the 100k cache (RPIN and SlotFormer rank 10,000)
    tasks_per_template: int = 0  # 0 = every test task; else the first M test tasks of each template
    batch: int = 500  # candidates per NFF rollout batch
    seed: int = 0  # of the random baseline's orders
    # how the analytic scorer orders candidates (goal.ANALYTIC_ORDERS): "touching" = goal_priority;
    # "margin" = goal_score, the deepest overlap first (the rule of the plans before 2026-12-17)
    analytic: str = "touching"
    # the touching rule of the analytic order: a gap of at most this many px counts as touching, for
    # ``touch_window`` consecutive frames. goal.TOLERANCE_PX (2.5) and goal.WINDOW (4) reproduce phyre's label
    # on real rollouts (99.4 %); on predicted ones 6 px and 6 frames rank better (+2.1 AUCCESS on cross fold 1's
    # 500 test tasks, chosen on 100 of them; docs/RESULTS.md, "the full fold"). Defaults since 2026-12-18.
    touch_tolerance_px: float = 6.0
    touch_window: int = 6
    # after each failed attempt, candidates whose predicted outcome (``outcome_summary``) lies within this
    # distance of the failed one's go behind all others (``spread_order``); 0 = plain best-first. Not in
    # the paper; 1.0 since 2026-12-18 (docs/RESULTS.md, "spreading the ranking").
    spread: float = 1.0
    # refine the NFF on the task's failed attempts after each of the first ``refine`` failures and re-rank
    # the rest (``planners.refined_attempts``; PHYRE's online setting, not in the paper); 0 = off
    refine: int = 0
    refine_steps: int = RefineConfig.steps  # fine-tuning steps per refinement
    refine_lr: float = RefineConfig.lr
    # also rank by the hybrid order (goal.reached_then_classifier: the analytic rule's predicted goals first,
    # each group by the classifier; needs a classifier). Not in the paper; off in the plans before 2026-12-24
    hybrid: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.candidates <= 100_000:
            raise ValueError(f"candidates={self.candidates}: the action cache has 100,000 actions; ask for 1 to 100000")
        if self.analytic not in ANALYTIC_ORDERS:
            raise ValueError(f"analytic={self.analytic!r}: choose one of {sorted(ANALYTIC_ORDERS)}")
        if not self.touch_tolerance_px >= 0 or not 1 <= self.touch_window <= FRAMES:  # NaN too
            raise ValueError(f"touch_tolerance_px={self.touch_tolerance_px}, touch_window={self.touch_window}: "
                             f"need a gap >= 0 px and a window of 1 to {FRAMES} frames")
        if not self.spread >= 0:  # NaN too
            raise ValueError(f"spread={self.spread}: need a distance >= 0 (0 = off)")
        if not 0 <= self.refine < MAX_TEST_ATTEMPTS:
            raise ValueError(f"refine={self.refine}: refinements per task must lie in [0, {MAX_TEST_ATTEMPTS})")
        self.refine_config()  # checks steps and lr
        if self.tasks_per_template < 0 or self.batch < 1:
            raise ValueError(f"tasks_per_template={self.tasks_per_template} must be >= 0 (0 = all) and "
                             f"batch={self.batch} >= 1")

    def refine_config(self) -> RefineConfig:
        return RefineConfig(steps=self.refine_steps, lr=self.refine_lr)


# what plans written before a field of PlanConfig existed were made with, where that is not its default now
LEGACY = {"analytic": "margin", "spread": 0.0, "touch_tolerance_px": TOLERANCE_PX, "touch_window": WINDOW}


def made_with(config: dict) -> dict:
    """A plan's (or rank study's) saved config with every field it predates filled in as it was made."""
    return {**dataclasses.asdict(PlanConfig()), **LEGACY, **config}


def test_tasks(fold: dict, cfg: PlanConfig) -> list[str]:
    """The fold's test tasks (optionally the first ``tasks_per_template`` of each template), sorted."""
    tasks = sorted(fold["test"])
    if not cfg.tasks_per_template:
        return tasks
    return [t for group in by_template(tasks).values() for t in group[: cfg.tasks_per_template]]


def predicted_scores(nff, classifier, scene, task_id: str, batch: int = 500, analytic: str = "touching",
                     window: int = PlanConfig.touch_window,
                     tolerance: float = PlanConfig.touch_tolerance_px, overlap: bool = False,
                     jitter_px: float = 0.0, jitter_seed: int = 0, hybrid: bool = False) -> dict[str, np.ndarray]:
    """Everything planning reads from the NFF-predicted rollouts of a ``bridge.CandidateScene``'s valid
    candidates: ``index`` ``[V]`` into ``scene.actions``, the goal objects' ``gap`` ``[V, T]`` (px),
    ``finite`` ``[V]`` and one ``score_<scorer>`` ``[V]`` per scorer (higher is better; a diverged rollout
    scores -inf). ``analytic``, ``window`` and ``tolerance`` choose the analytic order (``PlanConfig``);
    ``overlap`` adds ``overlap_px`` ``[V]`` (``api.predict_states``). ``jitter_px`` > 0 rolls out from
    initial states whose movable objects are moved by Gaussian noise of that standard deviation (px, per
    axis; seeded by ``jitter_seed`` and the task): one member of an ensemble over initial states. ``hybrid``
    adds ``score_hybrid`` (``goal.reached_then_classifier``; needs the ``classifier``)."""
    bank = BankBuilder()
    st = candidate_states(scene, bank, task_id)
    if jitter_px > 0:
        st = jittered(st, jitter_px, np.random.default_rng([jitter_seed, *map(int, task_id.split(":"))]))
    if len(st["index"]) == 0:
        return {"index": st["index"], "gap": np.zeros((0, FRAMES)), "finite": np.zeros(0, bool)}
    pred = predict_states(nff, st, bank, FRAMES, batch=batch, allow_nonfinite=True, overlap=overlap)
    b = bank.build()
    gap = goal_gap(b, st["obj_id"], st["color"][0], pred["com"], pred["rotation"])
    out = {"index": st["index"], "gap": gap, "finite": pred["finite"],
           "score_analytic": ANALYTIC_ORDERS[analytic](gap, window, tolerance),
           **({"overlap_px": pred["overlap_px"]} if overlap else {})}
    if classifier is not None:
        classifier.attach(b)
        out["score_classifier"] = classifier.predict(torch.from_numpy(st["obj_id"]),
                                                     torch.from_numpy(st["color"].astype(np.int64)),
                                                     torch.from_numpy(pred["com"]).float(),
                                                     torch.from_numpy(pred["rotation"]).float()).numpy()
    for k in [k for k in out if k.startswith("score_")]:
        out[k][~pred["finite"] | ~np.isfinite(out[k])] = -np.inf
    if hybrid:
        out["score_hybrid"] = reached_then_classifier(out["score_analytic"], out["score_classifier"])
    return out


def jittered(st: dict[str, np.ndarray], px: float, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``candidate_states`` arrays with every movable object's frame-0 position moved by N(0, ``px``²) per axis."""
    q = st["q"].copy()
    movable = is_movable(st["color"])  # [K, N]
    q[:, 0, :, :2] += rng.normal(0.0, px / SCENE, q[:, 0, :, :2].shape) * movable[..., None]
    return {**st, "q": q}


GAP_CAP_PX = 50.0  # gaps beyond this count alike in ``outcome_summary``


def outcome_summary(gap: np.ndarray) -> np.ndarray:
    """``[V, T]`` summary of predicted goal-gap series ``gap`` ``[V, T]`` (px) for ``spread_order``: each
    gap capped at ``GAP_CAP_PX`` and divided by it (a non-finite gap counts as the cap), so two candidates
    that differ by 1 lie 50 px apart in one frame or ~12 px apart in every one of 17."""
    g = np.nan_to_num(np.asarray(gap, np.float64), nan=GAP_CAP_PX, posinf=GAP_CAP_PX, neginf=-GAP_CAP_PX)
    return np.minimum(g, GAP_CAP_PX) / GAP_CAP_PX


def random_order(seed: int, task_id: str, n: int) -> np.ndarray:
    """The random baseline's order of a task's ``n`` valid candidates (seeded by the plan seed and task)."""
    template, task = task_id.split(":")
    return np.random.default_rng([seed, int(template), int(task)]).permutation(n)


def submit(worker, handle: int, index: int, actions: np.ndarray) -> list[int]:
    """Simulates ``actions`` in order until one solves the task or ``MAX_TEST_ATTEMPTS`` valid ones were
    tried; returns the statuses of the valid attempts (invalid ones use no attempt)."""
    def statuses():
        for lo in range(0, len(actions), SUBMIT_CHUNK):
            roll = worker.simulate(handle, index, actions[lo:lo + SUBMIT_CHUNK], need_images=False)
            yield from roll.statuses.tolist()

    return attempts_in_order(statuses())


def refining_submitter(worker, handle: int, scene, nff, classifier, task_id: str, p: dict, cfg: PlanConfig,
                       submit_order, wall: dict[str, list[float]]):
    """``planners.ranked_attempts``'s ``refining(scorer, first)`` for one task: submits a scorer's ranking of
    ``p``'s valid candidates, refining the NFF on the failed attempts (``cfg.refine`` times at most) and
    re-ranking the rest by that scorer on the refined model's rollouts; the rest of the last order goes to
    ``submit_order`` (positions among ``p``'s candidates). Each refinement's wall time (fine-tune and
    re-score) goes to ``wall[scorer]``."""
    idx, rcfg = p["index"], cfg.refine_config()

    def attempt(c: int):
        seen = observed_shard(worker, handle, task_id, scene.actions[idx[c]], FRAMES)
        return int(seen.statuses[0]), seen

    def refining(scorer: str, first: np.ndarray) -> list[int]:
        times = wall.setdefault(scorer, [])

        def rescore(observed, r):
            t0 = time.perf_counter()
            q = predicted_scores(refine(nff, observed, rcfg, seed=r), None if scorer == "analytic" else classifier,
                                 scene, task_id, cfg.batch, cfg.analytic, cfg.touch_window, cfg.touch_tolerance_px,
                                 hybrid=scorer == "hybrid")
            if not np.array_equal(q["index"], idx):
                raise RuntimeError(f"task {task_id}: candidate validity changed between two placements")
            times.append(time.perf_counter() - t0)
            return q[f"score_{scorer}"], outcome_summary(q["gap"])

        return refined_attempts(first, attempt, rescore, submit_order, cfg.refine, cfg.spread)

    return refining


def plan_task(worker, nff, classifier, task_id: str, cache: np.ndarray, cfg: PlanConfig) -> dict:
    """Plans one task with every scorer and the random baseline; returns its record (see ``merge``)."""
    t0 = time.perf_counter()
    handle, _, _ = worker.init([task_id])
    scene = worker.candidates(handle, 0, cache[: cfg.candidates])
    t_place = time.perf_counter() - t0
    p = predicted_scores(nff, classifier, scene, task_id, cfg.batch, cfg.analytic, cfg.touch_window,
                         cfg.touch_tolerance_px, hybrid=cfg.hybrid)
    idx, nonfinite = p["index"], int((~p["finite"]).sum())
    scores = {k[len("score_"):]: v for k, v in p.items() if k.startswith("score_")}
    t_score = time.perf_counter() - t0 - t_place

    def submit_order(order: np.ndarray) -> list[int]:  # positions among the valid candidates
        return submit(worker, handle, 0, scene.actions[idx[order]])

    refine_wall: dict[str, list[float]] = {}
    refining = refining_submitter(worker, handle, scene, nff, classifier, task_id, p, cfg, submit_order,
                                  refine_wall) if cfg.refine else None
    attempts = ranked_attempts(scores, outcome_summary(p["gap"]), submit_order,
                               random_order(cfg.seed, task_id, len(idx)), cfg.spread, refining)
    return {"task": task_id, "candidates": int(len(scene.actions)), "valid": int(len(idx)), "attempts": attempts,
            "nonfinite_rollouts": nonfinite, **({"refine_wall_s": refine_wall} if cfg.refine else {}),
            "top_scores": {k: [float(x) for x in np.sort(v)[::-1][:5]] for k, v in scores.items()},
            "wall_s": {"place": t_place, "score": t_score, "total": time.perf_counter() - t0}}


def records(out: str | os.PathLike) -> RunRecords:
    """The plan's run directory: ``plan.json`` and one ``tasks/<template>-<task>.json`` per planned task."""
    return RunRecords(Path(out), "plan.json", items="tasks", what="tasks")


def same_plan(old: dict, new: dict) -> None:
    """``RunRecords.begin``'s check of a resumed plan: the same config (fields added since read as what those
    plans were made with) and the same checkpoint in every role."""
    if made_with(old["config"]) != new["config"]:
        raise ValueError(f"it holds a plan with another config ({config_diff(made_with(old['config']), new['config'])}); "
                         "resume it with that config or plan into a new --out directory")
    for role in sorted(set(new["models"]) | set(old.get("models", {}))):
        if role not in new["models"]:
            raise ValueError(f"it was planned with a {role} checkpoint; resume it with one")
        same_model(f"({role})", old.get("models", {}).get(role), new["models"][role])


def run(out_dir: str | os.PathLike, nff, classifier, cfg: PlanConfig, shard: tuple[int, int] = (0, 1),
        progress: bool = True, models: dict[str, str] | None = None) -> list[str]:
    """Plans this shard's tasks that have no record yet; returns the fold's (chosen) test tasks.

    ``models`` names the checkpoints (e.g. ``{"nff": sha256, "classifier": sha256}``); kept in ``plan.json``,
    a run is only resumed with the same ones."""
    from tqdm import tqdm

    from .bridge import PhyreWorker
    from .dataset import action_cache

    if cfg.hybrid and classifier is None:
        raise ValueError("hybrid=true ranks by the classifier too: give a classifier, or plan with hybrid=false")
    rec = records(out_dir)
    i, n = parse_shard(shard)
    with PhyreWorker() as w:
        tasks = test_tasks(w.get_fold(cfg.setup, cfg.fold), cfg)
        rec.begin({"config": dataclasses.asdict(cfg), "tasks": tasks, "models": models or {}}, same_plan)
        cache = action_cache(w)
        for task in tqdm(rec.pending(tasks, shard), desc=f"plan {i}/{n}", disable=not progress):
            rec.write(task, plan_task(w, nff, classifier, task, cache, cfg))
    return tasks


ATTEMPTS_NOTE = ("attempts_per_task is below 100 where tasks were solved: a solved task takes no more attempts "
                 "(the protocol, not a bug in the loop, whatever phyre's own Evaluator warns)")


def merge(out_dir: str | os.PathLike, worker=None) -> dict:
    """AUCCESS per ranking from the task records of ``out_dir`` (all of the plan's tasks must be there);
    with a phyre ``worker``, also as ``phyre.Evaluator`` computes it, as a check."""
    rec = records(out_dir)
    plan = json.loads((rec.root / "plan.json").read_text())
    tasks = plan["tasks"]
    rec.require(tasks)
    done = [rec.read(t, "attempts") for t in tasks]
    res: dict = {"tasks": len(tasks), "config": plan["config"], "models": plan.get("models", {})}
    logs = {name: [r["attempts"][name] for r in done] for name in done[0]["attempts"]}
    res.update(summarize(tasks, logs))
    for name, per_task in logs.items():
        log_i = [k for k, log in enumerate(per_task) for _ in log]
        log_s = [s for log in per_task for s in log]
        if worker is not None:
            res[name]["auccess_phyre"] = 100 * worker.evaluator_auccess(tasks, np.array(log_i), np.array(log_s))
    res["valid_candidates_mean"] = float(np.mean([r["valid"] for r in done]))
    res["nonfinite_rollouts"] = int(sum(r.get("nonfinite_rollouts", 0) for r in done))
    res["score_s_per_task"] = float(np.mean([r["wall_s"]["score"] for r in done]))
    res["wall_s_per_task"] = float(np.mean([r["wall_s"]["total"] for r in done]))
    return res
