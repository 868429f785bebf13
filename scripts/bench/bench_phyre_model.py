"""PHYRE model cost, as ratios measured in one run: sparse vs dense mask encoder on real PHYRE masks, and
scoring K candidate actions of a task the way ``nff phyre plan`` does (placement, batched NFF rollout,
analytic scorer, classifier), stage by stage, against the real simulator's ``simulate_action`` with images
for the same actions. ``--integrators`` also times the NFF rollout under test-time integrators other than the
checkpoint's, with how far their predicted centres move from the checkpoint integrator's (accuracy against
the real simulator: ``nff phyre evaluate --integrator``).

    .venv/bin/python scripts/bench/bench_phyre_model.py --data data/generated/phyre/ball_cross_template_fold1
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import time

import numpy as np
import torch

from nff_vision.core.checkpoint import load_model
from nff_vision.core.integrate import IntegratorConfig
from nff_vision.core.registry import create_model
from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.domains.phyre.dataset import PhyreDataset, action_cache
from nff_vision.domains.phyre.devbench import with_overrides
from nff_vision.domains.phyre.api import predict_states
from nff_vision.domains.phyre.goal import goal_gap, goal_score
from nff_vision.domains.phyre.states import BankBuilder, candidate_states, is_movable, shard_states
from nff_vision.vision.encoder import MaskEncoder
from nff_vision.runtime import configure


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--data", required=True)
    p.add_argument("--shards", type=int, default=10, help="shards whose masks feed the encoder benchmark")
    p.add_argument("--candidates", type=int, default=1000)
    p.add_argument("--ckpt", default=None, help="a trained NFF checkpoint (default: a fresh model; same cost)")
    p.add_argument("--classifier", default=None, help="a trained classifier (default: a fresh one; same cost)")
    p.add_argument("--tasks", default="00000:001,00013:011", help="tasks whose candidates are scored")
    p.add_argument("--integrators", default="verlet:0.05",
                   help="comma-separated METHOD:STEP test-time integrators timed beside the checkpoint's ('' = none)")
    p.add_argument("--set", nargs="*", default=[], metavar="model.KEY=VALUE",
                   help="also time the NFF rollout with these test-time changes to its model config (the strict "
                        "override path of `nff phyre devbench --set`), against the checkpoint's, e.g. "
                        "model.speculative_margin=0.06 model.impulse_manifold=true")
    p.add_argument("--project", action="store_true",
                   help="also time the NFF rollout with the non-penetration projection switched on, against it "
                        "off (as --set model.project_contacts=true, timed both ways)")
    args = p.parse_args()
    alternatives = [IntegratorConfig.parse(x) for x in args.integrators.split(",") if x]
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

    model = (load_model(args.ckpt) if args.ckpt else create_model("phyre_nff", {})).eval()
    clf = (load_model(args.classifier) if args.classifier else create_model("phyre_classifier", {})).eval()
    try:  # a wrong key or value fails here, by name, before anything is timed
        with_overrides(copy.deepcopy(model), args.set)
    except (KeyError, ValueError) as e:
        raise SystemExit(f"--set: {e.args[0]}") from None
    with PhyreWorker() as w:
        cache = action_cache(w)[: args.candidates]
        for task in args.tasks.split(","):
            score_one_task(w, model, clf, task, cache, alternatives, args.project, args.set)


def score_one_task(w, model, clf, task: str, cache: np.ndarray, alternatives=(), project: bool = False,
                   overrides: list[str] = ()) -> None:
    """Every stage of scoring the candidates of one task (as ``nff phyre plan`` does) against the real
    simulator's ``simulate_action`` with images for the same candidates; then the NFF rollout under each
    test-time change asked for (``alternatives`` integrators, ``project``, ``overrides``)."""
    K = len(cache)
    handle, _, _ = w.init([task])
    t0 = time.perf_counter()
    scene = w.candidates(handle, 0, cache)
    t_place = time.perf_counter() - t0
    bank = BankBuilder()
    st = candidate_states(scene, bank, task)
    V = len(st["index"])
    t0 = time.perf_counter()
    pred = predict_states(model, st, bank, 17, batch=500)
    t_nff = time.perf_counter() - t0
    b = bank.build()
    t0 = time.perf_counter()
    goal_score(goal_gap(b, st["obj_id"], st["color"][0], pred["com"], pred["rotation"]))
    t_goal = time.perf_counter() - t0
    clf.attach(b)
    t0 = time.perf_counter()
    clf.predict(torch.from_numpy(st["obj_id"]), torch.from_numpy(st["color"].astype(np.int64)),
                torch.from_numpy(pred["com"]).float(), torch.from_numpy(pred["rotation"]).float())
    t_clf = time.perf_counter() - t0
    t0 = time.perf_counter()
    roll = w.simulate(handle, 0, cache, need_images=True)
    t_sim = time.perf_counter() - t0
    per = lambda t: t / K * 1e3  # noqa: E731 - ms per candidate (invalid ones included, as for the simulator)
    total = t_place + t_nff + t_goal + t_clf
    print(f"task {task}: {K} candidates ({V} valid, {len(st['obj_id'][0])} objects), 17 frames, ms / candidate:")
    print(f"  placement (phyre's validity checks, no simulation)  {per(t_place):6.2f}")
    print(f"  {'NFF batched rollout (' + model.integrator.method + ' ' + str(model.integrator.step_size) + ' s)':<52}"
          f"{per(t_nff):6.2f}")
    print(f"  analytic goal scorer                               {per(t_goal):6.2f}")
    print(f"  classifier (frames + attention)                    {per(t_clf):6.2f}")
    print(f"  real phyre simulate_action with images             {per(t_sim):6.2f}  "
          f"({int((roll.statuses != 0).sum())} valid)")
    print(f"  NFF rollout / simulator = {t_nff / t_sim:.1f}x; all scoring (both scorers) / simulator = "
          f"{total / t_sim:.1f}x   (target: <= 3x)")
    own = model.integrator
    for integ in alternatives:  # the same weights and candidates, another test-time integrator
        model.integrator = integ
        t0 = time.perf_counter()
        alt = predict_states(model, st, bank, 17, batch=500, allow_nonfinite=True)
        t_alt = time.perf_counter() - t0
        dyn = is_movable(st["color"])  # [K, N] objects that move
        gap = np.linalg.norm(alt["com"] - pred["com"], axis=-1)[:, -1]  # [K, N] px at the last frame
        moved = gap[alt["finite"][:, None] & dyn].mean()
        print(f"  NFF rollout with {integ.method} {integ.step_size} s: {per(t_alt):6.2f} ms / candidate, "
              f"{t_nff / t_alt:.2f}x faster than {own.method} {own.step_size} s; {t_alt / t_sim:.1f}x the simulator; "
              f"all scoring {(total - t_nff + t_alt) / t_sim:.1f}x; final centres of moving objects moved {moved:.1f} px on average")
    model.integrator = own
    if project:  # the same weights and candidates, with and without non-penetration, best of two each
        own_cfg, times = model.force.cfg, {}
        for flag in (False, True):
            model.force.cfg = dataclasses.replace(own_cfg, project_contacts=flag)
            times[flag] = best_of(lambda: predict_states(model, st, bank, 17, batch=500, allow_nonfinite=True), 2)
        model.force.cfg = own_cfg
        on, off = times[True], times[False]
        print(f"  NFF rollout with the projection {per(on):6.2f} ms / candidate, without {per(off):6.2f}: "
              f"{on / off:.2f}x; with it {on / t_sim:.1f}x the simulator")
    if overrides:  # the same weights and candidates, as trained and changed (a copy), best of two each
        times, com = [], []
        for m in (model, with_overrides(copy.deepcopy(model), list(overrides))):
            times.append(best_of(lambda: com.append(
                predict_states(m, st, bank, 17, batch=500, allow_nonfinite=True)["com"]), 2))  # noqa: B023
        moved = np.nanmean(np.linalg.norm(com[-1] - com[0], axis=-1)[:, -1][is_movable(st["color"])])
        print(f"  NFF rollout with {' '.join(overrides)}: {per(times[1]):6.2f} ms / candidate, as trained "
              f"{per(times[0]):6.2f}: {times[1] / times[0]:.2f}x; {times[1] / t_sim:.1f}x the simulator; "
              f"final centres of movable objects moved {moved:.1f} px on average")


if __name__ == "__main__":
    main()
