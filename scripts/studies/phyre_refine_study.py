"""Does refining the NFF on a test task's own failed attempts rank that task's candidates better?

    .venv/bin/python scripts/studies/phyre_refine_study.py --study runs/g/rank10 --out runs/g/refine10 \
        --refinements 3 [--steps 20 --lr 3e-4] [--shard 0/2]
    .venv/bin/python scripts/studies/phyre_refine_study.py --study runs/g/rank10 --out runs/g/refine10 --report
    .venv/bin/python scripts/studies/phyre_refine_study.py --prediction data/generated/phyre/fold1_test_a10 [--steps 20 --lr 3e-4]

A rank study (``scripts/studies/phyre_rank_study.py``) holds, per task, every valid candidate's real status and
the shipped NFF's predicted goal gaps. This script replays the plan's analytic order (touching, spread)
on it, and after each of the first ``--refinements`` failed attempts it asks the real simulator for that
attempt's rollout, fine-tunes a copy of the NFF on the task's failed rollouts so far (``refine.refine``)
and re-ranks the candidates not yet tried from the refined model's rollouts; earlier attempts count as
spread picks (``--combine ensemble``: by the mean rank under the base and every refined model so far, so
that one fine-tune's noise counts less). The order after r refinements is exactly what a planner refining
at most r times submits, so one run gives AUCCESS for every r up to ``--refinements`` (r = 0 repeats the
study's own order).
One JSON per task, written atomically: the run resumes and shards.

``--prediction DATA`` asks the simpler question first, on a dataset of test tasks (10 real rollouts each):
refined on a task's first failed rollout, does the NFF predict the task's other rollouts better? It prints,
per task and on average, the median centre error at 4 and 16 s and the analytic scorer's accuracy on them,
before and after.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from nff_vision.domains.phyre import plan
from nff_vision.io import write_json
from nff_vision.planning.protocol import MAX_TEST_ATTEMPTS, Evaluator, attempts_in_order, is_solved, logged
from nff_vision.planning.rankers import percentile
from nff_vision.planning.records import parse_shard


def refine_config(args):
    from nff_vision.domains.phyre.refine import RefineConfig

    given = {k: getattr(args, k) for k in ("steps", "lr", "segment") if getattr(args, k) is not None}
    return RefineConfig(**given)


def study_task(worker, nff, cache: np.ndarray, task: str, d: dict, args, rcfg) -> dict:
    """One task's orders after 0..``args.refinements`` refinements, as attempt logs."""
    from nff_vision.planning.rankers import later_order, refined_orders
    from nff_vision.domains.phyre.refine import observed_shard, refine

    status, wall = d["status"], []
    handle, _, _ = worker.init([task])
    scene = worker.candidates(handle, 0, cache[: args.candidates])

    def attempt(c: int):
        if is_solved(status[c]):
            return None
        return observed_shard(worker, handle, task, d["actions"][c], plan.FRAMES)

    ranks, summaries = [percentile(d["score_analytic"])], [plan.outcome_summary(d["gap"])]

    def rescore(observed, r):
        t0 = time.perf_counter()
        p = plan.predicted_scores(refine(nff, observed, rcfg, seed=r), None, scene, task, analytic=args.analytic,
                                  window=args.touch_window, tolerance=args.touch_tolerance_px)
        if not np.array_equal(p["index"], d["index"]):
            raise SystemExit(f"{task}: the candidates' validity differs from the study's; is --candidates right?")
        wall.append(time.perf_counter() - t0)
        if args.combine == "replace":
            return p["score_analytic"], plan.outcome_summary(p["gap"])
        ranks.append(percentile(p["score_analytic"]))  # ensemble: the base and every refined model so far
        summaries.append(plan.outcome_summary(p["gap"]))
        return np.mean(ranks, 0), np.mean(summaries, 0)

    first = later_order(d["score_analytic"], plan.outcome_summary(d["gap"]), [], args.spread)
    orders = list(refined_orders(first, attempt, rescore, args.refinements, args.spread))
    return {"task": task, "attempts": [attempts_in_order(status[o].tolist()) for o in orders], "refine_wall_s": wall}


def collect(args) -> None:
    from tqdm import tqdm

    from nff_vision.core.checkpoint import fingerprint, load_model
    from nff_vision.domains.phyre.bridge import PhyreWorker
    from nff_vision.domains.phyre.dataset import action_cache

    study = json.loads((Path(args.study) / "study.json").read_text())
    args.candidates, args.analytic = study["config"]["candidates"], study["config"]["analytic"]
    rule = plan.made_with(study["config"])  # studies made before the touching rule was configurable: 2.5 px, 4
    args.touch_window, args.touch_tolerance_px = rule["touch_window"], rule["touch_tolerance_px"]
    rcfg = refine_config(args)
    out = Path(args.out)
    meta = {"study": str(args.study), "refine": vars(rcfg), "refinements": args.refinements, "spread": args.spread,
            "nff": args.nff, **({"combine": args.combine} if args.combine != "replace" else {})}
    if (out / "refine.json").exists() and json.loads((out / "refine.json").read_text()) != meta:
        raise SystemExit(f"{out} holds a run with other settings; use another --out")
    write_json(out / "refine.json", meta)
    if fingerprint(args.nff) != study["models"]["nff"]:
        raise SystemExit(f"{args.study} was made with another NFF than {args.nff}")
    nff = load_model(args.nff)
    i, n = parse_shard(args.shard)
    files = sorted(Path(args.study).glob("*.npz"))[i::n]
    with PhyreWorker() as w:
        cache = action_cache(w)
        for f in tqdm([f for f in files if not (out / f"{f.stem}.json").exists()], desc=f"refine {i}/{n}"):
            task = f.stem.replace("-", ":")
            rec = study_task(w, nff, cache, task, dict(np.load(f)), args, rcfg)
            write_json(out / f"{f.stem}.json", rec)


