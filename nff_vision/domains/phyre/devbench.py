"""A fixed development benchmark for PHYRE planning: real outcomes computed once, any model judged in minutes.

A benchmark file holds, for a fixed set of test tasks, the valid candidates among the first ``candidates``
actions of phyre's cache and the real simulator's status of every one of them. Judging a model then needs
no simulator beyond placing the candidates (phyre's own validity check): the model scores every valid
candidate, and the AUCCESS of its planned order is counted offline exactly as ``phyre.Evaluator`` counts a
plan, since every status is known. Because the outcomes are fixed, two models (or two test-time settings of
one model) are compared task by task: paired differences with their standard errors.

Layout of a benchmark file (``.npz``, no pickles; ``FORMAT`` versioned):

=============  ==============  ======================================================================
field          shape / dtype   meaning
=============  ==============  ======================================================================
format         [] i8           ``FORMAT``
setup, fold    [] str, [] i8   the phyre evaluation setup and fold the tasks come from
candidates     [] i8           the first K actions of the 100k cache were placed
tasks          [S] str         task ids, e.g. ``00010:021``
offsets        [S + 1] i8      the valid candidates of task s are rows ``offsets[s]:offsets[s+1]``
index          [V] i4          position of each valid candidate in the cache
status         [V] i1          its real status (1 solved, -1 not solved)
=============  ==============  ======================================================================

A scoring run writes one ``.npz`` per task into a directory (atomic, so it resumes and shards): the
candidates' scores, predicted goal gaps and the largest predicted overlap between objects.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ...io import DataFileError, atomic_path, read_npz
from ...planning.planners import paired
from ...planning.protocol import attempts_in_order, is_solved, logged
from ...planning.records import RunRecords, parse_shard
from . import plan
from .dataset import by_template, template_of
from .goal import goal_reached, reached_then_classifier

FORMAT = 1
FIELDS = ("format", "setup", "fold", "candidates", "tasks", "offsets", "index", "status")
REPO_DATA = Path(__file__).resolve().parents[3] / "data" / "phyre"
# the benchmark of record since 2026-12-19: tasks 21-50 of each test template (150); its first 50 tasks are
# the first benchmark's, REPO_DATA / "devbench_cross_fold1.npz" (tasks 21-30, every result of 2026-12-18)
DEFAULT = REPO_DATA / "devbench_cross_fold1_150.npz"
SCORERS = ("analytic", "classifier", "hybrid")  # the orders a report ranks by (``score_<name>``); hybrid is
# derived from the other two (``goal.reached_then_classifier``), so its runs must have been scored with a classifier


@dataclasses.dataclass
class BenchConfig:
    """Which tasks: the test tasks after the first ``skip_per_template`` of each template, the next
    ``tasks_per_template`` of each (the default, tasks 21-50 of every cross-template test template of fold 1,
    is 150 tasks)."""

    setup: str = "ball_cross_template"
    fold: int = 1
    candidates: int = 1000
    skip_per_template: int = 20
    tasks_per_template: int = 30

    def __post_init__(self) -> None:
        if self.skip_per_template < 0 or self.tasks_per_template < 1 or not 1 <= self.candidates <= 100_000:
            raise ValueError(f"skip_per_template={self.skip_per_template} (>= 0), tasks_per_template="
                             f"{self.tasks_per_template} (>= 1), candidates={self.candidates} (1 to 100000)")


@dataclasses.dataclass
class Bench:
    setup: str
    fold: int
    candidates: int
    tasks: list[str]
    offsets: np.ndarray
    index: np.ndarray
    status: np.ndarray

    def task(self, s: int) -> tuple[np.ndarray, np.ndarray]:
        """``(index, status)`` of task ``s``'s valid candidates."""
        sl = slice(self.offsets[s], self.offsets[s + 1])
        return self.index[sl], self.status[sl]

    def select(self, tasks: list[str]) -> "Bench":
        """The benchmark of these of its ``tasks``, in this order."""
        pos = {t: s for s, t in enumerate(self.tasks)}
        missing = [t for t in tasks if t not in pos]
        if missing or not tasks:
            raise ValueError(f"tasks {missing[:3]} are not in the benchmark" if missing else "no tasks selected")
        keep = [pos[t] for t in tasks]
        parts = [self.task(s) for s in keep]
        offsets = np.cumsum([0] + [len(i) for i, _ in parts])
        return Bench(self.setup, self.fold, self.candidates, list(tasks), offsets,
                     np.concatenate([i for i, _ in parts]), np.concatenate([st for _, st in parts]))

    def without(self, other: "Bench") -> "Bench":
        """The benchmark of this one's tasks that ``other`` does not hold (e.g. the ones no decision has seen)."""
        seen = set(other.tasks)
        return self.select([t for t in self.tasks if t not in seen])

    def first_solutions(self, cache: np.ndarray, per_template: int) -> list[tuple[str, np.ndarray]]:
        """``(task, action)``: the first solving candidate (in cache order) of the first ``per_template``
        tasks of each template that have one; ``cache`` ``[K, 3]`` is the action cache the benchmark indexes."""
        out, taken = [], {}
        for s, task in enumerate(self.tasks):
            template = template_of(task)
            index, status = self.task(s)
            if taken.get(template, 0) >= per_template or not (status == 1).any():
                continue
            out.append((task, cache[index[int(np.argmax(status == 1))]]))
            taken[template] = taken.get(template, 0) + 1
        return out


