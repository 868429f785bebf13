"""Where the N-body backward-planning error comes from: which pairs, which integrator, which scenarios.

    python scripts/studies/nbody_plan_floor.py --ckpt models/nbody/nff.pt [--data data/nbody] [--results docs/RESULTS.md]

Recovers every scenario's initial state from its true state after 50 steps, as ``nff nbody plan`` does,
with force laws that mix the checkpoint's learned pairs with Newton's exact law (``MixedForce``):

- the learned field with the integrator it trained with, then adaptive;
- the learned central pull with Newton's law between the orbiting bodies, and the other way round;
- Newton's law for every pair (float64: the floor of the metric itself).

Mixed and exact laws integrate adaptively (dopri5), so that what is left is the learned pairs' error, not the
step's. Cross scenarios are split by whether two orbiting bodies come within ``--near`` of each other before
step 50, and the learned pull is compared with Newton's at short range. Written between
``<!-- nbody-floor:begin -->`` and ``<!-- nbody-floor:end -->`` of docs/RESULTS.md.
"""
from __future__ import annotations

import argparse
import datetime
import json
import time
from pathlib import Path

import torch
from tqdm import tqdm

from nff_vision.core.checkpoint import load_model, read_checkpoint
from nff_vision.core.data import Trajectories
from nff_vision.core.dynamics import LearnedSimulator
from nff_vision.core.integrate import IntegratorConfig
from nff_vision.core.metrics import mean_sem
from nff_vision.domains.nbody.api import backward_plan, newton_field
from nff_vision.domains.nbody.data import load_trajectories
from nff_vision.domains.nbody.model import MixedForce, NewtonForce, central_pairs
from nff_vision.io import write_json
from nff_vision.report import machine, publish
from nff_vision.runtime import configure

TARGET = 50  # the state planning starts from, as in `nff nbody plan`
ADAPTIVE = IntegratorConfig(method="adaptive", tol=1e-6)
PROBE_SOURCES = {"orbiting": 0.1, "central": 6.0}  # source masses of the short-range probe (test mass 0.1)


def orbiting_pairs(ctx: dict[str, torch.Tensor]) -> torch.Tensor:
    return ~central_pairs(ctx)


def laws(ckpt: str) -> list[tuple[str, LearnedSimulator, torch.dtype]]:
    """``(label, simulator, dtype)`` of every row: learned, mixed and exact laws (float64 = exact)."""
    step = IntegratorConfig(**read_checkpoint(ckpt)["model_config"]["integrator"])  # not its test-time one
    learned = load_model(ckpt, integrator=step).requires_grad_(False)
    field = learned.force
    sim = lambda force, dtype=torch.float32: (LearnedSimulator(force, 3, ADAPTIVE, "explicit"), dtype)  # noqa: E731
    return [(f"learned, {step.method} {step.step_size:g} (as trained)", learned, torch.float32),
            ("learned, adaptive", *sim(field)),
            ("learned central pull, Newton between orbiting bodies", *sim(MixedForce(field, NewtonForce(), central_pairs))),
            ("Newton central pull, learned between orbiting bodies", *sim(MixedForce(field, NewtonForce(), orbiting_pairs))),
            ("Newton for every pair (float64)", *sim(NewtonForce(), torch.float64))]


def scenario_mse(model, traj: Trajectories, chunk: int = 0) -> torch.Tensor:
    """``[S]`` each scenario's MSE over positions and velocities of its bodies at t = 0 (as `nff nbody plan`).

    dopri5 takes one step for the whole batch; where a near-collision drives it below float precision, the
    batch is halved, and a scenario that fails alone is NaN (counted as diverged). ``chunk`` > 0 solves that
    many scenarios at a time: the exact law's close encounters would otherwise set every scenario's step."""
    if 0 < chunk < len(traj):
        return torch.cat([scenario_mse(model, traj.select(slice(i, i + chunk)))
                          for i in tqdm(range(0, len(traj), chunk), desc="scenarios", leave=False)])
    try:
        q0, qd0 = backward_plan(model, traj, TARGET)
    except AssertionError as e:  # torchdiffeq: "underflow in dt"
        if "underflow" not in str(e):
            raise
        if len(traj) == 1:
            return torch.full((1,), float("nan"), dtype=traj.q.dtype)
        half = len(traj) // 2
        return torch.cat([scenario_mse(model, traj.select(slice(0, half))),
                          scenario_mse(model, traj.select(slice(half, len(traj))))])
    m = traj.valid.to(q0.dtype)
    err = ((q0 - traj.q[:, 0]) ** 2).sum(-1) + ((qd0 - traj.qd[:, 0]) ** 2).sum(-1)  # [S, N]
    return (err * m).sum(1) / (m.sum(1) * 6)


def closest_orbiting(traj: Trajectories, frames: int) -> torch.Tensor:
    """``[S]`` the smallest distance between two orbiting bodies (not the central mass) over ``frames``."""
    q = traj.q[:, :frames]  # [S, T, N, 3]
    ctx = {"mass": traj.ctx["mass"]}
    pairs = orbiting_pairs(ctx) & traj.valid[:, :, None] & traj.valid[:, None, :]
    pairs &= ~torch.eye(pairs.shape[1], dtype=torch.bool)
    d = (q[:, :, :, None] - q[:, :, None]).norm(dim=-1)  # [S, T, N, N]
    return torch.where(pairs[:, None], d, torch.full_like(d, float("inf"))).flatten(1).amin(1)


def stats(mse: torch.Tensor) -> dict[str, float]:
    kept = mse[torch.isfinite(mse)]
    mean, sem = mean_sem(kept) if len(kept) else (float("nan"), float("nan"))
    return {"mse": mean, "mse_sem": sem, "median": float(kept.median()) if len(kept) else float("nan"),
            "n": len(mse), "diverged": int((~torch.isfinite(mse)).sum())}


