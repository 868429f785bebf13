"""What limits PHYRE planning: every candidate's real outcome beside its NFF-predicted scores.

    .venv/bin/python scripts/studies/phyre_rank_study.py --out runs/phyre_rank_study --nff models/phyre/nff.pt \
        --classifier models/phyre/classifier.pt --candidates 1000 --tasks-per-template 10 [--shard 0/2]
    .venv/bin/python scripts/studies/phyre_rank_study.py --out runs/phyre_rank_study --report [--plan runs/phyre_plan_v05c]
    .venv/bin/python scripts/studies/phyre_rank_study.py --out runs/study_a runs/study_b --report   # studied in chunks

The first form scores a fold's test tasks the way ``nff phyre plan`` does (same tasks, candidates and
rollouts) and also simulates *every* valid candidate in the real simulator, keeping per task (one ``.npz``,
written atomically, so the run resumes and shards) the candidates' actions, real statuses, the goal
objects' predicted gap ``[V, T]`` and each scorer's score. The second form computes, offline and exactly
as the Evaluator counts them, the AUCCESS of any ranking of those candidates: the plan's own rankings
(checked against a finished ``--plan`` of the same tasks and candidates, to the digit), variants of the
analytic rule, combinations of the two scorers, and the ceiling — an oracle that puts a solving candidate
first where the task has one among its candidates — and the main orders again when only the first K
candidates are ranked. ``--skip-per-template S`` studies the test tasks after the first S of each
template (tasks a rule was not chosen on).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from nff_vision.domains.phyre import plan
from nff_vision.domains.phyre.api import roc_auc
from nff_vision.domains.phyre.goal import ANALYTIC_ORDERS, TOLERANCE_PX, WINDOW, goal_priority, goal_score
from nff_vision.io import atomic_path, write_json
from nff_vision.planning.protocol import attempts_in_order, auccess_of, is_solved
from nff_vision.planning.rankers import percentile
from nff_vision.planning.records import parse_shard


def collect(args) -> None:
    from tqdm import tqdm

    from nff_vision.core.checkpoint import fingerprint, load_model
    from nff_vision.domains.phyre.bridge import PhyreWorker
    from nff_vision.domains.phyre.dataset import action_cache

    cfg = plan.PlanConfig(setup=args.setup, fold=args.fold, candidates=args.candidates,
                          tasks_per_template=args.skip_per_template + args.tasks_per_template)
    nff, clf = load_model(args.nff), load_model(args.classifier)
    out = Path(args.out)
    i, n = parse_shard(args.shard)
    meta = {"config": {**vars(cfg), "skip_per_template": args.skip_per_template},
            "models": {"nff": fingerprint(args.nff), "classifier": fingerprint(args.classifier)}}
    if (out / "study.json").exists():
        old = json.loads((out / "study.json").read_text())
        if old != meta:
            raise SystemExit(f"{out} holds a study of other models or another config ({old}); use another --out")
    else:
        write_json(out / "study.json", meta)
    with PhyreWorker() as w:
        tasks = plan.test_tasks(w.get_fold(cfg.setup, cfg.fold), cfg)
        if args.skip_per_template:  # tasks no ranking rule was chosen on: the next ones of each template
            first = set(plan.test_tasks(w.get_fold(cfg.setup, cfg.fold),
                                        dataclasses.replace(cfg, tasks_per_template=args.skip_per_template)))
            tasks = [t for t in tasks if t not in first]
        cache = action_cache(w)
        todo = [t for t in tasks[i::n] if not (out / f"{t.replace(':', '-')}.npz").exists()]
        for task in tqdm(todo, desc=f"study {i}/{n}"):
            handle, _, _ = w.init([task])
            scene = w.candidates(handle, 0, cache[: cfg.candidates])
            p = plan.predicted_scores(nff, clf, scene, task, cfg.batch, cfg.analytic, cfg.touch_window,
                                      cfg.touch_tolerance_px)
            acts = scene.actions[p["index"]]
            status = np.concatenate([w.simulate(handle, 0, acts[lo:lo + 500], need_images=False).statuses
                                     for lo in range(0, len(acts), 500)]) if len(acts) else np.zeros(0, int)
            with atomic_path(out / f"{task.replace(':', '-')}.npz") as tmp:
                with open(tmp, "wb") as f:
                    np.savez_compressed(f, actions=acts, status=status, **p)


# pairs of orders whose difference the report gives task by task: (new, reference)
PAIRED = (("touching, tolerance 6 px, window 6, spread 1.0", "touching, tolerance 2.5 px, window 4, spread 1.0"),
          ("classifier, spread 1.0", "touching, spread 1.0"),
          ("touching, spread 1.0", "analytic, touching (goal_priority)"))


def paired_difference(tasks: list[str], new: list[list[int]], ref: list[list[int]]) -> str:
    """AUCCESS of ``new`` minus ``ref`` with its standard error over tasks (AUCCESS is the mean of the
    tasks' own AUCCESS), and on how many tasks each is ahead."""
    d = np.array([auccess_of([t], [a])[0] - auccess_of([t], [b])[0] for t, a, b in zip(tasks, new, ref)])
    se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
    return f"{d.mean():+.2f} ± {se:.2f} (ahead on {(d > 0).sum()} tasks, behind on {(d < 0).sum()})"


def neighbour_mean(actions: np.ndarray, score: np.ndarray, k: int) -> np.ndarray:
    """Each candidate's score averaged with its k nearest candidates in action space (x, y, r)."""
    s = np.where(np.isfinite(score), score, np.nanmin(np.where(np.isfinite(score), score, np.nan)) - 1)
    d = ((actions[:, None] - actions[None]) ** 2).sum(-1)
    nn = np.argsort(d, 1)[:, : k + 1]
    return s[nn].mean(1)


SPREADS = (0.5, 1.0, 2.0)  # radii of plan.spread_order studied


def rankings(d: dict, seed: int, task: str, variants: bool = True, spreads: tuple[float, ...] = SPREADS,
             rule: dict | None = None) -> dict[str, np.ndarray]:
    """Every ranking studied (only the ``MAIN`` ones without ``variants``), as orders of the task's valid
    candidates. "analytic (as planned)" ranks by the study's analytic scores, or by ``rule`` (a plan's
    ``analytic``, ``touch_window`` and ``touch_tolerance_px``) applied to the predicted gaps."""
    a, c, gap = d["score_analytic"], d["score_classifier"], d["gap"]
    bad = ~d["finite"]
    if rule is not None:
        a = np.where(bad, -np.inf, ANALYTIC_ORDERS[rule["analytic"]](gap, rule["touch_window"],
                                                                     rule["touch_tolerance_px"]))
    margin, prio = goal_score(gap), np.where(bad, -np.inf, goal_priority(gap))
    out = {"random": plan.random_order(seed, task, len(d["status"])), "analytic (as planned)": plan.best_first(a),
           "classifier": plan.best_first(c),
           "oracle": plan.best_first(np.array([is_solved(s) for s in d["status"]], float)),
           "analytic, margin (the rule before 2026-12-17)": plan.best_first(np.where(bad, -np.inf, margin)),
           "analytic, touching (goal_priority)": plan.best_first(prio)}
    if not variants:
        return out
    for w in (1, 2, 3, 5, 8):
        s = goal_score(gap, w)
        s[bad] = -np.inf
        out[f"analytic, window {w}"] = plan.best_first(s)
    touch = (gap <= TOLERANCE_PX).sum(1).astype(float)
    clipped = np.minimum(margin, 0.0)  # every overlapping candidate alike
    reached = (margin >= -TOLERANCE_PX).astype(float)
    for name, s in {"analytic, overlap not rewarded, then frames touching": clipped + touch / 100,
                    "frames touching, then analytic margin": touch + np.clip(clipped, -99, 0) / 100,
                    "analytic reached, then classifier": reached + c / 2}.items():
        out[name] = plan.best_first(np.where(bad, -np.inf, s))
    for wt in (0.25, 0.5, 0.75):
        out[f"rank mix of classifier and touching, classifier weight {wt}"] = plan.best_first(
            wt * percentile(c) + (1 - wt) * percentile(prio))
    summary = plan.outcome_summary(gap)
    for r in spreads:
        out[f"analytic (as planned), spread {r}"] = plan.spread_order(a, summary, r)
        out[f"touching, spread {r}"] = plan.spread_order(prio, summary, r)
        out[f"classifier, spread {r}"] = plan.spread_order(c, summary, r)
    for tol in (1.0, TOLERANCE_PX, 4.0, 6.0, 8.0):  # the touching rule's own parameters, spread as planned
        for w in (WINDOW, 6):
            p = np.where(bad, -np.inf, goal_priority(gap, w, tol))
            out[f"touching, tolerance {tol:g} px, window {w}, spread 1.0"] = plan.spread_order(p, summary, 1.0)
    for k in (4, 8, 16):
        out[f"touching, mean of {k} neighbours"] = plan.best_first(neighbour_mean(d["actions"], prio, k))
        out[f"classifier, mean of {k} neighbours"] = plan.best_first(neighbour_mean(d["actions"], c, k))
    return out


MAIN = ("oracle", "random", "analytic, margin (the rule before 2026-12-17)", "analytic, touching (goal_priority)",
        "classifier")


def first_candidates(d: dict, k: int) -> dict:
    """The study of a task as if only the first ``k`` cache actions had been candidates."""
    keep = d["index"] < k
    return {name: (v[keep] if np.ndim(v) and len(v) == len(keep) else v) for name, v in d.items()}


# the orders the candidates table adds to MAIN: what ``nff phyre plan`` submits with its defaults
PLANNED = (f"touching as the planner's default, spread {plan.PlanConfig.spread}",
           f"classifier, spread {plan.PlanConfig.spread}")


def planned_orders(d: dict) -> dict[str, np.ndarray]:
    """The two orders ``nff phyre plan`` submits with its defaults (``PlanConfig``), from a study's gaps."""
    cfg = plan.PlanConfig()
    bad = ~d["finite"]
    a = np.where(bad, -np.inf, ANALYTIC_ORDERS[cfg.analytic](d["gap"], cfg.touch_window, cfg.touch_tolerance_px))
    summary = plan.outcome_summary(d["gap"])
    return dict(zip(PLANNED, (plan.spread_order(a, summary, cfg.spread),
                              plan.spread_order(d["score_classifier"], summary, cfg.spread))))


def candidates_table(tasks: list[str], data: list[dict], total: int) -> None:
    """AUCCESS of the main orders and the planned ones when only the first K of the candidates are ranked,
    K up to all of them; then the planned order's gain from 1,000 to all candidates, task by task."""
    ks = [k for k in (125, 250, 500, 1000, 2000, 3000, 5000, 10_000) if k < total] + [total]
    names = MAIN + PLANNED
    print("\ncandidates K | " + " | ".join(names))
    at: dict[int, list[list[int]]] = {}
    for k in ks:
        logs: dict[str, list[list[int]]] = {name: [] for name in names}
        for task, d in zip(tasks, data):
            sub = first_candidates(d, k)
            orders = {**rankings(sub, 0, task, variants=False), **planned_orders(sub)}
            for name in names:
                logs[name].append(attempts_in_order(sub["status"][orders[name]].tolist()))
        at[k] = logs[PLANNED[0]]
        print(f"{k} | " + " | ".join(f"{auccess_of(tasks, logs[name])[0]:.2f}" for name in names))
    if total > 1000 and 1000 in at:
        print(f"{PLANNED[0]}, {total} minus 1000 candidates: {paired_difference(tasks, at[total], at[1000])}")


def template_table(tasks: list[str], data: list[dict]) -> None:
    """Per template: how many tasks have a solving candidate, and how well each scorer separates them."""
    print("\ntemplate | tasks | with a solving candidate | solving share (median %) | ROC AUC analytic | "
          "ROC AUC classifier | rank of the first solving candidate, analytic | classifier")
    for tmpl in sorted({t.split(":")[0] for t in tasks}):
        rows = [d for t, d in zip(tasks, data) if t.startswith(tmpl)]
        both = [d for d in rows if 0 < (d["status"] > 0).sum() < len(d["status"])]
        auc = {k: np.mean([roc_auc(d[f"score_{k}"], d["status"] > 0) for d in both]) if both else float("nan")
               for k in ("analytic", "classifier")}
        first = {k: [int(np.flatnonzero((d["status"] > 0)[plan.best_first(d[f"score_{k}"])])[0]) + 1 for d in both]
                 for k in ("analytic", "classifier")}
        share = np.median([100 * (d["status"] > 0).mean() for d in both]) if both else 0.0
        print(f"{tmpl} | {len(rows)} | {len(both)} | {share:.2f} | {auc['analytic']:.2f} | {auc['classifier']:.2f} | "
              f"{np.median(first['analytic']) if both else float('nan'):.0f} | "
              f"{np.median(first['classifier']) if both else float('nan'):.0f}")


def study_files(outs: list[str]) -> tuple[dict, list[Path]]:
    """The task files of one or more studies of the same models and candidates (e.g. a fold's test tasks
    studied in chunks), sorted by task; fails on a mismatch or a task studied twice."""
    metas = {o: json.loads((Path(o) / "study.json").read_text()) for o in outs}
    for m in metas.values():  # e.g. studies made before the touching rule was configurable: 2.5 px, 4 frames
        m["config"] = plan.made_with(m["config"])
    first = metas[outs[0]]
    for o, m in metas.items():
        if m["models"] != first["models"]:
            raise SystemExit(f"{o} studies other models than {outs[0]}: {m['models']} vs {first['models']}")
        for key in ("setup", "fold", "candidates", "analytic", "batch", "seed", "touch_tolerance_px", "touch_window"):
            if m["config"].get(key) != first["config"].get(key):
                raise SystemExit(f"{o} has {key}={m['config'].get(key)}, {outs[0]} has {first['config'].get(key)}")
    files = sorted((f for o in outs for f in Path(o).glob("*.npz")), key=lambda f: f.stem)
    stems = [f.stem for f in files]
    if len(set(stems)) != len(stems):
        twice = sorted({s for s in stems if stems.count(s) > 1})
        raise SystemExit(f"tasks studied in more than one of {outs}: {twice[:5]}")
    return first, files


def report(args) -> None:
    meta, files = study_files(args.out)
    tasks = [f.stem.replace("-", ":") for f in files]
    logs: dict[str, list[list[int]]] = {}
    solvable, frac, data = [], [], []
    merged = plan.merge(args.plan) if args.plan else None
    spread = merged["config"].get("spread", 0.0) if merged else 0.0
    # the plan's analytic rule (plans before 2026-12-17 ranked by the margin, before 2026-12-18 at 2.5 px, 4)
    rule = plan.made_with(merged["config"]) if merged else None
    spreads = tuple(sorted(set(SPREADS) | ({spread} if spread else set())))
    for task, f in zip(tasks, files):
        try:
            d = dict(np.load(f))
        except (OSError, ValueError) as e:
            raise SystemExit(f"study file {f} is corrupt ({type(e).__name__}: {e}); delete it and rerun the "
                             "study to redo that task") from None
        data.append(d)
        solved = np.array([is_solved(s) for s in d["status"]])
        solvable.append(bool(solved.any()))
        frac.append(float(solved.mean()) if len(solved) else 0.0)
        for name, order in rankings(d, 0, task, spreads=spreads, rule=rule).items():
            logs.setdefault(name, []).append(attempts_in_order(d["status"][order].tolist()))
    print(f"{len(tasks)} tasks ({meta['config']['candidates']} candidates each); {sum(solvable)} have a solving "
          f"candidate; solving share of valid candidates: mean {np.mean(frac):.4f}, median {np.median(frac):.4f}")
    res = {}
    for name, lg in logs.items():
        res[name] = auccess_of(tasks, lg)
        print(f"{name:45s} AUCCESS {res[name][0]:6.2f}  solved@1 {res[name][1]:5.1f}%  solved@100 {res[name][2]:5.1f}%")
    print("\npaired over tasks (± one standard error):")
    for a, b in PAIRED:
        if a in logs and b in logs:
            print(f"{a} minus {b}: {paired_difference(tasks, logs[a], logs[b])}")
    template_table(tasks, data)
    candidates_table(tasks, data, meta["config"]["candidates"])
    if merged:
        if merged["tasks"] != len(tasks):
            raise SystemExit(f"{args.plan} has {merged['tasks']} tasks, the study {len(tasks)}")
        order, clf = ((f"analytic (as planned), spread {spread}", f"classifier, spread {spread}") if spread
                      else ("analytic (as planned)", "classifier"))
        for name, mine in (("random", "random"), ("analytic", order), ("classifier", clf)):
            print(f"check {name}: plan {merged[name]['auccess']:.2f}, study {res[mine][0]:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"tasks": tasks, "solvable": solvable, "solving_share": frac,
                                               "auccess": {k: v[0] for k, v in res.items()}}, indent=1))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, nargs="+",
                   help="the study's folder; with --report, several folders of one study are reported together")
    p.add_argument("--report", action="store_true", help="compute the rankings' AUCCESS from the study files")
    p.add_argument("--plan", help="with --report: a finished plan of the same tasks and candidates, to check against")
    p.add_argument("--json")
    p.add_argument("--nff", default="models/phyre/nff.pt")
    p.add_argument("--classifier", default="models/phyre/classifier.pt")
    p.add_argument("--setup", default="ball_cross_template")
    p.add_argument("--fold", type=int, default=1)
    p.add_argument("--candidates", type=int, default=1000)
    p.add_argument("--tasks-per-template", type=int, default=10)
    p.add_argument("--skip-per-template", type=int, default=0,
                   help="leave out the first S test tasks of each template (e.g. those a rule was chosen on)")
    p.add_argument("--shard", default="0/1")
    args = p.parse_args()
    from nff_vision.runtime import configure

    configure()
    if not args.report:
        if len(args.out) != 1:
            p.error("collecting a study takes one --out folder")
        args.out = args.out[0]
    report(args) if args.report else collect(args)


if __name__ == "__main__":
    main()