def choose_tasks(fold: dict, cfg: BenchConfig) -> list[str]:
    """The benchmark's tasks of a ``get_fold`` result, template by template."""
    lo, hi = cfg.skip_per_template, cfg.skip_per_template + cfg.tasks_per_template
    return [t for group in by_template(sorted(fold["test"])).values() for t in group[lo:hi]]


def build(path: str | Path, cfg: BenchConfig, progress: bool = True) -> Bench:
    """Places every task's candidates and simulates each valid one in the real simulator (status only)."""
    from tqdm import tqdm

    from .bridge import PhyreWorker
    from .dataset import action_cache

    index, status, offsets = [], [], [0]
    with PhyreWorker() as w:
        tasks = choose_tasks(w.get_fold(cfg.setup, cfg.fold), cfg)
        cache = action_cache(w)[: cfg.candidates]
        for task in tqdm(tasks, desc="real outcomes", disable=not progress):
            handle, _, _ = w.init([task])
            idx = np.flatnonzero(w.candidates(handle, 0, cache).valid)
            st = np.concatenate([w.simulate(handle, 0, cache[idx[lo:lo + 500]], need_images=False).statuses
                                 for lo in range(0, len(idx), 500)]) if len(idx) else np.zeros(0, np.int64)
            index.append(idx.astype(np.int32))
            status.append(st.astype(np.int8))
            offsets.append(offsets[-1] + len(idx))
    bench = Bench(cfg.setup, cfg.fold, cfg.candidates, tasks, np.array(offsets, np.int64),
                  np.concatenate(index), np.concatenate(status))
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, format=np.int64(FORMAT), setup=np.str_(cfg.setup), fold=np.int64(cfg.fold),
                            candidates=np.int64(cfg.candidates), tasks=np.array(tasks), offsets=bench.offsets,
                            index=bench.index, status=bench.status)
    return bench


def load(path: str | Path) -> Bench:
    """A benchmark file, checked field by field; a bad one is named with what is wrong."""
    d = read_npz(path, FIELDS)
    if int(d["format"]) != FORMAT:
        raise DataFileError(f"{path}: field 'format' is {int(d['format'])}; this version reads format {FORMAT}")
    tasks, offsets, index, status = list(map(str, d["tasks"])), d["offsets"], d["index"], d["status"]
    if len(offsets) != len(tasks) + 1 or offsets[0] != 0 or offsets[-1] != len(index) or np.any(np.diff(offsets) < 0):
        raise DataFileError(f"{path}: field 'offsets' does not split the {len(index)} candidates into "
                            f"{len(tasks)} tasks")
    if len(status) != len(index) or not np.isin(status, (-1, 1)).all():
        raise DataFileError(f"{path}: field 'status' must hold 1 or -1 for each of the {len(index)} candidates")
    return Bench(str(d["setup"]), int(d["fold"]), int(d["candidates"]), tasks, offsets, index, status)


