"""Writes the I-PHYRE rows of docs/RESULTS.md and the model card from measurements made in this run.

Evaluates a checkpoint on the within and cross splits (Table 1 I-PHYRE columns, beside the constant-velocity
baseline), probes its force responses (Fig. A1), and reads the planning records of ``--plan`` (Table A5).
Keeps the JSON under out/results/iphyre/ and rewrites the text between ``<!-- iphyre:begin -->`` and
``<!-- iphyre:end -->`` of docs/RESULTS.md, and models/iphyre/README.md.

    python scripts/results/iphyre_results.py --ckpt models/iphyre/nff.pt --plan runs/iphyre_plan \
        --train-log runs/iphyre_train.log --plan-log runs/iphyre_plan.log \
        --train-cmd "nff iphyre train --config models/iphyre/config.json --out runs/iphyre" --train-where "one thread"
"""
from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path

from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.io import atomic_path, write_json
from nff_vision.report import cached_json, machine, peak_rss_gib, replace_section
from nff_vision.runtime import configure

PAPER = {"within": {"rmse": 0.048, "fpe": 0.042, "pce": 0.001, "r": 0.997},
         "cross": {"rmse": 0.131, "fpe": 0.111, "pce": 0.003, "r": 0.980}}
PAPER_PLAN = {"refined": [0.51, 0.62, 0.69, 0.74, 0.77], "fixed": [0.51, 0.55, 0.58, 0.60, 0.62],
              "random": [0.24, 0.37, 0.45, 0.51, 0.56]}


def fmt(res: dict, k: str) -> str:
    return f"{res[k]:.3f} ± {res[k + '_sem']:.3f}"


def eval_table(ev: dict) -> str:
    rows = ["| split | model | RMSE | RMSE median | FPE | PCE | R | bar angle RMSE (rad) | outcome right | "
            "paper NFF RMSE / FPE / PCE / R |", "| --- " * 10 + "|"]
    for split in ("within", "cross"):
        if split not in ev:
            continue
        p = PAPER[split]
        paper = f"{p['rmse']} / {p['fpe']} / {p['pce']} / {p['r']}"
        for name, key in (("NFF (ours)", split), ("constant velocity", f"{split}_static")):
            r = ev[key]
            gone = f", {ev[split]['diverged']} diverged left out" if ev[split].get("diverged") else ""
            rows.append(f"| {split} ({r['n']} plays{gone}) | {name} | {fmt(r, 'rmse')} | {r['rmse_median']:.3f} | {fmt(r, 'fpe')} | {fmt(r, 'pce')} | "
                        f"{fmt(r, 'r')} | {fmt(r, 'angle_rmse')} | {outcome_cell(r)} | {paper if key == split else ''} |")
    return "\n".join(rows)


def outcome_cell(r: dict) -> str:
    """How often the rollouts get the play's outcome right, and the two ways of getting it wrong."""
    if "outcome_accuracy" not in r:
        return "—"
    return f"{r['outcome_accuracy']:.2f} ({r['false_success']} false success, {r['false_failure']} false failure)"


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


def integrator(mc: dict) -> str:
    names = {"euler": "Euler", "verlet": "velocity Verlet", "rk4": "RK4", "midpoint": "midpoint", "heun3": "Heun3"}
    return f"{names.get(mc['integrator']['method'], mc['integrator']['method'])} at {mc['integrator']['step_size']:g} s"


def augmentation(tc: dict) -> str:
    return {"": "no augmentation", "mirror": "mirrored left–right on a random half of each batch (`train.augment=mirror`)"
            }.get(tc.get("augment", ""), f"augmentation `{tc.get('augment')}`")


