"""``nff iphyre <verb>``: a thin layer over ``nff_vision.domains.iphyre``."""
from __future__ import annotations

import argparse

from .bench import add_domain_verb as add_bench_verb
from .common import (add_config_options, add_device_option, add_generate_parser, add_integrator_option, add_train_parser,
                     config_option, device_option, integrator_option, report, run_train, shipped)


PLAN_HELP = {  # nff iphyre plan's settings (domains.iphyre.plan.PlanConfig)
    "candidates": "random elimination sequences ranked per round (500: the paper's)",
    "rounds": "attempts per game and trial",
    "trials": "independent trials per game",
    "seed": "seed of the candidates and the random variant",
    "games": "cross, basic, or comma-separated game names",
    "chunk_frames": "rollouts advance this many frames at a time; decided candidates drop out",
    "step_size": "integration step of planning rollouts, s (0 = the model's)",
    "refine_epochs": "fine-tuning passes over the observed plays after each failure",
    "refine_lr": "their learning rate",
    "refine_segment": "frames per refinement window (6 = the training setting, the recorded runs')",
    "refine_bf16": "refine with bf16 matmuls, as the recorded runs (false is far faster on CPUs without native bf16)",
}


NAME, HELP = "iphyre", "I-PHYRE games (iphyre on pymunk): prediction and interactive planning"


def add_parser(sub: argparse._SubParsersAction) -> None:
    from ..domains.iphyre.plan import PlanConfig

    p = sub.add_parser(NAME, help=HELP)
    v = p.add_subparsers(dest="verb", required=True)

    g = add_generate_parser(v, "play random elimination sequences: train/val/within/cross splits",
                            "data/generated/iphyre", "play", _generate)
    g.add_argument("--seed", type=int, default=0, help="seed of the random elimination sequences (default 0)")

    add_train_parser(v, "train the I-PHYRE NFF", "data/generated/iphyre", "runs/iphyre", "models/iphyre/config.json",
                     "train.epochs=10", _train)

    e = v.add_parser("evaluate", help="Table 1 I-PHYRE columns (within, cross) beside the constant-velocity baseline")
    e.add_argument("--ckpt", default=shipped("models/iphyre/nff.pt"), help="the NFF checkpoint (default models/iphyre/nff.pt)")
    e.add_argument("--data", default="data/generated/iphyre", help="dataset directory (default data/generated/iphyre)")
    e.add_argument("--splits", default="within,cross", help="comma-separated splits to evaluate (default within,cross)")
    add_integrator_option(e, "the rollouts")
    add_device_option(e)
    e.add_argument("--json", default=None, help="also write the results here")
    e.set_defaults(func=_evaluate)

    pl = v.add_parser("plan", help="5-round interactive planning with refinement (Table A5)")
    pl.add_argument("--ckpt", default=shipped("models/iphyre/nff.pt"), help="the NFF checkpoint (default models/iphyre/nff.pt)")
    pl.add_argument("--out", default="runs/iphyre_plan", help="one record per game here (resumable)")
    pl.add_argument("--shard", default="0/1", help="i/n: plan every n-th game from the i-th")
    pl.add_argument("--json", default=None, help="also write the results here")
    add_device_option(pl, "planning rollouts and refinement")
    add_config_options(pl, PlanConfig, "plan", PLAN_HELP)
    pl.add_argument("--refine-fp32", dest="plan__refine_bf16", action="store_const", const="false",
                    help="the same as --refine-bf16 false (kept for the recorded commands)")
    pl.set_defaults(func=_plan)

    r = v.add_parser("rollout", help="picture: true (black) vs predicted (colour) paths of plays")
    r.add_argument("--ckpt", default=shipped("models/iphyre/nff.pt"), help="the NFF checkpoint (default models/iphyre/nff.pt)")
    r.add_argument("--game", action="append", required=True, help="repeatable; a game name")
    r.add_argument("--actions", action="append", required=True,
                   help="repeatable, one per --game: elimination times per eliminable block, e.g. 0,1.2")
    r.add_argument("--out", default="out/iphyre_rollout.png", help="picture to write (default out/iphyre_rollout.png)")
    add_device_option(r)
    r.set_defaults(func=_rollout)

    f = v.add_parser("field", aliases=["forces"], help="force responses under controlled variations (Fig. A1); "
                                                     "`forces` is its older name")
    f.add_argument("--ckpt", default=shipped("models/iphyre/nff.pt"), help="the NFF checkpoint (default models/iphyre/nff.pt)")
    f.add_argument("--out", default="out/iphyre_forces.png", help="picture to write (default out/iphyre_forces.png)")
    f.add_argument("--json", default=None, help="also write the force responses here")
    f.set_defaults(func=_forces)
    sn = v.add_parser("snapshots", help="which epoch of a training run rolls out best: every snapshot on whole plays")
    sn.add_argument("--run", action="append", required=True,
                    help="repeatable; a training output directory with snapshots/ (train.snapshot_every=K)")
    sn.add_argument("--data", default="data/generated/iphyre", help="dataset directory (default data/generated/iphyre)")
    sn.add_argument("--splits", nargs="+", default=["val", "within", "cross"],
                    help="splits to roll every snapshot out on (default val within cross)")
    sn.add_argument("--select", default="val", help="the split that chooses the epoch (default val)")
    sn.add_argument("--pick", default="", help="copy the chosen snapshot of the (single) run to this path")
    sn.set_defaults(func=_snapshots)
    add_bench_verb(v, "iphyre")


