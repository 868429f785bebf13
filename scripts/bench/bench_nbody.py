"""N-body speed, measured in one run: training segments/s (one process with all threads, one thread, and
data-parallel processes of one thread each), rollout trajectories/s, the ratio of our vectorised force
field to a straightforward per-pair loop over the same weights, and (with ``--official``) the shipped
checkpoint's within and cross rollouts and cross planning beside the official implementation's, on the
same trajectories and thread.

    .venv/bin/python scripts/bench/bench_nbody.py [--data data/nbody] [--json out/bench_nbody.json]
    .venv/bin/python scripts/bench/bench_nbody.py --side-only --official DIR [--ckpt models/nbody/nff.pt] \
        [--integrator adaptive:1e-5:own] [--section nbody-vs-official]

``DIR`` is a checkout of lishiqianhugh/NeuralForceField (commit 3882136); its ``nbody/models/nff.py`` is
imported and run as its ``test.py`` and ``planning.py`` run it (torchdiffeq, Euler at the README's step 0.005), with random
weights of the paper's size: a rollout's cost does not depend on the weights' values.

Every number is printed with the setting that produced it; ratios compare runs made here, now.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import platform
import time

import torch

from nff_vision.core import TrainConfig, create_model, segments
from nff_vision.core.budget import parallel_seconds_per_step, seconds_per_step
from nff_vision.domains.nbody.data import load_trajectories
from nff_vision.domains.nbody.model import interaction_mask
from nff_vision.io import write_json
from nff_vision.runtime import configure


class LoopForce(torch.nn.Module):
    """The same field computed the obvious way: a Python loop over (query, source) pairs, branch per pair."""

    def __init__(self, field):
        super().__init__()
        self.field = field

    def forward(self, q, qd, ctx):
        m, valid = ctx["mass"], ctx["movable"] > 0
        B, N = m.shape
        out = []
        for i in range(N):
            acc = q.new_zeros(B, self.field.out.in_features)
            for j in range(N):
                if i == j:
                    continue
                pair = torch.cat([m[:, i:i + 1], q[:, i] - q[:, j]], -1)
                h = self.field.branch(m[:, j:j + 1]) * self.field.trunk(pair)
                acc = acc + h * (valid[:, i] & valid[:, j])[:, None]
            out.append(self.field.out(acc))
        return torch.stack(out, 1)


def timed(fn, reps: int) -> float:
    fn()  # warm-up
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps


def load_official(root: str):
    """The official implementation's N-body model module, imported from its checkout ``root``."""
    import importlib.util
    from pathlib import Path

    path = Path(root) / "nbody" / "models" / "nff.py"
    if not path.is_file():
        raise SystemExit(f"--official: {path} does not exist (a checkout of lishiqianhugh/NeuralForceField)")
    spec = importlib.util.spec_from_file_location("official_nbody_nff", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def official_state(traj) -> torch.Tensor:
    """``[S, N, 7]`` the official model's state (mass, position, velocity) at frame 0; padding has mass 0."""
    m = traj.ctx["mass"] * (traj.ctx["movable"] > 0)
    return torch.cat([m[..., None], traj.q[:, 0], traj.qd[:, 0]], -1).float()


# the side-by-side workloads: (name, split, frames, backward): Table 1's within [0,3T] and cross rollouts, and
# Table 3's cross planning (the state at step 50 integrated back to t = 0)
WORKLOADS = (("within rollouts", "within", 150, False), ("cross rollouts", "cross", 150, False),
             ("cross planning", "cross", 50, True))


def integrator_spec(i: dict) -> str:
    """The ``--integrator`` spelling of a saved integrator dict (``adaptive:1e-05:own``, ``verlet:0.1``)."""
    if i["method"] != "adaptive":
        return f"{i['method']}:{i['step_size']:g}"
    return f"adaptive:{i['tol']:g}" + (":own" if i.get("norm") == "own" else "")


def official_seconds(ode, traj, frames: int, backward: bool, batch: int) -> float:
    """Wall seconds of the official model's rollouts of ``traj``, ``batch`` at a time, on its own time grid
    (test.py's ``linspace(0, 0.1 T, T)``, flipped and started from frame ``T - 1`` as planning.py does)."""
    times = torch.linspace(0, frames * 0.1, frames)
    t0 = time.perf_counter()
    with torch.no_grad():
        for i in range(0, len(traj), batch):
            part = traj.select(slice(i, i + batch))
            if backward:
                part = dataclasses.replace(part, q=part.q[:, frames - 1:frames], qd=part.qd[:, frames - 1:frames])
            ode(official_state(part), torch.flip(times, [0]) if backward else times)
    return time.perf_counter() - t0


def our_seconds(model, traj, frames: int, backward: bool, batch: int) -> tuple[float, float]:
    """Wall seconds of our rollouts (or backward recoveries, ``nbody.api.backward_plan``) of ``traj`` and the
    force evaluations per frame."""
    from nff_vision.core import runner
    from nff_vision.domains.nbody.api import backward_plan

    t0 = time.perf_counter()
    if backward:
        nfe = 0.0
        for i in range(0, len(traj), batch):
            backward_plan(model, traj.select(slice(i, i + batch)), frames - 1)
            nfe += model.last_nfe
        nfe /= -(-len(traj) // batch) * (frames - 1)
    else:
        with torch.no_grad():
            _, nfe = runner.rollout(model, traj, frames, batch)
    return time.perf_counter() - t0, nfe


def side_by_side(a, res: dict) -> None:
    """``WORKLOADS`` on the first ``a.side_n`` trajectories of each split, ``a.side_batch`` at a time: the
    checkpoint with its test-time integrator (and each ``--integrator``) against the official implementation
    at Euler ``a.official_step``, one after the other in this process, on this thread count."""
    from nff_vision.core.checkpoint import load_model, read_checkpoint
    from nff_vision.core.integrate import IntegratorConfig
    from nff_vision.report import machine, publish

    official = load_official(a.official)
    torch.manual_seed(0)
    ode = official.NeuralODE(official.ODEFunc(official.ForceFieldPredictor(3, 7, 256)), a.official_step,
                             method="euler")
    specs = [None, *a.integrator]
    models = {spec: load_model(a.ckpt, integrator=IntegratorConfig.parse(spec) if spec else None, domain="nbody")
              for spec in specs}
    own = read_checkpoint(a.ckpt).get("test_integrator")
    names = {spec: spec or (f"{integrator_spec(own)} (the checkpoint's)" if own else "the checkpoint's") for spec in specs}
    threads = torch.get_num_threads()
    print(f"\nside by side with the official implementation ({a.side_n} trajectories per workload, batches of "
          f"{a.side_batch} (official {a.official_batch}), {threads} thread(s), no grad, fp32):")
    rows = []
    for work, split, frames, backward in WORKLOADS:
        traj = load_trajectories(f"{a.data}/{split}.npz").truncate(frames).select(slice(0, a.side_n))
        t_off = official_seconds(ode, traj, frames, backward, a.official_batch)
        res[f"seconds[{work}, official]"] = t_off
        print(f"  {work}: official, euler {a.official_step}: {t_off:8.1f} s")
        for spec in specs:
            sec, nfe = our_seconds(models[spec], traj, frames, backward, a.side_batch)
            key = f"{work}, {names[spec]}"
            res[f"seconds[{key}]"], res[f"evaluations_per_frame[{key}]"] = sec, nfe
            res[f"speedup_vs_official[{key}]"] = t_off / sec
            print(f"  {work}: ours, {names[spec]:<34} {sec:8.1f} s  {nfe:5.1f} evaluations/frame  "
                  f"{t_off / sec:6.1f}x official")
            rows.append(f"| {work} | {names[spec]} | {nfe:.1f} | {sec:.1f} | {t_off:.1f} | {t_off / sec:.1f}× |")
    if a.section:
        cmd = " ".join(["python scripts/bench/bench_nbody.py --side-only --official DIR --ckpt", a.ckpt,
                        *(f"--integrator {s}" for s in a.integrator), f"--side-n {a.side_n} --section {a.section}"])
        publish(a.results, a.section, [
            f"Produced {datetime.date.today().isoformat()} on {machine()} by `{cmd}` (DIR: a checkout of "
            "lishiqianhugh/NeuralForceField at 3882136, its `nbody/models/nff.py` run as its `test.py` and "
            f"`planning.py` run it, Euler {a.official_step}, 20 evaluations per frame; {a.side_n} trajectories per "
            f"workload, batches of {a.side_batch} (official: {a.official_batch}, its README's), {threads} thread(s), both sides one after the other in one "
            "process; the ratio is of this run):", "",
            "| workload | our integrator | our evaluations / frame | our s | official s | speed-up |",
            "| --- | --- | --- | --- | --- | --- |", *rows])


def throughput(a, res: dict) -> None:
    """Training segments/s per setting, data parallel, rollouts of a fresh field, vectorised vs loop."""
    train = load_trajectories(f"{a.data}/train.npz")
    segs = segments(train, 5)
    print(f"{len(train)} training trajectories -> {len(segs)} five-frame segments; batch {a.batch}")

    settings = {"verlet-bf16": ("verlet 0.1, bf16", "verlet", 0.1, True),
                "verlet-fp32": ("verlet 0.1, fp32", "verlet", 0.1, False),
                "rk4-bf16": ("rk4 0.1, bf16", "rk4", 0.1, True),
                "euler-bf16": ("euler 1e-3 (paper), bf16", "euler", 1e-3, True)}
    print("\ntraining (forward + backward + Adam; median step, core.budget.seconds_per_step as below):")
    for key in a.settings.split(","):
        if key not in settings:
            raise SystemExit(f"--settings: unknown {key!r}; choose from {','.join(settings)}")
        name, method, h, bf16 = settings[key]
        torch.manual_seed(0)
        model = create_model("nbody_nff", {"integrator": {"method": method, "step_size": h}})
        cfg = TrainConfig(batch_size=a.batch, autocast_bf16=bf16)
        reps = a.reps if h >= 0.01 else 1
        sec = seconds_per_step(model, train, cfg, reps)
        rate = cfg.batch_size / sec
        res[f"train_segments_per_s[{name}]"] = rate
        epoch = len(segs) / rate
        res[f"epoch_s[{name}]"] = epoch
        print(f"  {name:<26} {rate:9.0f} segments/s   epoch {epoch:7.2f} s   5000 epochs {5000 * epoch / 3600:6.2f} h")

    print(f"\ndata parallel (verlet 0.1, bf16, Adam; the batch of {a.batch} split over processes, gradients averaged):")
    torch.manual_seed(0)
    model = create_model("nbody_nff", {"integrator": {"method": "verlet", "step_size": 0.1}})
    cfg = TrainConfig(batch_size=a.batch, autocast_bf16=True)
    threads = torch.get_num_threads()
    rates = {f"1 process, {threads} threads": a.batch / seconds_per_step(model, train, cfg, a.reps)}
    torch.set_num_threads(1)
    rates["1 process, 1 thread"] = a.batch / seconds_per_step(model, train, cfg, a.reps)
    torch.set_num_threads(threads)
    rates[f"{a.procs} processes, 1 thread each"] = a.batch / parallel_seconds_per_step(a.procs, model, train, cfg, a.reps)
    for name, rate in rates.items():
        res[f"train_segments_per_s[{name}]"] = rate
        print(f"  {name:<28} {rate:9.0f} segments/s   5000 epochs {5000 * len(segs) / rate / 3600:6.2f} h")
    speedup = rates[f"{a.procs} processes, 1 thread each"] / rates[f"1 process, {threads} threads"]
    res["data_parallel_speedup_vs_threads"] = speedup
    print(f"  {a.procs} processes vs 1 process of {threads} threads: {speedup:.2f}x")

    print("\nrollout from the initial state (no grad, fp32, verlet 0.1):")
    torch.manual_seed(0)
    model = create_model("nbody_nff", {"integrator": {"method": "verlet", "step_size": 0.1}}).eval()
    for split, frames in (("within", 50), ("cross", 150)):
        traj = load_trajectories(f"{a.data}/{split}.npz").truncate(frames)
        with torch.no_grad():
            sec = timed(lambda: model.simulate(traj), max(1, a.reps // 2))
        res[f"rollout_traj_per_s[{split},{frames}]"] = len(traj) / sec
        print(f"  {split:<7} {frames:4d} frames, {traj.q.shape[2]:2d} slots: {len(traj) / sec:9.1f} trajectories/s")

    print("\nvectorised field vs per-pair loop (same weights, one force evaluation, fp32):")
    loop = LoopForce(model.force.field)
    for split in ("train", "cross"):
        traj = load_trajectories(f"{a.data}/{split}.npz")
        q, qd, ctx = traj.q[:, 0], traj.qd[:, 0], traj.ctx
        with torch.no_grad():
            fv, fl = model.force(q, qd, ctx), loop(q, qd, ctx)
            mask = traj.valid[..., None]
            assert torch.allclose(fv * mask, fl * mask, atol=1e-4), "loop and vectorised fields disagree"
            tv = timed(lambda: model.force(q, qd, ctx), a.reps * 4)
            tl = timed(lambda: loop(q, qd, ctx), a.reps * 4)
        pairs = int(interaction_mask(traj.valid).sum())
        res[f"field_speedup_vs_loop[{split}]"] = tl / tv
        print(f"  {split:<6} {len(traj)} scenes, {pairs} pairs: vectorised {tv * 1e3:7.2f} ms, loop {tl * 1e3:7.2f} ms,"
              f" ratio {tl / tv:5.1f}x")


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="data/nbody")
    ap.add_argument("--batch", type=int, default=2250)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--settings", default="verlet-bf16,verlet-fp32,rk4-bf16,euler-bf16",
                    help="training settings to time (euler-bf16, the paper's, takes minutes and ~15 GB)")
    ap.add_argument("--procs", type=int, default=2, help="processes of the data-parallel measurement")
    ap.add_argument("--json", default=None)
    ap.add_argument("--official", default=None, metavar="DIR",
                    help="a checkout of lishiqianhugh/NeuralForceField: time cross rollouts side by side with it")
    ap.add_argument("--ckpt", default="models/nbody/nff.pt", help="the checkpoint timed beside the official code")
    ap.add_argument("--integrator", action="append", default=[], metavar="METHOD[:STEP]",
                    help="also time the checkpoint under this test-time integrator (repeatable)")
    ap.add_argument("--official-step", type=float, default=0.005, help="the official Euler step (the paper's 0.005)")
    ap.add_argument("--side-n", type=int, default=50, help="cross trajectories of the side-by-side timing")
    ap.add_argument("--side-batch", type=int, default=64,
                    help="our trajectories per rollout batch (our evaluation's, nbody DOMAIN.rollout_batch)")
    ap.add_argument("--official-batch", type=int, default=200, help="the official test.py's --batch_size (its README's)")
    ap.add_argument("--side-only", action="store_true", help="time only the side-by-side rollouts (needs --official)")
    ap.add_argument("--section", default="", help="docs/RESULTS.md markers the side-by-side table goes between")
    ap.add_argument("--results", default="docs/RESULTS.md", help="the file --section writes into")
    a = ap.parse_args()
    if a.side_only and not a.official:
        raise SystemExit("--side-only needs --official DIR")
    res: dict = {"machine": f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} threads",
                 "torch": torch.__version__}
    if not a.side_only:
        throughput(a, res)
    if a.official:
        side_by_side(a, res)
    if a.json:
        write_json(a.json, res)
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
