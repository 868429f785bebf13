"""PHYRE vision-NFF recipes side by side on the same rollouts: centre error, mask IoU and diverged share over
time, within-template (the held-out tasks that every run's training held out) and cross-template (the test
templates), with each run's integrator, friction law, epochs and training wall time. Written between
``<!-- phyre-ablation:begin -->`` and ``<!-- phyre-ablation:end -->`` of docs/RESULTS.md.

    python scripts/results/phyre_ablation.py --run "shipped=models/phyre/nff.pt" --run "verlet=runs/x/model.pt" \
        --data data/generated/phyre/fold1_a10 --test-data data/generated/phyre/fold1_test_a10

Every row is evaluated here, now, by ``nff_vision.domains.phyre.api.evaluate``.
"""
from __future__ import annotations

import datetime

import numpy as np

from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.domains.phyre import api
from nff_vision.domains.phyre.dataset import PhyreDataset
from nff_vision.io import read_json, write_json
from nff_vision.report import ablation_command, ablation_parser, epochs_run, machine, named_runs, publish
from nff_vision.runtime import configure

FRAMES = (1, 4, 16)  # seconds after the ball is placed


def common_held_out(ckpts: list[str], ds: PhyreDataset) -> list[int]:
    """Shards of ``ds`` whose tasks every checkpoint's training held out (none of the runs saw them)."""
    sets = [set(api.held_out_shards(c, ds)) for c in ckpts]
    common = sorted(set.intersection(*sets))
    if not common:
        raise ValueError(f"the runs {ckpts} hold out no task in common in {ds.root}")
    return common


def recipe(ck: dict) -> str:
    """Integrator, friction law, contact bound and loss of a run."""
    mc, tc = ck["model_config"], ck.get("train_config", {})
    bound = f", contacts ≤ {mc['accel_max']:g}" if mc.get("accel_max") else ""
    loss = f"robust {tc['robust_scale']:g}" if tc.get("robust_scale") else "MSE"
    return (f"{mc['integrator']['method']} {mc['integrator']['step_size']:g} s, friction "
            f"{mc.get('friction', 'free')}{bound}, {loss}")


def cells(r: dict) -> str:
    err = " / ".join(f"{r['center_err_median'][t]:.0f}" for t in FRAMES)
    iou = " / ".join(f"{r['iou'][t]:.2f}" for t in FRAMES)
    return f"{err} | {iou} | {max(r['diverged']):.3f}"


def row(name: str, ckpt: str, res: dict) -> str:
    ck = read_checkpoint(ckpt)
    meta, epochs = ck.get("meta", {}), epochs_run(ck)
    wall = meta.get("wall_s")
    kept = f" (weights of epoch {meta['selected_epoch']})" if meta.get("selected_epoch", epochs) != epochs else ""
    seg = ck.get("train_config", {}).get("segment", 2)
    what = f"{epochs} epochs" + ("" if seg == 2 else f" of {seg}-frame segments") + kept
    train = f"{meta.get('n_train', '?')} rollouts, {what}, {wall / 60:.0f} min" if wall else "?"
    if ck.get("train_config", {}).get("init"):
        train = f"from `{ck['train_config']['init']}`, then {train}"
    return f"| {name} | {recipe(ck)} | {train} | {cells(res['within'])} | {cells(res['cross'])} |"


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = ablation_parser(__doc__, "data/generated/phyre/fold1_a10", "out/results/phyre/ablation.json")
    ap.add_argument("--test-data", default="data/generated/phyre/fold1_test_a10")
    ap.add_argument("--reuse", action="store_true", help="render --out's JSON of the same runs instead of evaluating")
    args = ap.parse_args()
    runs = named_runs(args.run)
    within = common_held_out([c for _, c in runs], PhyreDataset(args.data))
    res = read_json(args.out) if args.reuse else None
    if res is None or sorted(res) != sorted(name for name, _ in runs):
        if args.reuse:
            raise ValueError(f"{args.out} does not hold these runs; evaluate them without --reuse")
        res = {name: {"within": api.evaluate(ckpt, args.data, shards=within),
                      "cross": api.evaluate(ckpt, args.test_data)} for name, ckpt in runs}
        write_json(args.out, res)
    first = res[runs[0][0]]
    base = {k: " / ".join(f"{first[k]['center_err_static_median'][t]:.0f}" for t in FRAMES) for k in first}
    cmd = ablation_command("results/phyre_ablation.py", args.run, f"--data {args.data} --test-data {args.test_data}")
    lines = [f"Produced {datetime.date.today().isoformat()} on {machine()} by `{cmd}` (every row evaluated in this "
             f"run from the initial scenes only: within-template = the {first['within']['rollouts']} rollouts of the "
             f"{len(within)} tasks that every run's training held out; cross-template = the "
             f"{first['cross']['rollouts']} rollouts of the test templates. Centre error: median over rollouts (px); "
             f"IoU: mean; diverged: the largest share of rollouts > 256 px off over the 17 frames. \"Nothing moves\" "
             f"has centre errors {base['within']} px within and {base['cross']} px cross at the same times):", "",
             "| run | integrator, friction, bound, loss | training | within centre err, t = " + " / ".join(map(str, FRAMES))
             + " s | within IoU | within diverged | cross centre err | cross IoU | cross diverged |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    lines += [row(name, ckpt, res[name]) for name, ckpt in runs]
    publish(args.results, "phyre-ablation", lines)  # --results "" = print only


if __name__ == "__main__":
    np.seterr(invalid="ignore")
    main()
