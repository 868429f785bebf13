"""Writes a PHYRE development-benchmark comparison into docs/RESULTS.md: nothing is typed in by hand.

    .venv/bin/python scripts/results/phyre_devbench_results.py --run "shipped=runs/dev/ref" \
        --run "projection=runs/dev/proj" --section phyre-devbench-projection [--log runs/dev/proj.log]

Every ``--run NAME=DIR`` is a finished ``nff phyre devbench --out DIR`` scoring run of the same benchmark;
the first is the reference the others are paired with (docs/preregistered.md says what each comparison
decides). The JSON is kept under out/results/<section>.json.
"""
from __future__ import annotations

import argparse
import datetime
import shlex
import sys
from pathlib import Path

from nff_vision.domains.phyre import devbench
from nff_vision.io import write_json
from nff_vision.report import machine, named_runs, peak_rss_gib, publish

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", required=True, metavar="NAME=DIR",
                    help="a scored run (repeatable; DIR1+DIR2: the ensemble of those runs); the first is the "
                         "reference")
    ap.add_argument("--bench", default=str(devbench.DEFAULT), help="the benchmark file")
    ap.add_argument("--unseen-beyond", default=None, metavar="BENCH",
                    help="also compare on the tasks of --bench that this (earlier) benchmark does not hold")
    ap.add_argument("--pair", action="append", default=[], metavar="A:B",
                    help="also the paired difference of run A minus run B (repeatable)")
    ap.add_argument("--scorer", action="append", default=[], metavar="NAME=SCORER",
                    help="rank run NAME by SCORER (analytic or classifier; repeatable; default analytic), e.g. to "
                         "pair a run's classifier order with its analytic one (the same DIR under two names)")
    ap.add_argument("--roc-auc", action="store_true",
                    help="also each run's ROC AUC of its score over every candidate of every task, pooled")
    ap.add_argument("--ties", action="store_true",
                    help="also, per run and template, how many candidates tie at a task's best score and how many "
                         "of them really solve")
    ap.add_argument("--section", required=True, help="the <!-- NAME:begin/end --> block of --results to rewrite")
    ap.add_argument("--log", action="append", default=[], metavar="NAME=TIME_LOG",
                    help="a run's `/usr/bin/time -v` log, for its wall time and peak memory (repeatable)")
    ap.add_argument("--nff", action="append", default=[], metavar="NAME=CKPT",
                    help="a run's checkpoint (repeatable; checked against the run's record), to measure its "
                         "overlap depth beside the real simulator's on --test-data")
    ap.add_argument("--test-data", default=None, help="a dataset of real test rollouts for the overlap table")
    ap.add_argument("--gravity", action="store_true",
                    help="also each --nff checkpoint's gravity as learned in the training table (the overlap "
                         "table has it too, but needs --test-data)")
    ap.add_argument("--curve", action="append", default=[], metavar="NAME=CKPT",
                    help="a scored run that is a snapshot of a longer training (repeatable): the table of AUCCESS "
                         "against its epoch")
    ap.add_argument("--steps-per-epoch", type=int, default=0,
                    help="optimiser steps per epoch of the --curve runs' training (its progress bar's total / epochs)")
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"), help='"" = print only')
    a = ap.parse_args()
    runs = [(n, d.split("+") if "+" in d else d) for n, d in named_runs(a.run, "--run NAME=DIR")]
    bench = devbench.load(a.bench)
    scorers = dict(named_runs(a.scorer, "--scorer NAME=SCORER"))
    try:
        res = devbench.compare(bench, runs, scorers)
    except ValueError as e:
        raise SystemExit(f"--run/--scorer: {e}") from None
    write_json(ROOT / "out" / "results" / f"{a.section}.json", res)
    cmd = "python scripts/results/phyre_devbench_results.py " + " ".join(shlex.quote(x) for x in sys.argv[1:])
    lines = [f"Produced {datetime.date.today()} on {machine()} by `{cmd}` from these scoring runs:"]
    for name, d in runs:
        s = res["runs"][name]["settings"]
        if "ensemble" in s:
            lines.append(f"- {name}: the ensemble of {' + '.join(d)} (their vote, `devbench.ensemble`)")
            continue
        extra = " ".join([f"--set {x}" for x in s.get("set", [])]
                         + ([f"--jitter-px {s['jitter']['px']} --jitter-seed {s['jitter']['seed']}"] if "jitter" in s else []))
        bench_opt = f"--bench {a.bench} " if Path(a.bench).resolve() != Path(devbench.DEFAULT).resolve() else ""
        clf = f" --classifier <checkpoint sha256 {s['classifier'][:12]}…>" if "classifier" in s else ""
        lines.append(f"- {name}: `nff phyre devbench {bench_opt}--nff <checkpoint sha256 {s['nff'][:12]}…>{clf} "
                     f"--out {d}{' ' + extra if extra else ''}`")
    for name, log in named_runs(a.log, "--log NAME=TIME_LOG") if a.log else []:
        text = Path(log).read_text() if Path(log).exists() else ""
        wall = next((ln.split("): ")[-1] for ln in text.splitlines() if "Elapsed (wall clock)" in ln), "?")
        peak = peak_rss_gib(log)
        lines.append(f"- {name}: {wall} wall on one thread (other jobs shared the two cores), peak {peak:.2f} GiB"
                     if peak else f"- {name}: no time log")
    lines += ["", devbench.format_report(res)]
    if a.roc_auc:
        lines += ["", "| run | scorer | ROC AUC, every candidate of every task pooled | ROC AUC within a task, mean over "
                  "the tasks with both outcomes |", "| --- | --- | --- | --- |",
                  *[f"| {n} | {r['scorer']} | {r['roc_auc']:.3f} | {r['roc_auc_task_mean']:.3f} ({r['roc_auc_tasks']} tasks) |"
                    for n, r in res["runs"].items()]]
    if a.ties:
        lines += ["", devbench.ties_table(res)]
    pairs = [tuple(p.split(":", 1)) for p in a.pair]
    if pairs:
        lines += ["", devbench.paired_table(res, pairs)]
    if a.unseen_beyond:
        rest = bench.without(devbench.load(a.unseen_beyond))
        sub = devbench.compare(rest, runs, scorers)
        res["unseen"] = sub
        write_json(ROOT / "out" / "results" / f"{a.section}.json", res)
        lines += ["", f"The same on the {len(rest.tasks)} tasks that `{a.unseen_beyond}` does not hold (before these "
                  "runs, no decision had seen them):", "", devbench.format_report(sub)]
        if pairs:
            lines += ["", devbench.paired_table(sub, pairs)]
    if a.curve:
        lines += ["", *curve_table(res, named_runs(a.curve, "--curve NAME=CKPT"), a.steps_per_epoch)]
    if a.nff:
        lines += ["", *training_table(named_runs(a.nff, "--nff NAME=CKPT"), a.gravity)]
    if a.nff and a.test_data:
        lines += ["", *overlap_table(res, named_runs(a.nff, "--nff NAME=CKPT"), a.test_data)]
    publish(a.results, a.section, lines)