def records(out: str | Path) -> RunRecords:
    """A scoring run's directory: ``run.json`` and one ``<template>-<task>.npz`` of scores per task."""
    return RunRecords(Path(out), "run.json", suffix=".npz", what="tasks")


def same_run(old: dict, new: dict) -> None:
    """``RunRecords.begin``'s check of a resumed scoring run: the same benchmark, models and settings."""
    old.get("bench", {}).pop("tasks", None)  # written by runs before 2026-12-19; the task list is not a setting
    if old != json.loads(json.dumps(new)):
        raise ValueError("it holds a run of other models, settings or another benchmark; use another output directory")


def score(bench: Bench, nff, classifier, out_dir: str | Path, shard: tuple[int, int] = (0, 1),
          meta: dict | None = None, progress: bool = True, batch: int = 500, jitter_px: float = 0.0,
          jitter_seed: int = 0) -> None:
    """Scores every valid candidate of this shard's tasks with ``nff`` (and ``classifier``, or None) as
    ``nff phyre plan`` does; one file per task (resumable). ``meta`` (models, settings) is kept in
    ``run.json``, and a run only resumes with the same. A task's file does not depend on which other tasks
    the benchmark holds, so a directory scored on a benchmark also serves (and is completed for) a larger one
    of the same setup, fold and candidates. ``jitter_px``, ``jitter_seed``: rollouts from jittered initial
    states (``plan.predicted_scores``), one member of an ensemble over initial states."""
    from tqdm import tqdm

    from .bridge import PhyreWorker
    from .dataset import action_cache

    if not jitter_px >= 0:  # NaN too
        raise ValueError(f"jitter_px={jitter_px}: need a standard deviation >= 0 px (0 = the planned states)")
    rec = records(out_dir)
    rec.begin({"bench": {"setup": bench.setup, "fold": bench.fold, "candidates": bench.candidates}, **(meta or {})},
              same_run)
    i, n = parse_shard(shard)
    position = {t: s for s, t in enumerate(bench.tasks)}
    todo = [position[t] for t in rec.pending(bench.tasks, shard)]
    cfg = plan.PlanConfig()
    with PhyreWorker() as w:
        cache = action_cache(w)[: bench.candidates]
        for s in tqdm(todo, desc=f"dev bench {i}/{n}", disable=not progress):
            task = bench.tasks[s]
            handle, _, _ = w.init([task])
            scene = w.candidates(handle, 0, cache)
            p = plan.predicted_scores(nff, classifier, scene, task, batch, cfg.analytic, cfg.touch_window,
                                      cfg.touch_tolerance_px, overlap=True, jitter_px=jitter_px,
                                      jitter_seed=jitter_seed)
            if not np.array_equal(p["index"], bench.task(s)[0]):
                raise ValueError(f"task {task}: the valid candidates differ from the benchmark's; it was built with "
                                 "another phyre or action cache")
            with atomic_path(rec.path(task), suffix=".npz") as tmp:
                np.savez_compressed(tmp, **p)


def read_run(bench: Bench, out_dir: str | Path | list) -> list[dict[str, np.ndarray]]:
    """Every task's scores of a finished run; a list of run directories is their ``ensemble``."""
    if isinstance(out_dir, (list, tuple)):
        return ensemble([read_run(bench, d) for d in out_dir])
    rec = records(out_dir)
    rec.require(bench.tasks)
    return [read_npz(rec.path(t), ("index", "gap", "finite", "score_analytic", "overlap_px")) for t in bench.tasks]


def ensemble(members: list[list[dict[str, np.ndarray]]]) -> list[dict[str, np.ndarray]]:
    """The runs of M models as one run whose analytic score is the members' vote (``goal.ensemble_priority``
    with the planner's touching rule); its ``gap`` (for the spread and the reports) is the mean of the
    members' gaps capped at ``plan.GAP_CAP_PX``, ``finite`` where any member is, ``overlap_px`` the largest."""
    from .goal import ensemble_priority

    cfg = plan.PlanConfig()
    out = []
    for parts in zip(*members):
        if any(not np.array_equal(p["index"], parts[0]["index"]) for p in parts):
            raise ValueError("the ensemble's runs scored different candidates (another benchmark or phyre?)")
        gaps = np.stack([np.where(p["finite"][:, None], p["gap"], np.inf) for p in parts])  # [M, V, T]
        out.append({"index": parts[0]["index"], "finite": np.any([p["finite"] for p in parts], 0),
                    "gap": np.minimum(gaps, plan.GAP_CAP_PX).mean(0),
                    "score_analytic": ensemble_priority(gaps, cfg.touch_window, cfg.touch_tolerance_px),
                    "overlap_px": np.max([p["overlap_px"] for p in parts], 0)})
    return out


