"""Regenerates the PHYRE planning section of docs/RESULTS.md (Table 4): nothing is typed in by hand.

    .venv/bin/python scripts/results/phyre_plan_results.py --plan runs/phyre_plan --plan-log runs/phyre_plan.0.err runs/phyre_plan.1.err \
        --classifier models/phyre/classifier.pt --classifier-log runs/phyre_classifier.err \
        --card models/phyre/classifier_README.md

Merges the planning records of ``--plan`` (a finished ``nff phyre plan`` run, cross- or within-template)
into AUCCESS per ranking, scores the classifier and the analytic scorer on real and NFF-predicted rollouts
of held-out tasks (the training tasks the classifier's training held out, and ``--test-data``: the fold's
test tasks), keeps the JSON under out/results/<section>/, and rewrites the text between
``<!-- <section>:begin -->`` and ``<!-- <section>:end -->`` of docs/RESULTS.md (``--section``: phyre-plan
for the cross-template fold, phyre-plan-within for the within-template one).
"""
from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.domains.phyre import api, plan
from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.io import atomic_path, write_json
from nff_vision.planning.planners import paired
from nff_vision.report import cached_json, machine, named_runs, peak_rss_gib, replace_section
from nff_vision.runtime import configure

ROOT = Path(__file__).resolve().parents[2]
PAPER = {"ball_cross_template": {"NFF (paper)": 49.22, "RPIN (paper)": 36.58, "DQN (paper)": 30.96,
                                  "random (paper, ≈)": 11.5},
         "ball_within_template": {"RPIN (RPIN paper)": 86.57}}  # the NFF paper reports cross-template only
SETUP_WORDS = {"ball_cross_template": ("Cross-template", "its 5 test templates"),
               "ball_within_template": ("Within-template", "its 25 templates")}
# the two held-out sets the scorers are judged on: tasks held out of training, and the fold's test tasks
SCORER_SETS = {"ball_cross_template": ("within-template", "cross-template"),
               "ball_within_template": ("within-template, held-out training tasks", "within-template, test tasks")}
ANALYTIC_WORDS = {"touching": "reached goals first, by frames touching",
                  "margin": "deepest overlap first"}
ROLLOUT_WORDS = {"true": "real rollouts", "nff": "NFF-predicted rollouts", "both": "real and NFF-predicted rollouts",
                 "unseen": "rollouts predicted by NFFs that never saw their template"}
NAMES = {"random": "random order of the same candidates", "analytic": "NFF rollouts + analytic goal scorer",
         "classifier": "NFF rollouts + rollout classifier",
         "hybrid": "NFF rollouts + hybrid: the analytic scorer's predicted goals first, each group by the classifier"}


def plan_table(res: dict, extra: list[tuple[str, dict]] = ()) -> str:
    """AUCCESS rows of ``res`` (``plan.merge``), then ``extra`` rows (label, one ranking's merged numbers)."""
    setup, fold = res["config"]["setup"], res["config"]["fold"]
    lines = ["| ranking | AUCCESS (ours) | AUCCESS by phyre.Evaluator | solved at 1st attempt (%) | solved within 100 (%) |",
             "| --- | --- | --- | --- | --- |"]
    order = res["config"].get("analytic", "margin")  # plans before 2026-12-17 ranked by the margin
    spread = res["config"].get("spread", 0.0)  # plans before 2026-12-18 did not spread
    for key, label in NAMES.items():
        if key == "analytic":
            rule = plan.made_with(res["config"])  # plans before 2026-12-18: 2.5 px for 4 frames
            touch = (f" ({rule['touch_tolerance_px']:g} px, {rule['touch_window']} frames)"
                     if order == "touching" else "")
            label += f" ({ANALYTIC_WORDS[order]}{touch}{f', spread {spread:g}' if spread else ''})"
        if key in ("classifier", "hybrid") and spread:
            label += f" (spread {spread:g})"
        if key in res:
            r = res[key]
            lines.append(f"| {label} | {r['auccess']:.2f} | {r['auccess_phyre']:.2f} | {r['solved_at_1']:.1f} | "
                         f"{r['solved_at_100']:.1f} |")
    for label, r in extra:
        lines.append(f"| {label} | {r['auccess']:.2f} | {r['auccess_phyre']:.2f} | {r['solved_at_1']:.1f} | "
                     f"{r['solved_at_100']:.1f} |")
    lines.append(f"| paper, {SETUP_WORDS[setup][0].lower()} fold {fold} (all test tasks, 10,000 candidates) | "
                 + "; ".join(f"{k} {v}" for k, v in PAPER[setup].items()) + " | | | |")
    return "\n".join(lines)


