"""How well can a fixed-step solver do with the *exact* 1/r^2 law? (the floor under every learned model)

    .venv/bin/python scripts/studies/nbody_integrator_floor.py [--data data/nbody] [--json out/results/nbody/floor.json]

Integrates Newton's force (float64) with each method from the true initial state of every within and
cross trajectory and scores the rollouts against REBOUND with the Table 1 metrics. Close encounters
between orbiting bodies make a few trajectories chaotic; their errors dominate the means.
"""
from __future__ import annotations

import argparse
import time

import torch

from nff_vision.core.dynamics import LearnedSimulator
from nff_vision.core.integrate import IntegratorConfig
from nff_vision.core.metrics import summarize, trajectory_metrics
from nff_vision.domains.nbody.data import load_trajectories
from nff_vision.domains.nbody.model import NewtonForce
from nff_vision.io import write_json
from nff_vision.runtime import configure

SETTINGS = [("euler", 1e-3), ("euler", 5e-3), ("midpoint", 5e-3), ("rk4", 0.1), ("heun3", 0.1), ("verlet", 0.1)]


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="data/nbody")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    res = {}
    print(f"{'split':<8}{'method':<10}{'step':>8}{'evals/frame':>13}{'RMSE mean':>11}{'median':>9}{'FPE':>8}{'s':>7}")
    for split in ("within", "cross"):
        traj = load_trajectories(f"{a.data}/{split}.npz", dtype=torch.float64)
        for method, h in SETTINGS:
            sim = LearnedSimulator(NewtonForce(), 3, IntegratorConfig(method, h))
            t0 = time.perf_counter()
            with torch.no_grad():
                q, _ = sim.simulate(traj)
            wall = time.perf_counter() - t0
            s = summarize(trajectory_metrics(q, traj.q, traj.valid, traj.length))
            per_frame = sim.last_nfe / (traj.n_frames - 1)
            res[f"{split}/{method}/{h}"] = {**s, "evals_per_frame": per_frame, "wall_s": wall}
            print(f"{split:<8}{method:<10}{h:>8g}{per_frame:>13.0f}{s['rmse']:>11.3f}{s['rmse_median']:>9.4f}"
                  f"{s['fpe']:>8.3f}{wall:>7.1f}")
    if a.json:
        write_json(a.json, res)


if __name__ == "__main__":
    main()