def run_settings(out_dir: str | Path | list) -> dict:
    """A run's ``run.json``; an ensemble's lists its members'."""
    if isinstance(out_dir, (list, tuple)):
        return {"ensemble": [run_settings(d) for d in out_dir]}
    return json.loads((Path(out_dir) / "run.json").read_text())


def planned_order(p: dict[str, np.ndarray], scorer: str, spread: float) -> np.ndarray:
    return plan.spread_order(p[f"score_{scorer}"], plan.outcome_summary(p["gap"]), spread)


def task_auccess(status: np.ndarray, order: np.ndarray) -> float:
    """A task's own AUCCESS when its candidates are submitted in ``order`` (the mean over tasks is AUCCESS)."""
    return 100 * logged(["t"], [attempts_in_order(status[order])]).get_auccess()


def first_solving(status: np.ndarray, order: np.ndarray) -> int | None:
    """The attempt (1-based) at which ``order`` first solves, None if not within the protocol's 100 attempts."""
    log = attempts_in_order(status[order])
    return len(log) if log and is_solved(log[-1]) else None


def per_task(bench: Bench, runs: list[dict], scorer: str = "analytic", spread: float = 1.0) -> np.ndarray:
    """``[S]`` each task's AUCCESS under the planned order of a scored run."""
    return np.array([task_auccess(bench.task(s)[1], planned_order(p, scorer, spread)) for s, p in enumerate(runs)])


def report(bench: Bench, runs: list[dict], scorer: str = "analytic", spread: float = 1.0) -> dict:
    """AUCCESS of the planned order, ROC AUC of the score (every candidate of every task pooled, per
    template, and each task's own, averaged over the tasks with both outcomes), median first solving
    attempt, the rate of predicted goal contact among real failures and real solutions, and the predicted
    overlap."""
    from .api import roc_auc

    orders = [planned_order(p, scorer, spread) for p in runs]
    auc = np.array([task_auccess(bench.task(s)[1], o) for s, o in enumerate(orders)])
    tol, win = plan.PlanConfig.touch_tolerance_px, plan.PlanConfig.touch_window
    templates: dict[str, dict] = {}
    firsts, task_auc = [], []
    for s, (task, p) in enumerate(zip(bench.tasks, runs)):
        status = bench.task(s)[1]
        t = templates.setdefault(template_of(task), {"score": [], "y": [], "reached": [], "auccess": [], "top": []})
        t["score"].append(np.where(np.isfinite(p[f"score_{scorer}"]), p[f"score_{scorer}"], -1e9))
        t["top"].append(t["score"][-1] == t["score"][-1].max())
        if (status > 0).any() and (status <= 0).any():
            task_auc.append(roc_auc(t["score"][-1], (status > 0).astype(int)))
        t["y"].append(status > 0)
        t["reached"].append(goal_reached(p["gap"], win, tol))
        t["auccess"].append(auc[s])
        firsts.append(first_solving(status, orders[s]))
    rows = {}
    for name, t in templates.items():
        y, r, top = np.concatenate(t["y"]), np.concatenate(t["reached"]), np.concatenate(t["top"])
        rows[name] = {"auccess": float(np.mean(t["auccess"])),
                      "top_tied_median": float(np.median([k.sum() for k in t["top"]])),
                      "solving_among_top": float(y[top].mean()), "solving": float(y.mean()),
                      "roc_auc": roc_auc(np.concatenate(t["score"]), y.astype(int)),
                      "reached_if_solved": float(r[y].mean()) if y.any() else float("nan"),
                      "reached_if_failed": float(r[~y].mean()) if (~y).any() else float("nan")}
    solved = [f for f in firsts if f is not None]
    pooled = [np.concatenate([np.concatenate(t[k]) for t in templates.values()]) for k in ("score", "y")]
    out = {"tasks": len(bench.tasks), "auccess": float(auc.mean()),
           "roc_auc": roc_auc(pooled[0], pooled[1].astype(int)),
           "roc_auc_task_mean": float(np.mean(task_auc)) if task_auc else float("nan"),
           "roc_auc_tasks": len(task_auc),
           "auccess_se": float(auc.std(ddof=1) / np.sqrt(len(auc))) if len(auc) > 1 else float("nan"),
           "solved_at_100": 100 * len(solved) / len(firsts),
           "first_solving_median": float(np.median(solved)) if solved else float("nan"), "templates": rows}
    depth = np.concatenate([p["overlap_px"] for p in runs])
    out["overlap_px_median"], out["overlap_px_p95"] = float(np.median(depth)), float(np.percentile(depth, 95))
    out["per_task_auccess"] = auc.tolist()
    return out