def report(args) -> None:
    recs = [json.loads(p.read_text()) for p in sorted(Path(args.out).glob("*-*.json"))]
    if not recs:
        raise SystemExit(f"{args.out}: no task records")
    R = json.loads((Path(args.out) / "refine.json").read_text())["refinements"]
    walls = [x for r in recs for x in r["refine_wall_s"]]
    print(f"{len(recs)} tasks; {len(walls)} refinements, {np.mean(walls) if walls else 0:.1f} s each "
          "(fine-tune and re-score)")
    def evaluator(rs: list[dict], k: int) -> Evaluator:  # the attempts of at most k refinements
        return logged([r["task"] for r in rs], [r["attempts"][min(k, len(r["attempts"]) - 1)] for r in rs])

    for k in range(R + 1):
        ev = evaluator(recs, k)
        print(f"at most {k} refinements: AUCCESS {100 * ev.get_auccess():.2f}, solved at 1st "
              f"{100 * ev.solved_within(1):.0f} %, within 100 {100 * ev.solved_within(MAX_TEST_ATTEMPTS):.0f} %")
    for t in sorted({r["task"].split(":")[0] for r in recs}):
        rs = [r for r in recs if r["task"].startswith(t + ":")]
        print(f"template {t} ({len(rs)} tasks), AUCCESS for r = 0..{R}: "
              + " / ".join(f"{100 * evaluator(rs, k).get_auccess():.1f}" for k in range(R + 1)))


def prediction(args) -> None:
    import torch

    from nff_vision.core.checkpoint import load_model
    from nff_vision.domains.phyre.api import evaluate_shard, score_shard
    from nff_vision.domains.phyre.dataset import PhyreDataset, Shard
    from nff_vision.domains.phyre.goal import TOLERANCE_PX
    from nff_vision.domains.phyre.refine import refine

    torch.set_num_threads(1)
    nff, clf = load_model(args.nff), load_model(args.classifier)
    ds = PhyreDataset(args.prediction)
    rcfg = refine_config(args)

    def rows(sh: Shard, idx) -> Shard:
        K = len(sh)
        return Shard(sh.path, {k: v[idx] if getattr(v, "ndim", 0) and len(v) == K and not k.startswith("scene_")
                               else v for k, v in sh.arrays.items()}, sh.stride)

    table = []
    for i in range(len(ds)):
        sh = ds.shard(i)
        fails = np.flatnonzero(sh.statuses < 0)
        if not len(fails):
            continue
        others = rows(sh, np.setdiff1d(np.arange(len(sh)), fails[:1]))
        row = []
        for model in (nff, refine(nff, [rows(sh, fails[:1])], rcfg)):
            err = np.nanmedian(evaluate_shard(model, others)["center_err"][:, [4, 16]], 0)
            s = score_shard(model, clf, others)
            row += [*err, ((s["analytic_nff"] >= -TOLERANCE_PX) == s["label"]).mean()]
        table.append(row)
        print(f"{sh.task}: error at 4 / 16 s {row[0]:.1f} / {row[1]:.1f} -> {row[3]:.1f} / {row[4]:.1f} px, "
              f"analytic accuracy {row[2]:.2f} -> {row[5]:.2f}", flush=True)
    m = np.mean(table, 0)
    print(f"mean over {len(table)} tasks: error at 4 / 16 s {m[0]:.1f} / {m[1]:.1f} -> {m[3]:.1f} / {m[4]:.1f} px, "
          f"analytic accuracy {m[2]:.3f} -> {m[5]:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", help="a phyre_rank_study.py --out directory")
    ap.add_argument("--out")
    ap.add_argument("--prediction", help="a dataset of test tasks: only compare predictions before / after")
    ap.add_argument("--classifier", default="models/phyre/classifier.pt", help="(for --prediction's scorer)")
    ap.add_argument("--nff", default="models/phyre/nff.pt", help="the study's NFF")
    ap.add_argument("--refinements", type=int, default=3)
    ap.add_argument("--steps", type=int, default=None, help="fine-tuning steps (default: RefineConfig's)")
    ap.add_argument("--lr", type=float, default=None)
    ap.add_argument("--segment", type=int, default=None)
    ap.add_argument("--spread", type=float, default=1.0)
    ap.add_argument("--combine", default="replace", choices=("replace", "ensemble"),
                    help="re-rank by the refined model alone, or by the mean rank under the base and every "
                         "refined model so far")
    ap.add_argument("--shard", default="0/1")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args()
    if args.prediction:
        return prediction(args)
    if not (args.study and args.out):
        ap.error("--study and --out are needed (or --prediction DATA)")
    report(args) if args.report else collect(args)


if __name__ == "__main__":
    main()
