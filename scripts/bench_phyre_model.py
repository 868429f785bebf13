"""PHYRE model cost, as ratios measured in one run: sparse vs dense mask encoder on real PHYRE masks, and
the vision NFF's batched rollout of K candidate actions of one task against the real simulator's
``simulate_action`` with images for the same actions.

    .venv/bin/python scripts/bench_phyre_model.py --data data/generated/phyre/ball_cross_template_fold1
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from nff_vision.core.checkpoint import load_model
from nff_vision.core.registry import create_model
from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.domains.phyre.dataset import PhyreDataset, action_cache
from nff_vision.domains.phyre.states import BankBuilder, shard_states
from nff_vision.vision.encoder import MaskEncoder


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--data", required=True)
    p.add_argument("--shards", type=int, default=10, help="shards whose masks feed the encoder benchmark")
    p.add_argument("--candidates", type=int, default=1000)
    p.add_argument("--ckpt", default=None, help="a trained checkpoint (default: a fresh model; same cost)")
    args = p.parse_args()
    torch.manual_seed(0)
    ds = PhyreDataset(args.data)
    bank = BankBuilder()
    for i in range(min(args.shards, len(ds))):
        shard_states(ds.shard(i), bank)
    b = bank.build()
    masks = b.subset(torch.arange(len(b)))
    enc = MaskEncoder(backend="sparse").eval()
    with torch.no_grad():
        t_sparse = best_of(lambda: enc(masks, "sparse"))
        t_dense = best_of(lambda: enc(masks, "dense"), repeat=1)
    print(f"encoder, {len(b)} real PHYRE object masks ({len(masks.coords)} pixels) on 512x512 canvases:")
    print(f"  sparse {t_sparse * 1e3:.1f} ms, dense {t_dense * 1e3:.1f} ms  ->  dense / sparse = {t_dense / t_sparse:.1f}x")

    shard = ds.shard(0)
    K = args.candidates
    model = (load_model(args.ckpt) if args.ckpt else create_model("phyre_nff", {})).eval()
    bank2 = BankBuilder()
    st = shard_states(shard, bank2)
    model.attach(bank2.build())
    rep = np.arange(K) % len(st["q"])
    q0 = torch.from_numpy(st["q"][rep, 0]).float()
    q0[:, -1, 0] = torch.rand(K) * 0.8 + 0.1  # candidates differ in where the ball is placed
    ctx = {"obj_id": torch.from_numpy(st["obj_id"][rep]), "color": torch.from_numpy(st["color"][rep].astype(np.int64)),
           "theta0": torch.from_numpy(st["theta0"][rep]).float(),
           "movable": torch.from_numpy(~np.isin(st["color"][rep], (4, 6))).float()}
    times = torch.arange(17, dtype=torch.float32)
    with torch.no_grad():
        t_model = best_of(lambda: model.rollout(q0, torch.zeros_like(q0), ctx, times), repeat=1)
    with PhyreWorker() as w:
        handle, _, _ = w.init([shard.task])
        acts = action_cache(w)[:K]
        t0 = time.perf_counter()
        roll = w.simulate(handle, 0, acts, need_images=True)
        t_sim = time.perf_counter() - t0
    valid = int((roll.statuses != 0).sum())
    print(f"task {shard.task}: {K} candidate rollouts of 17 frames")
    print(f"  NFF (batched, {model.integrator.method} step {model.integrator.step_size}, state only) "
          f"{t_model / K * 1e3:.2f} ms / candidate")
    print(f"  real phyre simulate_action with images: {t_sim / K * 1e3:.2f} ms / candidate ({valid} valid)")
    print(f"  NFF / simulator = {t_model / t_sim:.1f}x   (target: <= 3x)")


if __name__ == "__main__":
    main()