def render(ev, forces, plan, plan_cfg, args, ck, rss_t, rss_p, bonds: str = "") -> str:
    from nff_vision.domains.iphyre import forces as F

    tc, meta, hist = ck["train_config"], ck["meta"], ck["history"]
    wall = meta.get("wall_s", hist["wall_s"][-1]) / 60
    epochs = hist["epoch"][-1] if hist["epoch"] else 0
    today = datetime.date.today().isoformat()
    lines = [f"Measured {today} on {machine()} (`python scripts/results/iphyre_results.py --ckpt {args.ckpt} --plan {args.plan}`).", "",
             f"Training: `{args.train_cmd}` on the train split "
             f"({meta.get('n_train', '?')} plays: 5 successful + 5 failed per basic game), {epochs} epochs of "
             f"{tc['segment']}-frame segments (every frame transition once per epoch), batch {tc['batch_size']}, "
             f"lr {tc['lr']} → {tc['lr_min']}, "
             + (f"starting from the weights of `{tc['init']}`, " if tc.get("init") else "")
             + f"{integrator(ck['model_config'])}, {augmentation(tc)}; {wall:.1f} min on {args.train_where}"
             + (f", peak memory {rss_t:.2f} GiB" if rss_t else "") + ". Paper: 3000 epochs, Euler 0.005 s.", "",
             "### Prediction (Table 1, I-PHYRE columns)", "",
             f"`nff iphyre evaluate --ckpt {args.ckpt} --json out/results/iphyre/eval.json` — centres of moving objects in "
             "canvas units (px / 600), every play rolled out from its initial scene with its true elimination times, "
             "over each play's recorded frames (mean ± SEM over plays). \"Outcome right\": how often the whole "
             "150-frame rollout gets the play's recorded outcome, read as the planner reads it (solved when every "
             "ball's centre goes below the canvas); the constant-velocity row, where nothing moves, calls every "
             "play a failure.", "", eval_table(ev), "", bonds, "",
             "### Force responses (Fig. A1)", "",
             f"`nff iphyre forces --ckpt {args.ckpt} --out out/results/iphyre/forces.png`: the ball's acceleration from "
             "the block (canvas units / s², y down; gravity alone is {:.3f}): at contact {:.3f}, 20 px apart {:.3f}; "
             "slope of the impact force against downward speed {:.3g} per px/s; of the spring force against sideways "
             "displacement {:.3g} per px (pymunk's spring, 20 px rest length, 100 px below the block: {:.3g} per px).".format(
                 forces["gravity"], *(forces["summary"][k] for k in ("support_at_contact", "support_far", "impact_slope",
                                                                       "spring_slope")), F.SPRING_SLOPE), ""]
    bench_path = Path(args.out) / "bench.json"
    if bench_path.exists():
        b = json.loads(bench_path.read_text())
        hours = b["paper_3000_epochs_h"]
        lines += ["### Cost", "",
                  f"`python scripts/bench/bench_iphyre.py --json {bench_path}` (same machine, nothing else running): with the "
                  f"shipped integrator ({b.get('integrator', '?')}) a training step of {b['batch']} segments takes "
                  f"{b['train_step_s']:.2f} s ({b['train_segments_per_s']:.0f} segments/s), "
                  f"{b['speedup_vs_all_pairs']:.2f}× faster than sending every object pair through the DeepONet; an epoch "
                  f"({b['segments_per_epoch']} segments) {b['epoch_s']:.1f} s, so the paper's 3000 epochs would take "
                  f"{hours:.1f} h — the ≤ 3 h bar is {'met' if hours <= 3 else 'not met'}. Scoring 500 candidate sequences "
                  f"of `noisy_hinder` (15 s rollouts) takes {b['plan_500_candidates_s']:.1f} s.", ""]
        specs = [k[len("train_step_s["):-1] for k in b if k.startswith("train_step_s[")]
        if specs:
            lines += ["The same step (same batch and weights) under other integrators, in the same run:", "",
                      "| integrator | step (s) | speed-up vs the first row | 3000 epochs (h) |", "| --- | --- | --- | --- |"]
            lines += [f"| {sp} | {b[f'train_step_s[{sp}]']:.2f} | {b[f'speedup_vs_first[{sp}]']:.2f}× | "
                      f"{b[f'paper_3000_epochs_h[{sp}]']:.1f} |" for sp in specs]
            lines.append("")
    if plan:
        lines += ["### Interactive planning (Table A5)", "",
                  f"`nff iphyre plan --ckpt {args.plan_ckpt} --trials {plan_cfg['trials']} --candidates {plan_cfg['candidates']} "
                  f"--refine-epochs {plan_cfg['refine_epochs']}"
                  + (f" --step-size {plan_cfg['step_size']}" if plan_cfg["step_size"] else "")
                  + f" --out {args.plan}` (two shards, `--shard 0/2` and `1/2`): cumulative success "
                  f"1 − Π(1 − p_i), mean ± SEM over {plan['games']} cross games, {plan['trials']} trial(s) each"
                  + (f" (not planned: {', '.join(plan['missing'])})" if plan["missing"] else "")
                  + (f"; peak memory {rss_p:.2f} GiB per shard" if rss_p else "") + "."
                  + ("" if args.plan_ckpt == args.ckpt else f" Planned with `{args.plan_ckpt}`, not the checkpoint "
                     "evaluated above (every record names it by sha256)."), "", plan_table(plan), ""]
    else:
        lines += ["### Interactive planning (Table A5)", "",
                  f"Not planned with this checkpoint (no records in `{args.plan}`)"
                  + ("" if args.plan_ckpt == args.ckpt else f"; Table A5 was planned with `{args.plan_ckpt}`, "
                     "an earlier checkpoint: the section after this one, with its own command") + ".", ""]
    return "\n".join(lines)


