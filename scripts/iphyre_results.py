"""Writes the I-PHYRE rows of docs/RESULTS.md and the model card from measurements made in this run.

Evaluates a checkpoint on the within and cross splits (Table 1 I-PHYRE columns, beside the constant-velocity
baseline), probes its force responses (Fig. A1), and reads the planning records of ``--plan`` (Table A5).
Keeps the JSON under out/results/iphyre/ and rewrites the text between ``<!-- iphyre:begin -->`` and
``<!-- iphyre:end -->`` of docs/RESULTS.md, and models/iphyre/README.md.

    python scripts/iphyre_results.py --ckpt models/iphyre/nff.pt --plan runs/iphyre_plan \
        --train-log runs/iphyre_train.log --plan-log runs/iphyre_plan.log
"""
from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path

from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.io import write_json
from nff_vision.report import machine, peak_rss_gib, replace_section
from nff_vision.runtime import configure

PAPER = {"within": {"rmse": 0.048, "fpe": 0.042, "pce": 0.001, "r": 0.997},
         "cross": {"rmse": 0.131, "fpe": 0.111, "pce": 0.003, "r": 0.980}}
PAPER_PLAN = {"refined": [0.51, 0.62, 0.69, 0.74, 0.77], "fixed": [0.51, 0.55, 0.58, 0.60, 0.62],
              "random": [0.24, 0.37, 0.45, 0.51, 0.56]}


def fmt(res: dict, k: str) -> str:
    return f"{res[k]:.3f} ± {res[k + '_sem']:.3f}"