def paired_table(res: dict, against: list[tuple[str, dict]] = ()) -> str:
    """Paired differences over the plan's tasks (each task's AUCCESS under two rankings of the same
    candidates), ± their standard error; then this plan's rankings against those of each ``against`` plan
    (label, ``plan.merge`` of other models on the same tasks and candidates)."""
    lines = ["| difference (same tasks and candidates) | paired ± SE | tasks ahead / behind |", "| --- | --- | --- |"]
    pairs = [(a, res, b, res, b) for a, b in (("hybrid", "classifier"), ("hybrid", "analytic"),
                                              ("classifier", "analytic"), ("analytic", "random"),
                                              ("classifier", "random"))]
    for label, other in against:
        pairs += [(a, res, b, other, f"{b} of {label}") for a, b in (("analytic", "analytic"),
                  ("classifier", "classifier"), ("analytic", "classifier"), ("classifier", "analytic"),
                  ("hybrid", "classifier"), ("hybrid", "analytic"))]
    for a, ra, b, rb, name in pairs:
        if a in ra and b in rb:
            d = paired(ra[a]["per_task_auccess"], rb[b]["per_task_auccess"])
            lines.append(f"| {a} − {name} | {d['mean']:+.2f} ± {d['se']:.2f} | {d['ahead']} / {d['behind']} |")
    return "\n".join(lines)


def other_classifiers(specs: list[str], res: dict, worker) -> list[tuple[str, dict]]:
    """``--also CLASSIFIER=PLAN`` runs as extra classifier rows; each must be a plan of the same tasks,
    candidates and seed (so its random and analytic rankings repeat this one's exactly)."""
    rows = []
    for ckpt, plan_dir in named_runs(specs, "--also CLASSIFIER=PLAN"):
        other = plan.merge(plan_dir, worker)
        same = other["config"] == res["config"] and other["tasks"] == res["tasks"]
        if not same or any(other[k]["auccess"] != res[k]["auccess"] for k in ("random", "analytic")):
            raise SystemExit(f"{plan_dir} is not a plan of the same tasks and candidates as the main one "
                             f"(config {other['config']} vs {res['config']})")
        source = read_checkpoint(ckpt)["meta"]["experiment"].get("rollouts", "true")
        rows.append((f"NFF rollouts + rollout classifier trained on {ROLLOUT_WORDS[source]} (`{ckpt}`, plan "
                     f"`{plan_dir}`)", other["classifier"]))
    return rows


def planned_tasks(plan_dir: str) -> list[str]:
    return json.loads((Path(plan_dir) / "plan.json").read_text())["tasks"]


def same_settings(config: dict) -> dict:
    """A plan's settings but for ``hybrid``, which only adds a ranking: plans that differ in it alone rank the
    same candidates alike in every ranking they share."""
    return {k: v for k, v in plan.made_with(config).items() if k != "hybrid"}