def _generate(a: argparse.Namespace) -> None:
    from ..domains.iphyre.generate import generate

    for split, path in generate(a.out, a.splits.split(","), a.seed, a.overwrite).items():
        print(f"{split}: {path}")


def _train(a: argparse.Namespace) -> None:
    from ..domains.iphyre.api import load_experiment, train

    run_train(a, train, a.data, a.out, load_experiment(a.config, a.set), device=a.device)


def _evaluate(a: argparse.Namespace) -> None:
    from ..core.checkpoint import load_model
    from ..domains.iphyre.api import evaluate

    integrator, device = integrator_option(a), device_option(a)
    model = a.ckpt if integrator is None else load_model(a.ckpt, device, integrator=integrator, domain="iphyre")
    res = evaluate(model, a.data, tuple(a.splits.split(",")), device=device)
    report(res, a.json, ("rmse", "fpe", "pce", "r", "angle_rmse"))
    print("counted as the official code counts (x, y, θ/10 clipped to [0, 1], every play; api.official_metrics):")
    report({k: v["official"] for k, v in res.items() if "official" in v}, None, ("rmse", "pce", "r"))


def _plan(a: argparse.Namespace) -> None:
    from ..domains.iphyre.plan import PlanConfig, run
    from ..io import write_json

    cfg = config_option(a, PlanConfig, "plan")
    res = run(a.ckpt, a.out, cfg, shard=a.shard, device=device_option(a))
    print(f"cumulative success over {res['games']} games x {res['trials']} trials")
    for variant in ("refined", "fixed", "random"):
        if variant in res:
            r = res[variant]
            sem = lambda i: r[f"round{i + 1}_sem"]  # noqa: E731
            print(f"{variant:<8}" + "".join(f"  R{i + 1} {r[f'round{i + 1}']:.2f}" + (f" ± {sem(i):.2f}" if sem(i) is not None else "")
                                             for i in range(cfg.rounds)))
    if a.json:
        write_json(a.json, res)
        print(f"wrote {a.json}")


def _snapshots(a: argparse.Namespace) -> None:
    import shutil

    from ..domains.iphyre.snapshots import choose
    from ..io import atomic_path

    if a.pick and len(a.run) != 1:
        raise ValueError("--pick copies one run's choice: give one --run")
    for run in a.run:
        best, table = choose(run, a.data, a.splits, a.select)
        print(table)
        if a.pick:
            with atomic_path(a.pick) as tmp:
                shutil.copyfile(best, tmp)
            print(f"copied {best} to {a.pick}")


def _rollout(a: argparse.Namespace) -> None:
    from ..core.checkpoint import load_model
    from ..domains.iphyre.api import rollout
    from ..domains.iphyre.data import stack, to_trajectories
    from ..domains.iphyre.simulate import play
    from ..domains.iphyre.viz import plot_plays

    if len(a.game) != len(a.actions):
        raise ValueError(f"give one --actions per --game ({len(a.game)} games, {len(a.actions)} action lists)")
    eps = [play(g, [float(t) for t in acts.split(",")]) for g, acts in zip(a.game, a.actions)]
    traj = to_trajectories(stack(eps))
    plot_plays(traj, rollout(load_model(a.ckpt, device_option(a), domain="iphyre"), traj),
               [f"{e.game} {[round(float(t), 2) for t in e.actions]} ({'solved' if e.success else 'failed'})" for e in eps], a.out)
    print(f"wrote {a.out}")


def _forces(a: argparse.Namespace) -> None:
    from ..core.checkpoint import load_model
    from ..domains.iphyre.forces import plot, responses, summary
    from ..io import write_json

    res = responses(load_model(a.ckpt, domain="iphyre"))
    plot(res, a.out)
    res["summary"] = summary(res)
    json_path = a.json or str(a.out).rsplit(".", 1)[0] + ".json"
    write_json(json_path, res)
    print(", ".join(f"{k} {v:.3g}" for k, v in res["summary"].items()))
    print(f"wrote {a.out} and {json_path}")
