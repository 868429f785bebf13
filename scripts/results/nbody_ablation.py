"""N-body training recipes side by side: each checkpoint's Table 1 RMSE (within [0,T], within [0,3T], cross),
cross FPE and Table 3 backward-planning MSE (within, cross), with what set it apart and its training wall
time, written between ``<!-- nbody-ablation:begin -->`` and ``<!-- nbody-ablation:end -->`` of docs/RESULTS.md.

    python scripts/results/nbody_ablation.py --run "shipped=models/nbody/nff.pt" --run "robust=runs/x/model.pt"

``--adaptive-plan TOL`` adds the backward planning again with dopri5 at that tolerance in place of each
checkpoint's own integrator (``nff nbody plan --integrator adaptive:TOL``).

Every row is evaluated here, now, by ``nff_vision.domains.nbody.api.evaluate`` and ``plan`` on the same data.
"""
from __future__ import annotations

import datetime

from tqdm import tqdm

from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.domains.nbody.model import not_in_paper
from nff_vision.io import write_json
from nff_vision.report import ablation_command, ablation_parser, machine, named_runs, publish
from nff_vision.runtime import configure

PAPER = "| paper's NFF | Euler 1e-3 (Table 2), force, 5-frame MSE | 5000 | — | 0.097 | 0.525 | 1.226 | 1.418 | 0.067 | 0.140 |"
PAPER_ADAPTIVE = " — | — |"  # the paper plans with its training integrator only


def recipe(ck: dict) -> str:
    """What the run was trained as: integrator, what the network outputs, segment length and loss."""
    mc, tc = ck["model_config"], ck.get("train_config", {})
    loss = f"robust {tc['robust_scale']:g}" if tc.get("robust_scale") else "MSE"
    return ", ".join([f"{mc['integrator']['method']} {mc['integrator']['step_size']:g}", mc.get("output", "force"),
                      f"{tc.get('segment')}-frame {loss}", *not_in_paper(mc)])


def row(name: str, ckpt: str, ev: dict, plans: dict, adaptive: dict | None = None) -> str:
    ck = read_checkpoint(ckpt)
    hist, wall = ck.get("history", {}), ck.get("meta", {}).get("wall_s")
    epochs = hist["epoch"][-1] if hist.get("epoch") else "?"
    rmse = [f"{ev[s]['rmse']:.3f} ± {ev[s]['rmse_sem']:.3f}" for s in ("within_T", "within_3T", "cross_3T")]
    plan = [f"{p[s]['mse']:.3f} ± {p[s]['mse_sem']:.3f}" for p in (plans, adaptive) if p for s in ("within", "cross")]
    minutes = f"{wall / 60:.1f}" if wall else "?"
    return (f"| {name} | {recipe(ck)} | {epochs} | {minutes} | {' | '.join(rmse)} | {ev['cross_3T']['fpe']:.3f} | "
            f"{' | '.join(plan)} |")


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = ablation_parser(__doc__, "data/nbody", "out/results/nbody/ablation.json")
    ap.add_argument("--section", default="nbody-ablation", help="the docs/RESULTS.md markers to write between")
    ap.add_argument("--adaptive-plan", type=float, default=0.0, metavar="TOL",
                    help="also plan with dopri5 at this tolerance (0 = not)")
    args = ap.parse_args()
    from nff_vision.core.integrate import IntegratorConfig
    from nff_vision.domains.nbody.api import evaluate, plan

    runs = named_runs(args.run)
    adaptive = IntegratorConfig(method="adaptive", tol=args.adaptive_plan) if args.adaptive_plan else None
    res = {name: {"evaluate": evaluate(ckpt, args.data), "plan": plan(ckpt, args.data),
                  **({"plan_adaptive": plan(ckpt, args.data, integrator=adaptive)} if adaptive else {})}
           for name, ckpt in tqdm(runs, desc="runs")}
    write_json(args.out, res)
    extra = [f"--section {args.section}" if args.section != "nbody-ablation" else "",
             f"--adaptive-plan {args.adaptive_plan:g}" if adaptive else ""]
    cmd = ablation_command("results/nbody_ablation.py", args.run, *extra)
    lines = [f"Produced {datetime.date.today().isoformat()} on {machine()} by `{cmd}` (every row evaluated in "
             "this run on the same 200 trajectories per split; RMSE ± SEM over positions; planning MSE over "
             "positions and velocities of the state recovered at t = 0 from step 50):", "",
             "| run | integrator, output, loss | epochs | train min | within [0,T] RMSE | within [0,3T] RMSE | "
             "cross RMSE | cross FPE | plan within | plan cross |"
             + (f" plan within, dopri5 {args.adaptive_plan:g} | plan cross, dopri5 {args.adaptive_plan:g} |" if adaptive else ""),
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |" + (" --- | --- |" if adaptive else "")]
    lines += [row(name, ckpt, res[name]["evaluate"], res[name]["plan"], res[name].get("plan_adaptive"))
              for name, ckpt in runs] + [PAPER + (PAPER_ADAPTIVE if adaptive else "")]
    publish(args.results, args.section, lines)  # --results "" = print only


if __name__ == "__main__":
    main()
