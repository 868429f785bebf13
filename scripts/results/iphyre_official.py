"""Table 1's I-PHYRE columns counted two ways, side by side: ours (moving objects' centres, never clipped,
diverged plays left out) and the official NFF code's (x, y and θ/10 clipped to [0, 1], every play; see
``nff_vision.domains.iphyre.api.official_metrics``), written between ``<!-- iphyre-official:begin -->`` and
``<!-- iphyre-official:end -->`` of docs/RESULTS.md.

    python scripts/results/iphyre_official.py --run "shipped=models/iphyre/nff.pt"

Every row is evaluated here, now, by ``api.evaluate``; the constant-velocity rows are the first run's baseline.
"""
from __future__ import annotations

import datetime

from nff_vision.io import write_json
from nff_vision.report import ablation_command, ablation_parser, machine, named_runs, publish
from nff_vision.runtime import configure

SHORT = {"nff": "NFF", "interaction_network": "IN", "slotformer": "SlotFormer"}  # compare.PAPER's entries


def cell(r: dict) -> str:
    return f"{r['rmse']:.3f} ± {r['rmse_sem']:.3f} / {r['pce']:.4f} / {r['r']:.4f}"


def rows(name: str, ev: dict) -> list[str]:
    out = []
    for split in ("within", "cross"):
        r, o = ev[split], ev[split]["official"]
        gone = f", {r['diverged']} diverged left out" if r.get("diverged") else ""
        nan = f", {o['nan']} NaN left out" if o["nan"] else ""
        out.append(f"| {name} | {split} | {r['rmse']:.3f} ± {r['rmse_sem']:.3f} ({r['n']} plays{gone}) | "
                   f"{cell(o)} ({o['n']} plays{nan}) |")
    return out


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = ablation_parser(__doc__, "data/generated/iphyre", "out/results/iphyre/official.json")
    args = ap.parse_args()
    from nff_vision.domains.iphyre.api import evaluate
    from nff_vision.domains.iphyre.compare import PAPER

    runs = named_runs(args.run)
    evals = {name: evaluate(ckpt, args.data, baseline=i == 0) for i, (name, ckpt) in enumerate(runs)}
    write_json(args.out, evals)
    first = evals[runs[0][0]]
    lines = [f"Produced {datetime.date.today().isoformat()} on {machine()} by "
             f"`{ablation_command('results/iphyre_official.py', args.run)}`. Ours: RMSE of moving objects' centres (canvas "
             "units), plays whose rollout diverged left out. Official: RMSE / PCE / R over x, y and θ/10 of moving "
             "objects, each clipped to [0, 1], every play (`api.official_metrics`). Mean ± SEM over plays.", "",
             "| model | split | RMSE, our count | RMSE / PCE / R, the official code's count |", "| --- " * 4 + "|"]
    for name, _ in runs:
        lines += rows(name, evals[name])
    for split in ("within", "cross"):
        s = first[f"{split}_static"]
        lines.append(f"| constant velocity (nothing moves) | {split} | {s['rmse']:.3f} ± {s['rmse_sem']:.3f} "
                     f"(the first row's plays) | {cell(s['official'])} ({s['official']['n']} plays) |")
    for split in ("within", "cross"):
        for entry, short in SHORT.items():
            rm, _, pce, r = PAPER[entry][split]
            lines.append(f"| paper: {short} | {split} | — | {rm:g} / {pce:g} / {r:g} |")
    publish(args.results, "iphyre-official", lines)  # --results "" = print only


if __name__ == "__main__":
    main()
