"""The N-body job on its small default: data -> train -> evaluate -> plan -> pictures (REBOUND).

    make demo-nbody        # or: .venv/bin/python scripts/demo_nbody.py [--scale 0.25] [--epochs 150] [--out out/demo_nbody]

Generates a quarter-size N-body set with the real REBOUND simulator, trains the NFF with the default
config (models/nbody/config.json) for a few minutes, then writes the Table 1 metrics, initial-state
recovery by backward integration, the learned-vs-Newton force plot and true-vs-predicted orbits, and
scores the shipped default checkpoint (models/nbody/nff.pt, trained on the full set) on the same data.
"""
from __future__ import annotations

import argparse
import dataclasses
import shutil
import time
from pathlib import Path

import torch

from nff_vision.cli.common import report
from nff_vision.core.checkpoint import load_model
from nff_vision.domains.nbody import api
from nff_vision.domains.nbody.data import load_trajectories
from nff_vision.domains.nbody.generate import generate
from nff_vision.domains.nbody.plots import plot_field, plot_rollouts
from nff_vision.io import write_json
from nff_vision.runtime import configure

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scale", type=float, default=0.25, help="fraction of the paper's N-body set sizes")
    ap.add_argument("--epochs", type=int, default=300)
    ap.add_argument("--out", default="out/demo_nbody")
    a = ap.parse_args(argv)
    out = Path(a.out)
    data, run = out / "data", out / "run"
    t0 = time.perf_counter()
    print(f"[1/5] generating N-body data with REBOUND (scale {a.scale}) -> {data}")
    generate(data, workers=2, scale=a.scale)
    print(f"[2/5] training the NFF for {a.epochs} epochs -> {run}")
    shutil.rmtree(run, ignore_errors=True)  # a demo trains from scratch; the data above is reused
    exp = api.load_experiment(ROOT / "models/nbody/config.json")
    exp = dataclasses.replace(exp, train=dataclasses.replace(exp.train, epochs=a.epochs, batch_size=512,
                                                             checkpoint_every=25, max_minutes=0.0))
    ckpt = api.train(data, run, exp)
    print("[3/5] evaluating (Table 1 columns)")
    report(api.evaluate(ckpt, data), str(out / "metrics.json"), ("rmse", "fpe", "pce", "r"))
    shipped = ROOT / "models/nbody/nff.pt"
    if shipped.exists():
        print(f"      the shipped default {shipped.relative_to(ROOT)} on the same held-out data:")
        report(api.evaluate(shipped, data), str(out / "metrics_default.json"), ("rmse", "fpe", "pce", "r"))
    print("[4/5] planning: initial states from the state after 50 steps, by backward integration")
    report(api.plan(ckpt, data), str(out / "plan.json"), ("mse", "wall_s"))
    print("[5/5] pictures")
    field = api.newton_field(ckpt)
    plot_field(field, out / "field.png")
    write_json(out / "field.json", field)
    within = load_trajectories(data / "within.npz")
    within = within.select(slice(0, None, max(1, len(within) // 4)))  # one of each system type
    for path, name in ((ckpt, "rollouts.png"), (shipped, "rollouts_default.png")):
        if path.exists():
            with torch.no_grad():
                pred = load_model(path).simulate(within)[0]
            plot_rollouts(within.q, pred, within.valid, out / name,
                          title=f"within [0,3T], {path.name}: truth (solid) vs NFF (dashed)")
    print(f"\ndone in {time.perf_counter() - t0:.0f} s. Outputs in {out}/:")
    for name in ("metrics.json", "metrics_default.json", "plan.json", "field.png", "field.json", "rollouts.png", "rollouts_default.png", "run/model.pt"):
        print(f"  {out / name}")


if __name__ == "__main__":
    main()