def with_overrides(nff, overrides: list[str]):
    """``nff`` with ``model.KEY=VALUE`` changes to its model config (the strict override path: an unknown key
    or a wrong type fails by name), e.g. ``model.project_contacts=true``. ``model.gravity`` (in the config the
    learned gravity's initial value) replaces the learned gravity, and so do ``model.impulse_restitution`` and
    ``model.impulse_friction`` the learned contact constants of a model trained with ``learn_impulse``."""
    from ...config import apply_overrides

    bad = [o for o in overrides if not o.startswith("model.")]
    if bad:
        raise ValueError(f"--set {bad}: only the NFF's model config can change at test time (model.KEY=VALUE)")
    keys = [o[len("model."):] for o in overrides]
    trained = nff.force.cfg
    cfg = apply_overrides(trained, keys, where="model")
    if cfg.learn_impulse != trained.learn_impulse:
        raise ValueError(f"--set model.learn_impulse={cfg.learn_impulse}: whether the contact constants are learned "
                         f"is how the checkpoint was trained ({trained.learn_impulse}); it cannot change at test time")
    nff.force.cfg = cfg
    nff.force.reseed({k.split("=")[0] for k in keys})
    return nff


def compare(bench: Bench, named: list[tuple[str, str | list]], scorer: str | dict[str, str] = "analytic") -> dict:
    """``report`` of each scored directory ``(name, dir)`` (a list of directories: their ``ensemble``) ranked
    by ``scorer`` (one for all, or ``{name: scorer}``, analytic for a run it does not name), and each after the
    first as a paired difference from the first."""
    if len({n for n, _ in named}) != len(named):
        raise ValueError(f"runs to compare need distinct names, got {[n for n, _ in named]}")
    unknown = sorted(set(scorer) - {n for n, _ in named}) if isinstance(scorer, dict) else []
    if unknown:
        raise ValueError(f"scorer given for runs {unknown} that are not compared; runs: {[n for n, _ in named]}")
    by_run = {n: scorer.get(n, "analytic") if isinstance(scorer, dict) else scorer for n, _ in named}
    bad = {n: v for n, v in by_run.items() if v not in SCORERS}
    if bad:
        raise ValueError(f"unknown scorer for runs {bad}; scorers: {SCORERS}")
    runs = [read_run(bench, d) for _, d in named]
    for (name, _), r in zip(named, runs):
        if by_run[name] == "hybrid" and r and "score_classifier" in r[0]:
            for p in r:
                p["score_hybrid"] = reached_then_classifier(p["score_analytic"], p["score_classifier"])
        if r and f"score_{by_run[name]}" not in r[0]:
            raise ValueError(f"run {name}: no {by_run[name]} scores (score it with --classifier, not as an "
                             "ensemble), or report it with --scorer analytic")
    one = set(by_run.values())
    res = {"bench": {"tasks": len(bench.tasks), "candidates": bench.candidates, "setup": bench.setup,
                     "fold": bench.fold, "scorer": one.pop() if len(one) == 1 else "per run"}, "runs": {}}
    for k, ((name, d), r) in enumerate(zip(named, runs)):
        res["runs"][name] = {**report(bench, r, by_run[name]), "scorer": by_run[name],
                             "dir": "+".join(map(str, d)) if isinstance(d, list) else str(d),
                             "settings": run_settings(d)}
        if k:
            first = res["runs"][named[0][0]]["per_task_auccess"]
            res["runs"][name]["paired_vs_first"] = paired(res["runs"][name]["per_task_auccess"], first)
    return res


