"""I-PHYRE speed, measured in one run: training segments/s of the shipped config, the same step with every
object pair through the DeepONet (the official implementation evaluates all pairs and gates the force by
contact afterwards; here: a contact margin wider than the canvas), the same step under other integrators
(``--integrators``: the paper's Euler 0.005 s beside the shipped one), the trainer's whole step in one process
(all threads, one thread) and data-parallel over ``--procs`` processes, the same step in the other precision
(bf16 autocast on or off: emulated bf16 is many times slower on CPUs without it), and planning rollouts per
second.

    .venv/bin/python scripts/bench/bench_iphyre.py [--data data/generated/iphyre] [--json out/bench_iphyre.json]

Extrapolates the paper's 3000 epochs (100 plays, every frame transition once per epoch) from the measured
rate. Ratios compare runs made here, now.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import torch

from nff_vision.config import to_dict
from nff_vision.core import create_model, segments
from nff_vision.core.budget import parallel_seconds_per_step, seconds_per_step
from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.core.integrate import IntegratorConfig
from nff_vision.core.train import native_bf16_cpu
from nff_vision.domains.iphyre import plan as P
from nff_vision.domains.iphyre.api import dynamic_loss, load_experiment
from nff_vision.domains.iphyre.data import load_trajectories
from nff_vision.domains.iphyre.simulate import eliminable_centres
from nff_vision.io import write_json
from nff_vision.runtime import configure


def step_time(model, batch, cfg, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats + 1):  # the first call warms up
        t0 = time.perf_counter()
        loss = dynamic_loss(model, batch, cfg)
        loss.backward()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="data/generated/iphyre")
    ap.add_argument("--config", default="models/iphyre/config.json")
    ap.add_argument("--ckpt", default="models/iphyre/nff.pt", help="weights to time (contacts depend on them)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--game", default="noisy_hinder")
    ap.add_argument("--procs", type=int, default=2, help="processes of the data-parallel measurement")
    ap.add_argument("--integrators", default="euler:0.005,euler:0.01,verlet:0.02,verlet:0.05",
                    help="METHOD:STEP list timed on the same batch and weights (the first is the reference)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    integrators = [IntegratorConfig.parse(s) for s in a.integrators.split(",") if s]
    exp = load_experiment(a.config)
    tr = load_trajectories(f"{a.data}/train.npz")
    segs = segments(tr, exp.train.segment, exp.train.segment_stride)
    idx = torch.randperm(len(segs), generator=torch.Generator().manual_seed(0))[:exp.train.batch_size]
    batch = segs.select(idx).compact()
    torch.manual_seed(0)
    ours = create_model(exp.model, exp.model_config)
    if a.ckpt and Path(a.ckpt).exists():
        ours.load_state_dict(read_checkpoint(a.ckpt)["state_dict"])
    dense = create_model(exp.model, {**exp.model_config, "contact_margin": 10.0})
    dense.load_state_dict(ours.state_dict())
    t_ours = step_time(ours, batch, exp.train, a.repeats)
    t_dense = step_time(dense, batch, exp.train, a.repeats)
    flipped = dataclasses.replace(exp.train, autocast_bf16=not exp.train.autocast_bf16)  # the other precision
    t_flip = step_time(ours, batch, flipped, a.repeats)
    per_epoch = t_ours * len(segs) / len(batch)
    shipped = exp.model_config["integrator"]
    res = {"integrator": f"{shipped['method']}:{shipped['step_size']:g}", "segments_per_epoch": len(segs),
           "batch": len(batch), "train_step_s": t_ours,
           "train_segments_per_s": len(batch) / t_ours, "all_pairs_step_s": t_dense,
           "speedup_vs_all_pairs": t_dense / t_ours, "epoch_s": per_epoch, "paper_3000_epochs_h": 3000 * per_epoch / 3600,
           "native_bf16_cpu": native_bf16_cpu(), f"precision_step_s[autocast_bf16={flipped.autocast_bf16}]": t_flip,
           "other_precision_vs_config": t_flip / t_ours}
    ref = None
    for integ in integrators:  # the same batch and weights, only the integrator differs
        spec = f"{integ.method}:{integ.step_size:g}"
        alt = create_model(exp.model, {**exp.model_config, "integrator": to_dict(integ)})
        alt.load_state_dict(ours.state_dict())
        t = step_time(alt, batch, exp.train, a.repeats)
        ref = t if ref is None else ref
        res[f"train_step_s[{spec}]"] = t
        res[f"speedup_vs_first[{spec}]"] = ref / t
        res[f"paper_3000_epochs_h[{spec}]"] = 3000 * t * len(segs) / len(batch) / 3600
    # the trainer's whole step (Adam included), one process with all threads / one thread / data parallel
    threads, steps = torch.get_num_threads(), math.ceil(len(segs) / exp.train.batch_size)  # steps per epoch
    rates = {f"1 process, {threads} threads": seconds_per_step(ours, tr, exp.train, a.repeats, dynamic_loss)}
    torch.set_num_threads(1)
    rates["1 process, 1 thread"] = seconds_per_step(ours, tr, exp.train, a.repeats, dynamic_loss)
    torch.set_num_threads(threads)
    rates[f"{a.procs} processes, 1 thread each"] = parallel_seconds_per_step(a.procs, ours, tr, exp.train, a.repeats,
                                                                              dynamic_loss)
    for name, sec in rates.items():
        res[f"fit_step_s[{name}]"] = sec
        res[f"paper_3000_epochs_h[{name}]"] = 3000 * steps * sec / 3600
    res["data_parallel_speedup_vs_threads"] = rates[f"1 process, {threads} threads"] / rates[f"{a.procs} processes, 1 thread each"]
    scene = P.initial_scene(a.game)
    rng = np.random.default_rng(0)
    cands = np.stack([P.sample_actions(len(eliminable_centres(a.game)), rng) for _ in range(500)])
    t0 = time.perf_counter()
    P.score(ours, scene, a.game, cands)
    res["plan_500_candidates_s"] = time.perf_counter() - t0
    for k, v in res.items():
        print(f"{k:<44} {v:.4g}" if isinstance(v, float) else f"{k:<44} {v}")
    if a.json:
        write_json(a.json, res)


if __name__ == "__main__":
    main()
