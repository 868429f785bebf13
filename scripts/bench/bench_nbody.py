"""N-body speed, measured in one run: training segments/s (one process with all threads, one thread, and
data-parallel processes of one thread each), rollout trajectories/s, and the ratio of our vectorised force
field to a straightforward per-pair loop over the same weights.

    .venv/bin/python scripts/bench/bench_nbody.py [--data data/nbody] [--json out/bench_nbody.json]

Every number is printed with the setting that produced it; ratios compare runs made here, now.
"""
from __future__ import annotations

import argparse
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
    a = ap.parse_args()
    res: dict = {"machine": f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} threads",
                 "torch": torch.__version__}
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
    if a.json:
        write_json(a.json, res)
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