def ties_table(res: dict) -> str:
    """Markdown rows, per run and template, of how the planned order starts: the median number of a task's
    candidates that tie at its best score (the spread and the candidates' order decide among them), the
    share of those that really solve, and the share of all candidates that do."""
    lines = ["| run | template | candidates tied at the best score, median per task | really solving among them "
             "(%) | really solving among all (%) |", "| --- | --- | --- | --- | --- |"]
    for d, r in res["runs"].items():
        for t, row in r["templates"].items():
            lines.append(f"| {d} | {t} | {row['top_tied_median']:.0f} | {100 * row['solving_among_top']:.1f} | "
                         f"{100 * row['solving']:.1f} |")
    return "\n".join(lines)


def paired_table(res: dict, pairs: list[tuple[str, str]]) -> str:
    """Markdown rows of the paired differences ``a - b`` of the ``compare`` runs named in ``pairs``."""
    lines = ["| difference | paired ± SE | tasks ahead / behind |", "| --- | --- | --- |"]
    for a, b in pairs:
        missing = [n for n in (a, b) if n not in res["runs"]]
        if missing:
            raise KeyError(f"no run named {missing[0]!r}; runs: {sorted(res['runs'])}")
        d = paired(res["runs"][a]["per_task_auccess"], res["runs"][b]["per_task_auccess"])
        lines.append(f"| {a} − {b} | {d['mean']:+.2f} ± {d['se']:.2f} | {d['ahead']} / {d['behind']} |")
    return "\n".join(lines)


def format_report(res: dict) -> str:
    """The comparison as Markdown tables."""
    b = res["bench"]
    scorer = b.get("scorer", "analytic")
    per_run = scorer == "per run"
    ranked = "each run ranked by the scorer the table names" if per_run else f"ranked by the {scorer} scorer"
    lines = [f"{b['tasks']} tasks of {b['setup']} fold {b['fold']}, the first {b['candidates']} cache actions each, "
             f"{ranked}", "", "| run |" + (" scorer |" if per_run else "") + " AUCCESS ± SE | paired vs first ± SE "
             "(ahead / behind) | solved ≤ 100 (%) | first solving attempt, median | overlap px, median / p95 |",
             "| --- " * (6 + per_run) + "|"]
    for d, r in res["runs"].items():
        p = r.get("paired_vs_first")
        pv = f"{p['mean']:+.2f} ± {p['se']:.2f} ({p['ahead']} / {p['behind']})" if p else "—"
        ov = f"{r['overlap_px_median']:.1f} / {r['overlap_px_p95']:.1f}" if "overlap_px_median" in r else "—"
        lines.append(f"| {d} |" + (f" {r['scorer']} |" if per_run else "")
                     + f" {r['auccess']:.2f} ± {r['auccess_se']:.2f} | {pv} | {r['solved_at_100']:.0f} | "
                     f"{r['first_solving_median']:.0f} | {ov} |")
    lines += ["", "| run | template | AUCCESS | ROC AUC | predicted goal reached: real solved / real failed |",
              "| --- | --- | --- | --- | --- |"]
    for d, r in res["runs"].items():
        for t, row in r["templates"].items():
            lines.append(f"| {d} | {t} | {row['auccess']:.1f} | {row['roc_auc']:.3f} | "
                         f"{row['reached_if_solved']:.2f} / {row['reached_if_failed']:.2f} |")
    return "\n".join(lines)