def eval_table(ev: dict) -> str:
    rows = ["| split | model | RMSE | FPE | PCE | R | bar angle RMSE (rad) | paper NFF RMSE / FPE / PCE / R |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for split in ("within", "cross"):
        if split not in ev:
            continue
        p = PAPER[split]
        paper = f"{p['rmse']} / {p['fpe']} / {p['pce']} / {p['r']}"
        for name, key in (("NFF (ours)", split), ("constant velocity", f"{split}_static")):
            r = ev[key]
            gone = f", {ev[split]['diverged']} diverged left out" if ev[split].get("diverged") else ""
            rows.append(f"| {split} ({r['n']} plays{gone}) | {name} | {fmt(r, 'rmse')} | {fmt(r, 'fpe')} | {fmt(r, 'pce')} | "
                        f"{fmt(r, 'r')} | {fmt(r, 'angle_rmse')} | {paper if key == split else ''} |")
    return "\n".join(rows)


def plan_table(plan: dict) -> str:
    rounds = [k for k in plan.get("refined", {}) if not k.endswith("_sem")]
    head = "| variant | " + " | ".join(f"round {i + 1}" for i in range(len(rounds))) + " | paper (rounds 1–5) |"
    rows = [head, "| --- " * (len(rounds) + 2) + "|"]
    for v, label in (("refined", "NFF + refinement"), ("fixed", "NFF, no refinement"), ("random", "random")):
        if v not in plan:
            continue
        cells = [f"{plan[v][r]:.2f}" + (f" ± {plan[v][r + '_sem']:.2f}" if plan[v][r + "_sem"] is not None else "")
                 for r in rounds]
        rows.append(f"| {label} | " + " | ".join(cells) + f" | {' / '.join(map(str, PAPER_PLAN[v]))} |")
    return "\n".join(rows)


def render(ev, forces, plan, plan_cfg, args, ck, rss_t, rss_p) -> str:
    tc, meta, hist = ck["train_config"], ck["meta"], ck["history"]
    wall = meta.get("wall_s", hist["wall_s"][-1]) / 60
    epochs = hist["epoch"][-1] if hist["epoch"] else 0
    today = datetime.date.today().isoformat()
    lines = [f"Measured {today} on {machine()} (`python scripts/iphyre_results.py --ckpt {args.ckpt} --plan {args.plan}`).", "",
             f"Training: `nff iphyre train --config models/iphyre/config.json --out runs/iphyre` on the train split "
             f"({meta.get('n_train', '?')} plays: 5 successful + 5 failed per basic game), {epochs} epochs of 6-frame "
             f"segments (every frame transition once per epoch), batch {tc['batch_size']}, lr {tc['lr']} → {tc['lr_min']}, "
             f"Euler at {ck['model_config']['integrator']['step_size']} s; {wall:.1f} min on 2 CPU cores"
             + (f", peak memory {rss_t:.2f} GiB" if rss_t else "") + ". Paper: 3000 epochs, Euler 0.005 s.", "",
             "### Prediction (Table 1, I-PHYRE columns)", "",
             f"`nff iphyre evaluate --ckpt {args.ckpt} --json out/results/iphyre/eval.json` — centres of moving objects in "
             "canvas units (px / 600), every play rolled out from its initial scene with its true elimination times, "
             "over each play's recorded frames (mean ± SEM over plays).", "", eval_table(ev), "",
             "### Force responses (Fig. A1)", "",
             f"`nff iphyre forces --ckpt {args.ckpt} --out out/results/iphyre/forces.png`: the ball's acceleration from "
             "the block (canvas units / s², y down; gravity alone is {:.3f}): at contact {:.3f}, 20 px apart {:.3f}; "
             "slope of the impact force against downward speed {:.3g} per px/s; of the spring force against sideways "
             "displacement {:.3g} per px (pymunk's spring: stiffness 1 px/s² per px = -0.0017 per px here).".format(
                 forces["gravity"], *(forces["summary"][k] for k in ("support_at_contact", "support_far", "impact_slope",
                                                                       "spring_slope"))), ""]
    bench_path = Path(args.out) / "bench.json"
    if bench_path.exists():
        b = json.loads(bench_path.read_text())
        lines += ["### Cost", "",
                  f"`python scripts/bench_iphyre.py --json {bench_path}` (same machine, nothing else running): a training step "
                  f"of {b['batch']} segments takes {b['train_step_s']:.2f} s ({b['train_segments_per_s']:.0f} segments/s), "
                  f"{b['speedup_vs_all_pairs']:.2f}× faster than sending every object pair through the DeepONet; an epoch "
                  f"({b['segments_per_epoch']} segments) {b['epoch_s']:.1f} s, so the paper's 3000 epochs would take "
                  f"{b['paper_3000_epochs_h']:.1f} h — the ≤ 3 h bar is not met. Scoring 500 candidate sequences of "
                  f"`noisy_hinder` (15 s rollouts) takes {b['plan_500_candidates_s']:.1f} s.", ""]
    if plan:
        lines += ["### Interactive planning (Table A5)", "",
                  f"`nff iphyre plan --ckpt {args.ckpt} --trials {plan_cfg['trials']} --candidates {plan_cfg['candidates']} "
                  f"--refine-epochs {plan_cfg['refine_epochs']}"
                  + (f" --step-size {plan_cfg['step_size']}" if plan_cfg["step_size"] else "")
                  + f" --out {args.plan}` (two shards, `--shard 0/2` and `1/2`): cumulative success "
                  f"1 − Π(1 − p_i), mean ± SEM over {plan['games']} cross games, {plan['trials']} trial(s) each"
                  + (f" (not planned: {', '.join(plan['missing'])})" if plan["missing"] else "")
                  + (f"; peak memory {rss_p:.2f} GiB per shard" if rss_p else "") + ".", "", plan_table(plan), ""]
    return "\n".join(lines)


def card(ev, args, ck, rss_t) -> str:
    tc, meta, hist = ck["train_config"], ck["meta"], ck["history"]
    mc = ck["model_config"]
    w, c = ev.get("within", {}), ev.get("cross", {})
    return "\n".join([
        "# Model card: I-PHYRE Neural Force Field (`models/iphyre/nff.pt`)", "",
        f"- **What it is**: `iphyre_nff` — capsule-contact and bond DeepONet (hidden {mc['hidden']}, {mc['layers']} layers "
        f"each; contact margin {mc['contact_margin'] * 600:.0f} px), Euler at {mc['integrator']['step_size']} s. See "
        "`nff_vision/domains/iphyre/model.py`.",
        f"- **Data**: `nff iphyre generate` — {meta.get('n_train', '?')} plays of the 10 basic games (5 successful + 5 failed "
        "each) recorded at 10 fps from the real `iphyre` 0.2.3 games on pymunk 6.11.1; validation 2 + 2 per game.",
        f"- **Training**: `nff iphyre train --config models/iphyre/config.json` — {hist['epoch'][-1]} epochs, batch "
        f"{tc['batch_size']} segments, Adam lr {tc['lr']} cosine to {tc['lr_min']}, bf16 matmuls {tc['autocast_bf16']}, "
        f"seed {tc['seed']}; {meta.get('wall_s', 0) / 60:.1f} min on 2 CPU cores"
        + (f", peak memory {rss_t:.2f} GiB" if rss_t else "") + ".",
        f"- **Metrics** (`python scripts/iphyre_results.py`): within RMSE {fmt(w, 'rmse')}, cross RMSE {fmt(c, 'rmse')} "
        "(paper 0.048 / 0.131); constant velocity "
        f"{fmt(ev['within_static'], 'rmse')} / {fmt(ev['cross_static'], 'rmse')}; {c.get('diverged', 0)} cross plays diverged "
        "and are left out of both (see docs/RESULTS.md).",
        "- **Limits**: trained for a fraction of the paper's 3000 epochs; long rollouts (up to 15 s) accumulate contact "
        "errors. See docs/RESULTS.md.", ""])


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", default="models/iphyre/nff.pt")
    ap.add_argument("--data", default="data/generated/iphyre")
    ap.add_argument("--plan", default="runs/iphyre_plan")
    ap.add_argument("--train-log", default=None)
    ap.add_argument("--plan-log", default=None)
    ap.add_argument("--out", default="out/results/iphyre")
    ap.add_argument("--results", default="docs/RESULTS.md")
    ap.add_argument("--card", default="models/iphyre/README.md")
    args = ap.parse_args()
    from nff_vision.core.checkpoint import load_model
    from nff_vision.domains.iphyre import forces as F
    from nff_vision.domains.iphyre.api import evaluate
    from nff_vision.domains.iphyre.plan import PlanConfig, summary

    out = Path(args.out)
    ck = read_checkpoint(args.ckpt)
    ev = evaluate(args.ckpt, args.data)
    write_json(out / "eval.json", ev)
    fr = F.responses(load_model(args.ckpt))
    fr["summary"] = F.summary(fr)
    F.plot(fr, str(out / "forces.png"))
    write_json(out / "forces.json", fr)
    plan, plan_cfg = None, None
    recs = sorted(Path(args.plan).glob("*.json")) if Path(args.plan).is_dir() else []
    if recs:
        plan_cfg = json.loads(recs[0].read_text())["config"]
        plan = summary(args.plan, PlanConfig(**plan_cfg))
        plan["missing"] = [g for g in PlanConfig(**plan_cfg).game_list() if not (Path(args.plan) / f"{g}.json").exists()]
        write_json(out / "plan.json", plan)
    block = render(ev, fr, plan, plan_cfg, args, ck, peak_rss_gib(args.train_log), peak_rss_gib(args.plan_log))
    replace_section(args.results, "iphyre", block)
    Path(args.card).write_text(card(ev, args, ck, peak_rss_gib(args.train_log)))
    print(block)


if __name__ == "__main__":
    sys.exit(main())
