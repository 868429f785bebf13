"""I-PHYRE training recipes side by side: each checkpoint's Table 1 RMSE / FPE / R (within, cross) on today's
data, its integrator, epochs, augmentation and training wall time, written between ``<!-- iphyre-ablation:begin -->``
and ``<!-- iphyre-ablation:end -->`` of docs/RESULTS.md.

    python scripts/results/iphyre_ablation.py --run "shipped=models/iphyre/nff.pt" --run "verlet 0.02=runs/iphyre_vm/model.pt"

Every row is evaluated here, now, by ``nff_vision.domains.iphyre.api.evaluate`` (plays whose rollout diverged are
counted and left out of that row). With ``--paired``, every row after the first is also compared with the first
play by play, on the plays both keep: the mean difference of per-play RMSE ± its SEM, and on how many plays the
row is the better one (a paired difference is far more precise than two means over different plays).
``--section`` writes between other markers.
"""
from __future__ import annotations

import datetime

import torch

from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.io import write_json
from nff_vision.report import ablation_command, ablation_parser, machine, named_runs, publish
from nff_vision.runtime import configure


def per_play(res: dict) -> dict[int, float]:
    """``{play index: RMSE}`` of one split's evaluation, its diverged plays left out."""
    gone = {int(p.rsplit("#", 1)[1]) for p in res["diverged_plays"]}
    kept = [i for i in range(len(res["rmse_per_play"]) + len(gone)) if i not in gone]
    return dict(zip(kept, res["rmse_per_play"]))


def paired(ref: dict, res: dict) -> str:
    """``res`` against ``ref`` (one split) on the plays both keep: mean RMSE difference ± SEM, plays better."""
    a, b = per_play(ref), per_play(res)
    both = sorted(set(a) & set(b))
    d = torch.tensor([b[i] - a[i] for i in both], dtype=torch.float64)
    sem = float(d.std() / len(d) ** 0.5) if len(d) > 1 else float("nan")
    return f"{float(d.mean()):+.3f} ± {sem:.3f} (better on {int((d < 0).sum())} of {len(d)})"


def row(name: str, ckpt: str, ev: dict, ref: dict | None = None) -> str:
    ck = read_checkpoint(ckpt)
    mc, tc, hist = ck["model_config"], ck.get("train_config", {}), ck.get("history", {})
    integ = f"{mc['integrator']['method']} {mc['integrator']['step_size']:g} s"
    if mc.get("mirror_average"):
        integ += ", mirror-averaged field"
    epochs = hist["epoch"][-1] if hist.get("epoch") else "?"
    wall = ck.get("meta", {}).get("wall_s")
    cells = []
    for split in ("within", "cross"):
        r = ev[split]
        gone = f" ({r['diverged']} diverged)" if r.get("diverged") else ""
        cells.append(f"{r['rmse']:.3f} ± {r['rmse_sem']:.3f} / {r['fpe']:.3f} / {r['r']:.3f}{gone}")
    minutes = f"{wall / 60:.1f}" if wall else "?"
    right = " / ".join(f"{ev[s]['outcome_accuracy']:.2f}" for s in ("within", "cross"))
    line = f"| {name} | {integ} | {epochs} | {tc.get('augment') or '—'} | {minutes} | {cells[0]} | {cells[1]} | {right} |"
    if ref is None:
        return line
    seg = tc.get("segment", "?")
    medians = " / ".join(f"{ev[s]['rmse_median']:.3f}" for s in ("within", "cross"))
    vs = " | ".join("—" if ev is ref else paired(ref[s], ev[s]) for s in ("within", "cross"))
    return f"{line[:-1]}| {seg} | {medians} | {vs} |"


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = ablation_parser(__doc__, "data/generated/iphyre", "out/results/iphyre/ablation.json")
    ap.add_argument("--note", default="", help="a line under the table (how the runs were trained)")
    ap.add_argument("--paired", action="store_true", help="compare every row with the first, play by play")
    ap.add_argument("--section", default="iphyre-ablation", help="the docs/RESULTS.md markers to write between")
    args = ap.parse_args()
    from nff_vision.domains.iphyre.api import evaluate

    runs = named_runs(args.run)
    evals = {name: evaluate(ckpt, args.data, baseline=False) for name, ckpt in runs}
    write_json(args.out, evals)
    extra = [*(["--paired"] if args.paired else []), *([f"--section {args.section}"] if args.section != "iphyre-ablation" else [])]
    cmd = ablation_command("results/iphyre_ablation.py", args.run, *extra, *([f"--out {args.out}"] if extra else []))
    lines = [f"Produced {datetime.date.today().isoformat()} on {machine()} by `{cmd}` (every row evaluated in "
             "this run on the same plays, less each row's diverged ones; RMSE ± SEM / FPE / R over moving objects' "
             "centres; outcome right: how often the whole rollout gets the play's outcome, as the planner reads it; "
             "paper NFF within "
             "0.048 / 0.042 / 0.997, cross 0.131 / 0.111 / 0.980):", "",
             "| run | integrator | epochs | augmentation | train min | within RMSE / FPE / R | cross RMSE / FPE / R | "
             "outcome right (within / cross) |" + (" segment (frames) | RMSE median (within / cross) | within vs the first "
             "row, paired | cross vs the first row, paired |" if args.paired else ""), "| --- " * (12 if args.paired else 8) + "|"]
    ref = evals[runs[0][0]] if args.paired else None
    lines += [row(name, ckpt, evals[name], ref) for name, ckpt in runs]
    if args.note:
        lines += ["", args.note]
    publish(args.results, args.section, lines)  # --results "" = print only


if __name__ == "__main__":
    main()