def other_plans(dirs: list[str], main_dir: str, res: dict, worker) -> list[tuple[str, dict]]:
    """``--against PLAN`` runs: plans of other models (NFF or classifier) on the same tasks, candidates and
    settings as ``main_dir``'s, as (label naming their models' sha256, merged results); their random orders
    must repeat the main plan's."""
    out = []
    for plan_dir in dirs:
        other = plan.merge(plan_dir, worker)
        if (same_settings(other["config"]) != same_settings(res["config"])
                or planned_tasks(plan_dir) != planned_tasks(main_dir)):
            raise SystemExit(f"--against {plan_dir}: not a plan of the same tasks and settings as the main one "
                             f"(config {other['config']} vs {res['config']})")
        if other["random"]["auccess"] != res["random"]["auccess"]:
            raise SystemExit(f"--against {plan_dir}: its random order gives {other['random']['auccess']:.2f}, the main "
                             f"plan's {res['random']['auccess']:.2f}: not the same candidates")
        other["models_words"] = ", ".join(f"{k} sha256 {v[:8]}…" for k, v in sorted(other["models"].items()))
        out.append((f"plan `{plan_dir}`", other))
    return out


def template_table(tasks: list[str], res: dict, against: list[tuple[str, dict]] = ()) -> str:
    """Per template: the analytic and classifier AUCCESS of this plan and of each ``against`` plan (means of the
    tasks' own AUCCESS), and this plan's analytic order paired with the first ``against`` plan's."""
    plans = [("this plan", res)] + list(against)
    keys = [k for k in ("analytic", "classifier") if k in res]
    head = [f"{k}, {label}" for label, _ in plans for k in keys if k in _]
    lines = ["| template | tasks | " + " | ".join(head) + (" | analytic − analytic of " + against[0][0] + " ± SE"
                                                          if against else "") + " |"]
    lines.append("| --- " * (2 + len(head) + bool(against)) + "|")
    for template in sorted({t.split(":")[0] for t in tasks}):
        idx = [i for i, t in enumerate(tasks) if t.split(":")[0] == template]
        pick = lambda r, k: [r[k]["per_task_auccess"][i] for i in idx]  # noqa: E731
        cells = [f"{sum(pick(r, k)) / len(idx):.1f}" for _, r in plans for k in keys if k in r]
        if against:
            d = paired(pick(res, "analytic"), pick(against[0][1], "analytic"))
            cells.append(f"{d['mean']:+.1f} ± {d['se']:.1f}")
        lines.append(f"| {template} | {len(idx)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def scorer_table(scores: dict) -> str:
    lines = ["| test set | scorer on | accuracy | ROC AUC | Brier | ECE |", "| --- | --- | --- | --- | --- | --- |"]
    for name, res in scores.items():
        for key, label in (("classifier_true", "classifier, real rollouts"),
                           ("classifier_nff", "classifier, NFF rollouts"),
                           ("analytic_true", "analytic, real rollouts"), ("analytic_nff", "analytic, NFF rollouts")):
            m = res[key]
            lines.append(f"| {name} ({res['rollouts']} rollouts, {res['tasks']} tasks) | {label} | {m['accuracy']:.3f} | "
                         f"{m['auc']:.3f} | {m['brier']:.3f} | {m['ece']:.3f} |")
    return "\n".join(lines)


def classifier_line(ckpt: Path, rss: float | None) -> str:
    ck = read_checkpoint(ckpt)
    meta, tc, mc, hist = ck["meta"], ck["train_config"], ck["model_config"], ck["history"]
    source = meta["experiment"].get("rollouts", "true")
    by = f" (predicted by `{meta['experiment']['nff']}`)" if source != "true" else ""
    return (f"`{ckpt}`: divided space-time attention, {mc['depth']} blocks of dim {mc['dim']}, {mc['heads']} heads, "
            f"{mc['resolution']}² frames in {mc['patch']}² patches, {len(range(0, mc['frames'], mc['frame_stride']))} "
            f"of the {mc['frames']} frames; weights of epoch {meta.get('selected_epoch', '?')} (lowest validation loss); "
            f"trained from scratch on {meta['n_train']} {ROLLOUT_WORDS[source]} of {meta['train_tasks']} tasks{by} "
            f"({100 * meta['solved_fraction']:.0f} % solved), {hist['epoch'][-1]} epochs, batch {tc['batch_size']}, "
            f"Adam {tc['lr']} cosine to {tc['lr_min']}, mirrored rollouts as augmentation; "
            f"{meta['wall_s'] / 60:.0f} min wall" + ("" if rss is None else f", peak memory {rss:.2f} GiB"))


def prediction_line(ev: dict, test_data: str, at=(1, 4, 16)) -> str:
    """The NFF's prediction error on the test tasks (``api.evaluate``) at ``at`` seconds, in one sentence."""
    pick = lambda key, fmt: " / ".join(format(ev[key][t], fmt) for t in at)  # noqa: E731
    return (f"The NFF on the {ev['rollouts']} test rollouts of `{test_data}`: median centre error "
            f"{pick('center_err_median', '.0f')} px at {' / '.join(map(str, at))} s (\"nothing moves\" "
            f"{pick('center_err_static_median', '.0f')}), mean mask IoU {pick('iou', '.2f')}, diverged "
            f"{pick('diverged', '.0%')}.")


def spread_words(cfg: dict) -> str:
    r = cfg.get("spread", 0.0)
    return (f" (spread {r:g}: after each failed attempt, candidates whose predicted goal-gap series lies within "
            f"{r:g} of it go behind the others)") if r else ""


def render(res: dict, scores: dict, ev: dict, args, rss_c, rss_p, extra=(), against=()) -> str:
    cfg = res["config"]
    tpt = cfg["tasks_per_template"]
    name, templates = SETUP_WORDS[cfg["setup"]]
    which = "all test tasks" if not tpt else f"the first {tpt} test tasks of each of {templates}"
    rows = list(extra) + [(f"{NAMES[k]}, {label} ({r['models_words']})", r[k]) for label, r in against
                          for k in ("analytic", "classifier") if k in r]
    return f"""Produced {datetime.date.today().isoformat()} on {machine()} by
`{args.cmd}` after
`nff phyre plan --setup {cfg['setup']} --fold {cfg['fold']} --candidates {cfg['candidates']} --tasks-per-template {tpt} --nff {args.nff} --classifier {args.classifier}{f" --analytic {cfg['analytic']}" if "analytic" in cfg else ""}{f" --spread {cfg['spread']:g}" if "spread" in cfg else ""}{f" --touch-tolerance-px {cfg['touch_tolerance_px']:g} --touch-window {cfg['touch_window']}" if "touch_window" in cfg else ""}{" --hybrid true" if cfg.get("hybrid") else ""} --out {args.plan}`
(classifier {classifier_line(Path(args.classifier), rss_c)}).

{name} fold {cfg['fold']}, {res['tasks']} tasks ({which}): the first {cfg['candidates']} actions of phyre's
100k cache per task ({res['valid_candidates_mean']:.0f} valid on average), ranked{spread_words(cfg)}, and submitted in order to
the real simulator until solved or 100 valid attempts. All rankings see the same candidates and tasks in the
same run. {res['wall_s_per_task']:.1f} s per task on this machine, {res['score_s_per_task']:.1f} s of it
predicting and scoring{'' if rss_p is None else f'; peak memory {rss_p:.2f} GiB'}.

{plan_table(res, rows)}

{paired_table(res, against)}

Per template (AUCCESS, analytic and classifier order):

{template_table(planned_tasks(args.plan), res, against)}

{prediction_line(ev, args.test_data)}

Scorers on held-out rollouts (the real simulator's label; the analytic scorer's "probability" is a
logistic of its score, so its Brier and ECE say little):

{scorer_table(scores)}"""


def card(args, scores: dict, rss: float | None) -> str:
    source = read_checkpoint(args.classifier)["meta"]["experiment"].get("rollouts", "true")
    limits = {"true": "trained on real rollouts only; applied to the NFF's predicted rollouts, whose long-horizon "
                      "errors (see the NFF's card) it has never seen",
              "nff": "it knows the outcome only through the NFF named above; with another NFF, retrain it",
              "both": "half of what it saw is the NFF named above predicting; with another NFF, retrain it",
              "unseen": "it learned the errors of the template-fold NFFs named above on templates they never saw, "
                        "and reads the planning NFF's rollouts of new templates as such"}[source]
    return f"""# Model card: PHYRE rollout classifier (`{args.classifier}`)

- **What it is**: `phyre_classifier` — TimeSformer-style success classifier built from timm `Block`s:
  each block attends over time for every patch, then over the patches of each frame with a CLS token per
  frame. Input: 6 colour-coverage channels rendered from object masks moved by rigid motions
  (`domains/phyre/frames.py`), so real and NFF-predicted rollouts are drawn the same way.
- **Training**: `{args.train_cmd}` — {classifier_line(Path(args.classifier), rss)}.
- **Metrics** (`{args.cmd}`):

{scorer_table(scores)}

- **Limits**: {limits}. No pretrained weights (none can be downloaded here).
"""


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser()
    ap.add_argument("--plan", default="runs/phyre_plan")
    ap.add_argument("--plan-log", nargs="*", default=[],
                    help="`/usr/bin/time -v` logs of the plan's shards: the largest peak memory is quoted")
    ap.add_argument("--nff", default="models/phyre/nff.pt")
    ap.add_argument("--classifier", default="models/phyre/classifier.pt")
    ap.add_argument("--classifier-log", default=None)
    ap.add_argument("--data", default="data/generated/phyre/ball_cross_template_fold1")
    ap.add_argument("--test-data", default="data/generated/phyre/ball_cross_template_fold1_test")
    ap.add_argument("--section", default="phyre-plan", help="the RESULTS section (phyre-plan-within: within-template)")
    ap.add_argument("--out", default=None, help="default out/results/<section>")
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"))
    ap.add_argument("--card", default=None)
    ap.add_argument("--train-cmd", default="nff phyre train-classifier --config models/phyre/classifier.json "
                                           "--out runs/phyre_classifier", help="how the classifier was trained (card)")
    ap.add_argument("--also", nargs="*", default=[], metavar="CLASSIFIER=PLAN",
                    help="other classifiers' plans of the same tasks, as extra rows")
    ap.add_argument("--against", nargs="*", default=[], metavar="PLAN",
                    help="plans of other models on the same tasks and candidates: their rows, and paired differences")
    ap.add_argument("--reuse", action="store_true",
                    help="reuse out/scorers.json and out/evaluate.json if newer than the classifier and the NFF")
    args = ap.parse_args()
    args.cmd = (f"python scripts/results/phyre_plan_results.py --plan {args.plan} --nff {args.nff} --classifier {args.classifier} "
                f"--data {args.data} --test-data {args.test_data}"
                + ("" if args.section == "phyre-plan" else f" --section {args.section}")
                + "".join(f" --also {a}" for a in args.also) + "".join(f" --against {a}" for a in args.against))
    out = Path(args.out or f"out/results/{args.section.replace('-', '_')}")
    out.mkdir(parents=True, exist_ok=True)
    with PhyreWorker() as w:
        res = plan.merge(args.plan, w)
        extra = other_classifiers(args.also, res, w)
        against = other_plans(args.against, args.plan, res, w)
    write_json(out / "plan.json", res)
    held, test = SCORER_SETS[res["config"]["setup"]]
    scores = cached_json(out / "scorers.json", args.reuse, args.classifier, lambda: {
        held: api.evaluate_scorers(args.nff, args.classifier, args.data, held_out=True),
        test: api.evaluate_scorers(args.nff, args.classifier, args.test_data)})
    scores = {k: scores[k] for k in (held, test)}  # in this order (the file's keys are sorted)
    ev = cached_json(out / "evaluate.json", args.reuse, args.nff, lambda: api.evaluate(args.nff, args.test_data))
    rss_c = peak_rss_gib(args.classifier_log)
    rss_p = max((r for r in map(peak_rss_gib, args.plan_log) if r is not None), default=None)
    block = render(res, scores, ev, args, rss_c, rss_p, extra, against)
    print(block)
    replace_section(args.results, args.section, block)
    print(f"updated {args.results}")
    if args.card:
        with atomic_path(args.card) as tmp:
            tmp.write_text(card(args, scores, rss_c))
        print(f"wrote {args.card}")


if __name__ == "__main__":
    main()
