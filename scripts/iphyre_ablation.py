"""I-PHYRE training recipes side by side: each checkpoint's Table 1 RMSE / FPE / R (within, cross) on today's
data, its integrator, epochs, augmentation and training wall time, written between ``<!-- iphyre-ablation:begin -->``
and ``<!-- iphyre-ablation:end -->`` of docs/RESULTS.md.

    python scripts/iphyre_ablation.py --run "shipped=models/iphyre/nff.pt" --run "verlet 0.02=runs/iphyre_vm/model.pt"

Every row is evaluated here, now, by ``nff_vision.domains.iphyre.api.evaluate`` (plays whose rollout diverged are
counted and left out of that row).
"""
from __future__ import annotations

import datetime
from pathlib import Path

from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.io import write_json
from nff_vision.report import ablation_command, ablation_parser, machine, named_runs, publish
from nff_vision.runtime import configure


def row(name: str, ckpt: str, ev: dict) -> str:
    ck = read_checkpoint(ckpt)
    mc, tc, hist = ck["model_config"], ck.get("train_config", {}), ck.get("history", {})
    integ = f"{mc['integrator']['method']} {mc['integrator']['step_size']:g} s"
    epochs = hist["epoch"][-1] if hist.get("epoch") else "?"
    wall = ck.get("meta", {}).get("wall_s")
    cells = []
    for split in ("within", "cross"):
        r = ev[split]
        gone = f" ({r['diverged']} diverged)" if r.get("diverged") else ""
        cells.append(f"{r['rmse']:.3f} ± {r['rmse_sem']:.3f} / {r['fpe']:.3f} / {r['r']:.3f}{gone}")
    minutes = f"{wall / 60:.1f}" if wall else "?"
    right = " / ".join(f"{ev[s]['outcome_accuracy']:.2f}" for s in ("within", "cross"))
    return f"| {name} | {integ} | {epochs} | {tc.get('augment') or '—'} | {minutes} | {cells[0]} | {cells[1]} | {right} |"


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = ablation_parser(__doc__, "data/generated/iphyre", "out/results/iphyre/ablation.json")
    ap.add_argument("--note", default="", help="a line under the table (how the runs were trained)")
    args = ap.parse_args()
    from nff_vision.domains.iphyre.api import evaluate

    runs = named_runs(args.run)
    evals = {name: evaluate(ckpt, args.data, baseline=False) for name, ckpt in runs}
    write_json(args.out, evals)
    cmd = ablation_command("iphyre_ablation.py", args.run)
    lines = [f"Produced {datetime.date.today().isoformat()} on {machine()} by `{cmd}` (every row evaluated in "
             "this run on the same plays, less each row's diverged ones; RMSE ± SEM / FPE / R over moving objects' "
             "centres; outcome right: how often the whole rollout gets the play's outcome, as the planner reads it; "
             "paper NFF within "
             "0.048 / 0.042 / 0.997, cross 0.131 / 0.111 / 0.980):", "",
             "| run | integrator | epochs | augmentation | train min | within RMSE / FPE / R | cross RMSE / FPE / R | "
             "outcome right (within / cross) |", "| --- " * 8 + "|"]
    lines += [row(name, ckpt, evals[name]) for name, ckpt in runs]
    if args.note:
        lines += ["", args.note]
    publish(args.results, "iphyre-ablation", lines)  # --results "" = print only


if __name__ == "__main__":
    main()