def curve_table(res: dict, ckpts: list[tuple[str, str]], steps_per_epoch: int) -> list[str]:
    """AUCCESS of snapshots of one training against the epoch (and optimiser steps) they were taken at, each
    with its paired difference from the reference run (the first --run)."""
    from nff_vision.core.checkpoint import fingerprint, read_checkpoint

    ref = next(iter(res["runs"]))
    rows = []
    for name, ckpt in ckpts:
        if name not in res["runs"]:
            raise SystemExit(f"--curve {name}={ckpt}: no --run named {name!r}; runs: {sorted(res['runs'])}")
        run = res["runs"][name]
        if fingerprint(ckpt) != run["settings"]["nff"]:
            raise SystemExit(f"--curve {name}={ckpt}: not the checkpoint run {name} was scored with")
        epoch = read_checkpoint(ckpt)["epoch"]
        steps = f"{epoch * steps_per_epoch:,}" if steps_per_epoch else "—"
        diff = run.get("paired_vs_first")
        rows.append(f"| {name} | {epoch} | {steps} | {run['auccess']:.2f} ± {run['auccess_se']:.2f} | "
                    + (f"{diff['mean']:+.2f} ± {diff['se']:.2f}" if diff else "—") + " |")
    return [f"AUCCESS against training (paired differences from {ref}):", "",
            "| snapshot | epoch | optimiser steps | AUCCESS ± SE | paired vs " + ref + " ± SE |",
            "| --- | --- | --- | --- | --- |", *rows]


