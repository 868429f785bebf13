"""Which epoch of an I-PHYRE training run rolls out best: every snapshot evaluated on whole plays.

A run trained with ``train.snapshot_every=K`` keeps its weights every K epochs in ``<run>/snapshots/``. The
validation loss (``best.pt``) scores 6-frame segments started from true states; planning and Table 1 roll a
play out for 15 s from its first frame. ``choose`` rolls every snapshot out on whole plays (``api.evaluate``,
as ``nff iphyre evaluate``) and picks the epoch with the fewest diverged plays, then the lowest mean RMSE,
on one split (by default the validation plays, never used for training or for Table 1); the table shows
the other splits beside it, so that one sees whether the choice carries over. Each snapshot's numbers are
kept as ``<run>/snapshots/<epoch>.eval.json`` and reused, so a selection resumes.
"""
from __future__ import annotations

import json
from pathlib import Path

from ...io import write_json
from .api import evaluate

KEYS = ("rmse", "rmse_sem", "rmse_median", "diverged", "outcome_accuracy")


def measure(snap: Path, data: str | Path, splits: list[str]) -> dict[str, dict[str, float]]:
    """``{split: {KEYS}}`` of one snapshot, cached beside it."""
    path = snap.with_suffix(".eval.json")
    have = json.loads(path.read_text()) if path.exists() else {}
    missing = [s for s in splits if s not in have]
    if missing:
        res = evaluate(snap, data, splits=tuple(missing), baseline=False)
        for s in missing:
            if s not in res:
                raise FileNotFoundError(f"{data}/{s}.npz does not exist (needed for --splits {s})")
            have[s] = {k: res[s][k] for k in KEYS}
        write_json(path, have)
    return have


def choose(run: str | Path, data: str | Path, splits: list[str], select: str) -> tuple[Path, str]:
    """The chosen snapshot of ``run`` (fewest diverged, then lowest mean RMSE on ``select``) and a table of
    every epoch on ``splits``."""
    if select not in splits:
        raise ValueError(f"--select {select} must be one of --splits {splits}")
    run = Path(run)
    snaps = sorted((run / "snapshots").glob("epoch_*.pt"))
    if not snaps:
        raise FileNotFoundError(f"{run}/snapshots has no epoch_*.pt: train with --set train.snapshot_every=K")
    rows = {s: measure(s, data, splits) for s in snaps}
    best = min(rows, key=lambda s: (rows[s][select]["diverged"], rows[s][select]["rmse"]))
    head = " | ".join(f"{s} RMSE (median, diverged)" for s in splits)
    lines = [f"{run}: chosen by {select} (fewest diverged, then lowest mean RMSE)", f"| epoch | {head} |",
             "| --- |" + " --- |" * len(splits)]
    for s, r in rows.items():
        cells = " | ".join(f"{r[k]['rmse']:.3f} ({r[k]['rmse_median']:.3f}, {r[k]['diverged']})" for k in splits)
        lines.append(f"| {int(s.stem.split('_')[1])}{' **chosen**' if s == best else ''} | {cells} |")
    return best, "\n".join(lines)