MOVING_BONDS = ("impulse_spring", "impulse_pendulum")  # the only games whose springs/joints tie two moving bodies


def moving_bonds(ckpt: str, data: str) -> dict:
    """Cross RMSE without the two games whose bonds tie moving bodies, and on those games with and without the
    bonds' third law (``model.bond_third_law``): rollouts that did not diverge and their RMSE."""
    import numpy as np
    import torch

    from nff_vision.core.checkpoint import load_model
    from nff_vision.domains.iphyre.api import metrics, rollout, stayed
    from nff_vision.domains.iphyre.data import load, to_trajectories

    a = load(Path(data) / "cross.npz")
    traj, games = to_trajectories(a), np.asarray(a["game"])
    res = {}
    for name, sel in (("other_games", ~np.isin(games, MOVING_BONDS)), ("moving_bonds", np.isin(games, MOVING_BONDS))):
        sub = traj.select(torch.as_tensor(sel))
        for law in ((None,) if name == "other_games" else (False, True)):
            model = load_model(ckpt)
            if law is not None:
                model.force.cfg.bond_third_law = law
            pred = rollout(model, sub)
            fin = stayed(pred, sub)
            key = name if law is None else f"{name}[third_law={law}]"
            kept = sub.select(fin)
            res[key] = {"plays": len(fin), "kept": int(fin.sum()), **(metrics(pred[fin], kept) if fin.any() else {})}
            res[f"{key}_static"] = metrics(kept.q[:, :1].expand_as(kept.q), kept) if fin.any() else {}
    return res


def bonds_text(mb: dict, law: bool) -> str:
    o, so = mb["other_games"], mb["other_games_static"]
    cells = []
    for flag in (False, True):
        r = mb[f"moving_bonds[third_law={flag}]"]
        still = mb[f"moving_bonds[third_law={flag}]_static"]
        rm = f"RMSE {r['rmse']:.3g} (constant velocity {still['rmse']:.3f})" if r["kept"] else "all diverged"
        cells.append(f"{'with' if flag else 'without'} the third law {r['kept']}/{r['plays']} not diverged, {rm}")
    return (f"Cross without `{'`, `'.join(MOVING_BONDS)}` (the only games whose spring or joint ties two moving "
            f"bodies; training only ties balls to static blocks): {o['kept']}/{o['plays']} not diverged, RMSE "
            f"{fmt(o, 'rmse')} (constant velocity on the same plays {fmt(so, 'rmse')}). On those two games: "
            + "; ".join(cells)
            + f" (`model.bond_third_law`, {'on' if law else 'off'} in this checkpoint).")


def total_epochs(ck: dict) -> int:
    """Epochs of a checkpoint's training, those of the run it was fine-tuned from (``train.init``) included
    where that file is still there."""
    own = ck["history"]["epoch"][-1]
    init = ck.get("train_config", {}).get("init")
    return own + (total_epochs(read_checkpoint(init)) if init and Path(init).exists() else 0)