def training_table(ckpts: list[tuple[str, str]], gravity: bool = False) -> list[str]:
    """Each checkpoint's training record: validation loss after every epoch and the epoch it was kept from;
    with ``gravity``, the kept weights' gravity (scene units / s²; phyre's is -0.234), and where any model
    learned its contact solver's constants (``learn_impulse``), each model's restitution and friction."""
    import torch

    from nff_vision.core.checkpoint import load_model, read_checkpoint

    models = {name: load_model(ckpt) for name, ckpt in dict(ckpts).items()} if gravity else {}
    learned = any(m.force.cfg.learn_impulse for m in models.values())
    rows = []
    for name, ckpt in dict(ckpts).items():
        val = read_checkpoint(ckpt).get("history", {}).get("val_loss", [])
        if val:
            best = min(val, key=lambda ev: ev[1])
            g = ""
            if gravity:  # the loaded models' parameters (``learned`` implies ``gravity``)
                force = models[name].force
                g = f" {float(force.gravity.detach()):.3f} |"
                if learned:
                    solver = force.cfg.contact_solver != "off"
                    constants = [float(torch.as_tensor(c).detach()) for c in force.contact_constants()]
                    g += " {:.3f} / {:.3f} |".format(*constants) if solver else " — |"
            rows.append(f"| {name} | {best[0]} | " + " ".join(f"{v:.2g}" for _, v in val) + f" |{g}")
    if not rows:
        return []
    head, rule = (" gravity |", " --- |") if gravity else ("", "")
    if learned:
        head, rule = head + " solver restitution / friction (learned or fixed; phyre's 0.2 / 0.5) |", rule + " --- |"
    return ["Validation loss after each epoch, as the checkpoints record it (the kept weights are the lowest's):", "",
            f"| run | kept epoch | validation loss, epoch 1, 2, ... |{head}", f"| --- | --- | --- |{rule}", *rows]


def overlap_table(res: dict, ckpts: list[tuple[str, str]], test_data: str) -> list[str]:
    """Deepest overlap per rollout (px), predicted beside real, and the median centre error at 1 / 4 / 16 s, on
    the real rollouts of ``test_data`` (frames 1 s apart)."""
    import numpy as np

    from nff_vision.core.checkpoint import fingerprint, load_model
    from nff_vision.domains.phyre.api import evaluate_shard, overlap_shard
    from nff_vision.domains.phyre.dataset import PhyreDataset

    ds = PhyreDataset(test_data)
    lines = [f"On the {ds.summary()['trajectories']} real rollouts of `{test_data}`: the deepest overlap of a "
             "moving object per rollout (px; real: the simulator's states measured with the same contact "
             "geometry), the median centre error of the moving objects (px; \"nothing moves\" in brackets), and "
             "gravity as learned (scene units / s²; phyre's is -0.234):",
             "", "| run | overlap real, median / p95 | overlap predicted, median / p95 | centre error at 1 / 4 / 16 s "
             "| gravity |", "| --- | --- | --- | --- | --- |"]
    for name, ckpt in ckpts:
        settings = res["runs"][name]["settings"]
        if fingerprint(ckpt) != settings["nff"]:
            raise SystemExit(f"--nff {name}={ckpt}: not the checkpoint run {name} was scored with")
        model = devbench.with_overrides(load_model(ckpt), settings.get("set", []))
        parts = [overlap_shard(model, ds.shard(i)) for i in range(len(ds))]
        real, pred = (np.concatenate([p[k] for p in parts]) for k in ("real", "predicted"))
        errs = [evaluate_shard(model, ds.shard(i)) for i in range(len(ds))]
        err, still = (np.nanmedian(np.concatenate([e[k] for e in errs]), 0) for k in ("center_err", "center_err_static"))
        lines.append(f"| {name} | {np.median(real):.1f} / {np.percentile(real, 95):.1f} | "
                     f"{np.median(pred):.1f} / {np.percentile(pred, 95):.1f} | "
                     + " / ".join(f"{err[t]:.0f} ({still[t]:.0f})" for t in (1, 4, 16))
                     + f" | {float(model.force.gravity.detach()):.3f} |")
    return lines


if __name__ == "__main__":
    main()