def measure(ckpt: str, data: str, near: float, done: dict | None = None, json_path: str | None = None) -> dict:
    """Every row's planning errors; rows already in ``done`` (an earlier run's JSON) are kept, not rerun."""
    out: dict = {"ckpt": ckpt, "rows": {}, "encounters": {}}
    trajs = {s: load_trajectories(f"{data}/{s}.npz") for s in ("within", "cross")}
    exact = {s: load_trajectories(f"{data}/{s}.npz", dtype=torch.float64) for s in trajs}
    for s in ("train", "within", "cross"):
        tr = trajs[s] if s in trajs else load_trajectories(f"{data}/{s}.npz")
        frames = min(tr.n_frames, TARGET + 1)
        out["encounters"][s] = {"n": len(tr), "near": int((closest_orbiting(tr, frames) < near).sum()), "frames": frames}
    close = closest_orbiting(trajs["cross"], TARGET + 1) < near
    for label, model, dtype in laws(ckpt):
        if done and label in done.get("rows", {}):
            out["rows"][label] = done["rows"][label]
            continue
        row = {}
        for split in trajs:
            traj = exact[split] if dtype == torch.float64 else trajs[split]
            t0 = time.perf_counter()
            mse = scenario_mse(model, traj, chunk=1 if dtype == torch.float64 else 0)
            row[split] = {**stats(mse), "wall_s": time.perf_counter() - t0}
            if split == "cross":
                row["cross_near"], row["cross_apart"] = stats(mse[close]), stats(mse[~close])
        out["rows"][label] = row
        print(label, {k: round(v["mse"], 4) for k, v in row.items()}, flush=True)
        if json_path:
            write_json(json_path, out)  # a long row is not lost to a later one's failure
    r = torch.tensor([0.2, 0.4, 0.6, 0.9, 1.0, 1.1])
    out["probe"] = {name: ratio(newton_field(ckpt, central=mass, test_mass=0.1, distances=r))
                    for name, mass in PROBE_SOURCES.items()}
    return out


def ratio(probe: dict) -> dict[str, float]:
    """Learned radial pull over Newton's, per distance."""
    return {f"{d:g}": l / n for d, l, n in zip(probe["distance"], probe["learned_radial"], probe["newton"])}


def render(res: dict, cmd: str, near: float) -> list[str]:
    enc = res["encounters"]
    lines = [f"Produced {datetime.date.today().isoformat()} on {machine()} by `{cmd}` (MSE over positions and "
             f"velocities of the state recovered at t = 0 from step {TARGET}, mean ± SEM over scenarios; "
             f"\"near\": two orbiting bodies come within {near:g} of each other before step {TARGET}; "
             f"mixed and exact laws integrated by dopri5 at tolerance {ADAPTIVE.tol:g}):", "",
             f"| force law | within | within median | cross | cross median | cross, near ({enc['cross']['near']}) "
             f"| cross, apart ({enc['cross']['n'] - enc['cross']['near']}) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for label, row in res["rows"].items():
        cell = lambda k: f"{row[k]['mse']:.3f} ± {row[k]['mse_sem']:.3f}"  # noqa: E731
        lines.append(f"| {label} | {cell('within')} | {row['within']['median']:.4f} | {cell('cross')} | "
                     f"{row['cross']['median']:.4f} | {cell('cross_near')} | {cell('cross_apart')} |")
    lines.append("| paper's NFF (Table 3) | 0.067 | — | 0.140 | — | — | — |")
    lines += ["", "Trajectories where two orbiting bodies come within "
              f"{near:g} before step {TARGET}: " + ", ".join(f"{s} {e['near']} of {e['n']}" for s, e in enc.items())
              + f" (training trajectories over their {enc['train']['frames']} frames).", "",
              "Learned pull over Newton's (radial, test mass 0.1 on the +x axis):", "",
              "| source, distance | " + " | ".join(res["probe"]["orbiting"]) + " |",
              "| --- |" + " --- |" * len(res["probe"]["orbiting"])]
    for name, mass in PROBE_SOURCES.items():
        lines.append(f"| {name} body of mass {mass:g} | " + " | ".join(f"{v:.3f}" for v in res["probe"][name].values()) + " |")
    return lines


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", default="models/nbody/nff.pt")
    ap.add_argument("--data", default="data/nbody")
    ap.add_argument("--near", type=float, default=0.4, help="closest approach of two orbiting bodies counted as an encounter")
    ap.add_argument("--json", default="out/results/nbody/plan_floor.json")
    ap.add_argument("--results", default="docs/RESULTS.md", help="\"\" = print only")
    ap.add_argument("--reuse", action="store_true", help="keep the rows already in --json (same --ckpt)")
    ap.add_argument("--section", default="nbody-floor", help="the docs/RESULTS.md markers to write between")
    a = ap.parse_args()
    done = json.loads(Path(a.json).read_text()) if a.reuse and Path(a.json).exists() else None
    if done and done.get("ckpt") != a.ckpt:
        raise SystemExit(f"{a.json} measured {done.get('ckpt')}, not {a.ckpt}: drop --reuse")
    res = measure(a.ckpt, a.data, a.near, done, a.json)
    write_json(a.json, res)
    cmd = f"python scripts/studies/nbody_plan_floor.py --ckpt {a.ckpt}" + (f" --near {a.near:g}" if a.near != 0.4 else "") + (
        f" --json {a.json} --section {a.section}" if a.section != "nbody-floor" else "")
    publish(a.results, a.section, render(res, cmd, a.near))


if __name__ == "__main__":
    main()
