"""Which epoch of an I-PHYRE training run rolls out best: every snapshot evaluated on whole plays.

    python scripts/studies/iphyre_snapshots.py --run runs/X [--run runs/Y ...] [--splits val within cross]

A run trained with ``train.snapshot_every=K`` keeps its weights every K epochs in ``<run>/snapshots/``. The
validation loss (``best.pt``) scores 6-frame segments started from true states; planning and Table 1 roll a
play out for 15 s from its first frame. This script rolls every snapshot out on whole plays
(``nff_vision.domains.iphyre.api.evaluate``, as ``nff iphyre evaluate``), picks the epoch with the lowest
mean RMSE on the validation split (2 + 2 plays per basic game, never used for training or for Table 1),
and prints the within and cross numbers of every epoch beside it, so that one sees whether the choice
carries over. With ``--pick OUT.pt`` the chosen snapshot is copied there.

Each snapshot's numbers are kept as ``<run>/snapshots/<epoch>.eval.json`` and reused, so a run resumes.
"""
from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from nff_vision.domains.iphyre.api import evaluate
from nff_vision.io import atomic_path, write_json
from nff_vision.runtime import configure


def measure(snap: Path, data: str, splits: list[str]) -> dict:
    """``{split: {"rmse", "rmse_median", "diverged", "outcome_accuracy"}}`` of one snapshot (cached beside it)."""
    path = snap.with_suffix(".eval.json")
    have = json.loads(path.read_text()) if path.exists() else {}
    missing = [s for s in splits if s not in have]
    if missing:
        res = evaluate(snap, data, splits=tuple(missing), baseline=False)
        for s in missing:
            if s not in res:
                raise FileNotFoundError(f"{data}/{s}.npz does not exist (needed for --splits {s})")
            r = res[s]
            have[s] = {k: r[k] for k in ("rmse", "rmse_sem", "rmse_median", "diverged", "outcome_accuracy")}
        write_json(path, have)
    return have


def report(run: Path, data: str, splits: list[str], select: str) -> Path:
    snaps = sorted((run / "snapshots").glob("epoch_*.pt"))
    if not snaps:
        raise FileNotFoundError(f"{run}/snapshots has no epoch_*.pt: train with --set train.snapshot_every=K")
    rows = {s: measure(s, data, splits) for s in snaps}
    best = min(rows, key=lambda s: (rows[s][select]["diverged"], rows[s][select]["rmse"]))
    head = " | ".join(f"{s} RMSE (median, diverged)" for s in splits)
    print(f"\n{run}: chosen by {select} (fewest diverged, then lowest mean RMSE)\n| epoch | {head} |")
    for s, r in rows.items():
        cells = " | ".join(f"{r[k]['rmse']:.3f} ({r[k]['rmse_median']:.3f}, {r[k]['diverged']})" for k in splits)
        mark = " **chosen**" if s == best else ""
        print(f"| {int(s.stem.split('_')[1])}{mark} | {cells} |")
    return best


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", required=True, help="a training output directory with snapshots/")
    ap.add_argument("--data", default="data/generated/iphyre")
    ap.add_argument("--splits", nargs="+", default=["val", "within", "cross"])
    ap.add_argument("--select", default="val", help="the split that chooses the epoch")
    ap.add_argument("--pick", default="", help="copy the chosen snapshot of the (single) run here")
    a = ap.parse_args()
    if a.select not in a.splits:
        raise SystemExit(f"--select {a.select} must be one of --splits {a.splits}")
    if a.pick and len(a.run) != 1:
        raise SystemExit("--pick copies one run's choice: give one --run")
    for run in a.run:
        best = report(Path(run), a.data, a.splits, a.select)
        if a.pick:
            with atomic_path(a.pick) as tmp:
                shutil.copyfile(best, tmp)
            print(f"copied {best} to {a.pick}")


if __name__ == "__main__":
    main()
