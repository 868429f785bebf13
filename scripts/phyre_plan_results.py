"""Regenerates the PHYRE planning section of docs/RESULTS.md (Table 4): nothing is typed in by hand.

    .venv/bin/python scripts/phyre_plan_results.py --plan runs/phyre_plan --plan-log runs/phyre_plan.err \
        --classifier models/phyre/classifier.pt --classifier-log runs/phyre_classifier.err \
        --card models/phyre/classifier_README.md

Merges the planning records of ``--plan`` (a finished ``nff phyre plan`` run) into AUCCESS per ranking,
scores the classifier and the analytic scorer on real and NFF-predicted rollouts of held-out tasks
(within-template: the tasks the classifier's training held out; cross-template: the test-template set),
keeps the JSON under out/results/phyre_plan/, and rewrites the text between ``<!-- phyre-plan:begin -->``
and ``<!-- phyre-plan:end -->`` of docs/RESULTS.md.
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
from nff_vision.report import machine, peak_rss_gib, replace_section
from nff_vision.runtime import configure

ROOT = Path(__file__).resolve().parents[1]
PAPER = {"NFF (paper)": 49.22, "RPIN (paper)": 36.58, "DQN (paper)": 30.96, "random (paper, ≈)": 11.5}
NAMES = {"random": "random order of the same candidates", "analytic": "NFF rollouts + analytic goal scorer",
         "classifier": "NFF rollouts + rollout classifier"}


def plan_table(res: dict) -> str:
    lines = ["| ranking | AUCCESS (ours) | AUCCESS by phyre.Evaluator | solved at 1st attempt (%) | solved within 100 (%) |",
             "| --- | --- | --- | --- | --- |"]
    for key, label in NAMES.items():
        if key in res:
            r = res[key]
            lines.append(f"| {label} | {r['auccess']:.2f} | {r['auccess_phyre']:.2f} | {r['solved_at_1']:.1f} | "
                         f"{r['solved_at_100']:.1f} |")
    lines.append("| paper, cross fold 1 (all 500 test tasks, 10,000 candidates) | " + "; ".join(
        f"{k} {v}" for k, v in PAPER.items()) + " | | | |")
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
    return (f"`{ckpt}`: divided space-time attention, {mc['depth']} blocks of dim {mc['dim']}, {mc['heads']} heads, "
            f"{mc['resolution']}² frames in {mc['patch']}² patches, {len(range(0, mc['frames'], mc['frame_stride']))} "
            f"of the {mc['frames']} frames; weights of epoch {meta.get('selected_epoch', '?')} (lowest validation loss); trained from scratch on {meta['n_train']} real rollouts of {meta['train_tasks']} tasks "
            f"({100 * meta['solved_fraction']:.0f} % solved), {hist['epoch'][-1]} epochs, batch {tc['batch_size']}, "
            f"Adam {tc['lr']} cosine to {tc['lr_min']}, mirrored rollouts as augmentation; "
            f"{meta['wall_s'] / 60:.0f} min wall" + ("" if rss is None else f", peak memory {rss:.2f} GiB"))


def render(res: dict, scores: dict, args, rss_c, rss_p) -> str:
    cfg = res["config"]
    tpt = cfg["tasks_per_template"]
    which = "all test tasks" if not tpt else f"the first {tpt} test tasks of each of its 5 test templates"
    return f"""Produced {datetime.date.today().isoformat()} on {machine()} by
`{args.cmd}` after
`nff phyre plan --candidates {cfg['candidates']} --tasks-per-template {tpt} --out {args.plan}`
(NFF `{args.nff}`, classifier {classifier_line(Path(args.classifier), rss_c)}).

Cross-template fold 1, {res['tasks']} tasks ({which}): the first {cfg['candidates']} actions of phyre's
100k cache per task ({res['valid_candidates_mean']:.0f} valid on average), ranked, and submitted in order to
the real simulator until solved or 100 valid attempts. All rankings see the same candidates and tasks in the
same run. {res['wall_s_per_task']:.1f} s per task on this machine, {res['score_s_per_task']:.1f} s of it
predicting and scoring{'' if rss_p is None else f'; peak memory {rss_p:.2f} GiB'}.

{plan_table(res)}

Scorers on held-out rollouts (the real simulator's label; the analytic scorer's "probability" is a
logistic of its score, so its Brier and ECE say little):

{scorer_table(scores)}"""


def card(args, scores: dict, rss: float | None) -> str:
    return f"""# Model card: PHYRE rollout classifier (`models/phyre/classifier.pt`)

- **What it is**: `phyre_classifier` — TimeSformer-style success classifier built from timm `Block`s:
  each block attends over time for every patch, then over the patches of each frame with a CLS token per
  frame. Input: 6 colour-coverage channels rendered from object masks moved by rigid motions
  (`domains/phyre/frames.py`), so real and NFF-predicted rollouts are drawn the same way.
- **Training**: `nff phyre train-classifier --config models/phyre/classifier.json --out runs/phyre_classifier`
  — {classifier_line(Path(args.classifier), rss)}.
- **Metrics** (`{args.cmd}`):

{scorer_table(scores)}

- **Limits**: trained on real rollouts only; applied to the NFF's predicted rollouts, whose long-horizon
  errors (see models/phyre/README.md) it has never seen. No pretrained weights (none can be downloaded here).
"""


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser()
    ap.add_argument("--plan", default="runs/phyre_plan")
    ap.add_argument("--plan-log", default=None)
    ap.add_argument("--nff", default="models/phyre/nff.pt")
    ap.add_argument("--classifier", default="models/phyre/classifier.pt")
    ap.add_argument("--classifier-log", default=None)
    ap.add_argument("--data", default="data/generated/phyre/ball_cross_template_fold1")
    ap.add_argument("--test-data", default="data/generated/phyre/ball_cross_template_fold1_test")
    ap.add_argument("--out", default="out/results/phyre_plan")
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"))
    ap.add_argument("--card", default=None)
    ap.add_argument("--reuse", action="store_true", help="reuse out/scorers.json if newer than the classifier")
    args = ap.parse_args()
    args.cmd = (f"python scripts/phyre_plan_results.py --plan {args.plan} --nff {args.nff} --classifier {args.classifier} "
                f"--data {args.data} --test-data {args.test_data}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with PhyreWorker() as w:
        res = plan.merge(args.plan, w)
    write_json(out / "plan.json", res)
    cached = out / "scorers.json"
    if args.reuse and cached.exists() and cached.stat().st_mtime > Path(args.classifier).stat().st_mtime:
        scores = json.loads(cached.read_text())
    else:
        scores = {"within-template": api.evaluate_scorers(args.nff, args.classifier, args.data, held_out=True),
                  "cross-template": api.evaluate_scorers(args.nff, args.classifier, args.test_data)}
        write_json(cached, scores)
    rss_c, rss_p = peak_rss_gib(args.classifier_log), peak_rss_gib(args.plan_log)
    block = render(res, scores, args, rss_c, rss_p)
    print(block)
    replace_section(args.results, "phyre-plan", block)
    print(f"updated {args.results}")
    if args.card:
        with atomic_path(args.card) as tmp:
            tmp.write_text(card(args, scores, rss_c))
        print(f"wrote {args.card}")


if __name__ == "__main__":
    main()