def probe_parser(doc: str, section: str):
    """The command line shared by the studies that probe models on the first solving candidates of benchmark
    tasks (``scripts/studies/phyre_*_probe.py``, ``phyre_pair_forces.py``): ``--run NAME=CKPT`` (repeatable),
    ``--set NAME=model.KEY=VALUE`` (test-time changes of one run), ``--tasks-per-template``, ``--bench``,
    ``--section`` (default ``section``) and ``--results``."""
    import argparse

    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", required=True, metavar="NAME=CKPT", help="a model (repeatable)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=model.KEY=VALUE",
                    help="a test-time change to run NAME's model config (repeatable), e.g. "
                         "'dense + impulses=model.contact_solver=impulse'")
    ap.add_argument("--tasks-per-template", type=int, default=4, help="solved tasks per template (default 4)")
    ap.add_argument("--bench", default=None, help="the benchmark file (default: the benchmark of record)")
    ap.add_argument("--section", default=section, help="the <!-- NAME:begin/end --> block to rewrite")
    ap.add_argument("--results", default=str(REPO_DATA.parents[1] / "docs" / "RESULTS.md"), help='"" = print only')
    return ap


def probe_models(run_specs: list[str], set_specs: list[str]) -> tuple[list[tuple[str, str]], dict]:
    """``probe_parser``'s ``--run`` and ``--set`` as ``[(name, ckpt), ...]`` and ``{name: model}`` (each loaded in
    eval mode with its run's test-time changes); a ``--set`` naming no run fails with the names."""
    from ...core.checkpoint import load_model
    from ...report import named_runs

    runs = named_runs(run_specs)
    changes: dict[str, list[str]] = {name: [] for name, _ in runs}
    for item in set_specs:
        name, _, change = item.partition("=")
        if name not in changes or not change:
            raise SystemExit(f"--set {item!r}: expected NAME=model.KEY=VALUE with NAME one of {sorted(changes)}")
        changes[name].append(change)
    return runs, {name: with_overrides(load_model(ckpt, domain="phyre"), changes[name]).eval() for name, ckpt in runs}


def probe_cases(bench_path: str | Path | None, tasks_per_template: int, desc: str, **shard_options):
    """Yields ``(task, shard)`` for the first solving candidate of the first ``tasks_per_template`` tasks of each
    template of a benchmark (default: the benchmark of record), ``shard`` being the real simulator's rollout
    of it (``api.action_shard(..., **shard_options)``), with a progress bar named ``desc``."""
    from tqdm import tqdm

    from .api import action_shard
    from .bridge import PhyreWorker
    from .dataset import action_cache

    bench = load(bench_path or DEFAULT)
    with PhyreWorker() as w:
        for task, action in tqdm(bench.first_solutions(action_cache(w), tasks_per_template), desc=desc):
            yield task, action_shard(w, task, action, **shard_options)


def probe_publish(script: str, section: str, results: str, runs: list[tuple[str, str]], rows: dict[str, list],
                  summarize, intro: str, columns: list[str], cells) -> dict:
    """Summarizes a probe's ``rows`` (``{run: [{"task": ..., ...}, ...]}``) per run, over every case and per
    template, with ``summarize(rows) -> dict``; keeps the JSON under out/results/<section>.json; and rewrites
    block ``section`` of ``results`` ("": print only) with a table of ``columns`` after ``run`` and
    ``template``, one row per run and template from ``cells(summary) -> [str]``, under a line naming the
    command (``script`` with this process's arguments) and ``intro``. Returns the JSON's content."""
    import datetime
    import shlex
    import sys

    from ...core.checkpoint import fingerprint
    from ...io import write_json
    from ...report import machine, publish

    res = {"cases": [r["task"] for r in rows[runs[0][0]]], "runs": {}}
    for name, ckpt in runs:
        templates = sorted({template_of(r["task"]) for r in rows[name]})
        res["runs"][name] = {"nff": fingerprint(ckpt), "all": summarize(rows[name]),
                             "per_template": {t: summarize([r for r in rows[name] if template_of(r["task"]) == t])
                                              for t in templates}}
    write_json(REPO_DATA.parents[1] / "out" / "results" / f"{section}.json", res)
    cmd = f"python {script} " + " ".join(shlex.quote(x) for x in sys.argv[1:])
    lines = [f"Produced {datetime.date.today()} on {machine()} by `{cmd}`: {intro}", "",
             "| " + " | ".join(["run", "template", *columns]) + " |", "|" + " --- |" * (len(columns) + 2)]
    for name, _ in runs:
        r = res["runs"][name]
        for template, summary in [("all", r["all"]), *r["per_template"].items()]:
            lines.append("| " + " | ".join([name, template, *cells(summary)]) + " |")
    publish(results, section, lines)
    return res