def card(ev, args, ck, rss_t) -> str:
    tc, meta, hist = ck["train_config"], ck["meta"], ck["history"]
    mc = ck["model_config"]
    w, c = ev.get("within", {}), ev.get("cross", {})
    return "\n".join([
        "# Model card: I-PHYRE Neural Force Field (`models/iphyre/nff.pt`)", "",
        f"- **What it is**: `iphyre_nff` — capsule-contact and bond DeepONet (hidden {mc['hidden']}, {mc['layers']} layers "
        f"each; contact margin {mc['contact_margin'] * 600:.0f} px), {integrator(mc)}. See "
        "`nff_vision/domains/iphyre/model.py`.",
        f"- **Data**: `nff iphyre generate` — {meta.get('n_train', '?')} plays of the 10 basic games (5 successful + 5 failed "
        "each) recorded at 10 fps from the real `iphyre` 0.2.3 games on pymunk 6.11.1; validation 2 + 2 per game.",
        f"- **Training**: `{args.train_cmd}` — {hist['epoch'][-1]} epochs"
        + (f" from the weights of `{tc['init']}`" if tc.get("init") else "")
        + f" of {tc['segment']}-frame segments, batch {tc['batch_size']} segments, Adam lr {tc['lr']} cosine to {tc['lr_min']}, bf16 matmuls {tc['autocast_bf16']}, "
        f"{augmentation(tc)}, seed {tc['seed']}; {meta.get('wall_s', 0) / 60:.1f} min on {args.train_where}"
        + (f", peak memory {rss_t:.2f} GiB" if rss_t else "") + ".",
        f"- **Metrics** (`python scripts/results/iphyre_results.py`): within RMSE {fmt(w, 'rmse')}, cross RMSE {fmt(c, 'rmse')} "
        "(paper 0.048 / 0.131); constant velocity "
        f"{fmt(ev['within_static'], 'rmse')} / {fmt(ev['cross_static'], 'rmse')}; {c.get('diverged', 0)} cross plays diverged "
        "and are left out of both (see docs/RESULTS.md)"
        + (f"; the whole rollout gets the play's outcome right on {w['outcome_accuracy']:.0%} of within and "
           f"{c['outcome_accuracy']:.0%} of cross plays" if "outcome_accuracy" in c else "")
        + (f"; counted as the official code counts (x, y and θ/10 clipped to [0, 1], every play; `api.official_metrics`), "
           f"within {fmt(w['official'], 'rmse')}, cross {fmt(c['official'], 'rmse')}" if "official" in c else "") + ".",
        *([] if args.plan_ckpt == args.ckpt else [
            f"- **Planning** (Table A5 in docs/RESULTS.md) was run with `{args.plan_ckpt}`, an earlier checkpoint "
            "(its records name it by sha256), not with this one."]),
        "- **Limits**: " + (f"trained for {total_epochs(ck)} of the paper's 3000 epochs (the I-PHYRE ablation in docs/RESULTS.md "
                             "compares a 3000-epoch run); " if total_epochs(ck) < 3000 else "")
        + "long rollouts (up to 15 s) accumulate contact errors (a resting ball that drifts off its ledge falls "
        "for the rest of the play); springs and joints between two moving bodies (`impulse_spring`, `impulse_pendulum`, never "
        "seen in training) send the rollouts off. See docs/RESULTS.md.", ""])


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
    ap.add_argument("--train-cmd", default="nff iphyre train --config models/iphyre/config.json --out runs/iphyre",
                    help="the command that trained --ckpt, quoted in the section and the card")
    ap.add_argument("--train-where", default="2 CPU cores", help="where it trained, e.g. 'one thread of this machine'")
    ap.add_argument("--plan-ckpt", default=None,
                    help="the checkpoint that planned --plan (default --ckpt); its sha256 must be the records'")
    ap.add_argument("--reuse", action="store_true",
                    help="reuse the measurements under --out that are newer than --ckpt (re-render the planning rows only)")
    args = ap.parse_args()
    args.plan_ckpt = args.plan_ckpt or args.ckpt
    from nff_vision.core.checkpoint import fingerprint, load_model
    from nff_vision.domains.iphyre import forces as F
    from nff_vision.domains.iphyre.api import evaluate
    from nff_vision.domains.iphyre.plan import PlanConfig, summary

    out = Path(args.out)
    ck = read_checkpoint(args.ckpt)
    ev = cached_json(out / "eval.json", args.reuse, args.ckpt, lambda: evaluate(args.ckpt, args.data))
    mb = cached_json(out / "moving_bonds.json", args.reuse, args.ckpt, lambda: moving_bonds(args.ckpt, args.data))
    def forces() -> dict:
        fr = F.responses(load_model(args.ckpt))
        return {**fr, "summary": F.summary(fr)}

    fr = cached_json(out / "forces.json", args.reuse, args.ckpt, forces)
    F.plot(fr, str(out / "forces.png"))
    plan, plan_cfg = None, None
    recs = sorted(Path(args.plan).glob("*.json")) if Path(args.plan).is_dir() else []
    if recs:
        plan_cfg = json.loads(recs[0].read_text())["config"]
        cfg = PlanConfig(**plan_cfg)
        plan = summary(args.plan, cfg)
        if "trials_by_game" in plan:
            raise SystemExit(f"{args.plan}: the records hold different numbers of trials ({plan['trials_by_game']}); "
                             "finish extending them before rendering")
        if plan["ckpt_sha256"] != fingerprint(args.plan_ckpt):
            raise SystemExit(f"{args.plan} was not planned with {args.plan_ckpt} (records: sha256 "
                             f"{plan['ckpt_sha256']}; scripts/studies/iphyre_plan_fingerprint.py names it in older records)")
        plan["missing"] = [g for g in cfg.game_list() if not (Path(args.plan) / f"{g}.json").exists()]
        write_json(out / "plan.json", plan)
    block = render(ev, fr, plan, plan_cfg, args, ck, peak_rss_gib(args.train_log), peak_rss_gib(args.plan_log),
                   bonds_text(mb, ck["model_config"].get("bond_third_law", False)))
    replace_section(args.results, "iphyre", block)
    with atomic_path(args.card) as tmp:
        tmp.write_text(card(ev, args, ck, peak_rss_gib(args.train_log)))
    print(block)


if __name__ == "__main__":
    sys.exit(main())
