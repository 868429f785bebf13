"""``nff nbody|iphyre bench`` (also ``nff bench table --task``): baselines and ablations side by side, written into
docs/RESULTS.md."""
from __future__ import annotations

import argparse
import datetime
import shlex
import sys


NAME, HELP = "bench", "baselines and ablations of the paper, side by side"
TABLE_HELP = "train/evaluate every comparison model (resumable) and rewrite its tables"


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``nff bench table --task nbody|iphyre`` (the spelling of the recorded commands; ``nff <domain> bench``
    is the same verb)."""
    p = sub.add_parser(NAME, help=HELP)
    v = p.add_subparsers(dest="verb", required=True)
    t = v.add_parser("table", help=TABLE_HELP)
    t.add_argument("--task", choices=["nbody", "iphyre"], required=True, help="which domain's comparison table")
    add_table_options(t)


def add_domain_verb(verbs: argparse._SubParsersAction, task: str) -> None:
    """``nff <task> bench``: the domain's comparison table, as ``nff bench table --task <task>``."""
    t = verbs.add_parser("bench", help=f"baselines and ablations beside the NFF: {TABLE_HELP}")
    t.set_defaults(task=task)
    add_table_options(t)


def add_table_options(t: argparse.ArgumentParser) -> None:
    t.add_argument("--data", default=None, help="default: data/nbody, data/generated/iphyre")
    t.add_argument("--config", default=None, help="experiment whose training settings all share "
                   "(default: models/<task>/config.json)")
    t.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="train.KEY=VALUE overrides of --config's training settings, which every model shares "
                        "(e.g. train.autocast_bf16=false)")
    t.add_argument("--only", default="", help="comma-separated entries (default: all); e.g. nff,segno")
    t.add_argument("--minutes", type=float, default=10.0, help="training budget per model")
    t.add_argument("--plan", action="store_true", help="also plan: N-body, each model's Table 3 planner; "
                   "I-PHYRE, the NFF's Table A5 protocol for every baseline")
    t.add_argument("--plan-n", type=int, default=200, help="N-body --plan: within scenarios (default 200)")
    t.add_argument("--plan-cross-n", type=int, default=40, help="N-body --plan: cross scenarios (default 40)")
    t.add_argument("--integrators", action="store_true", help="also the test-time integrator sweep of --ckpt")
    t.add_argument("--ckpt", default=None, help="N-body: the field for --integrators; I-PHYRE: the NFF row "
                   "(default: models/<task>/nff.pt)")
    t.add_argument("--nff-plan", default="runs/iphyre_plan", help="I-PHYRE: the NFF's planning records; --plan "
                   "repeats their protocol on their games for every baseline")
    t.add_argument("--nff-threads", type=int, default=2, help="I-PHYRE: cores the shipped NFF trained on (its card)")
    t.add_argument("--sweep-n", default="200,40", help="within,cross trajectories for --integrators")
    t.add_argument("--methods", default="", help="method:step-or-tol list for --integrators, e.g. "
                   "euler:1e-3,adaptive:1e-5 (default: the paper's Table 2 / A2 methods and ours)")
    t.add_argument("--runs", default=None, help="default: runs/bench/<task>")
    t.add_argument("--results", default=None, help="default: out/results/bench/<task>")
    t.add_argument("--render-only", action="store_true", help="only rewrite the tables from existing results")
    t.add_argument("--doc", default="docs/RESULTS.md",
                   help="document whose marked blocks are rewritten (default docs/RESULTS.md)")
    t.set_defaults(func=_table)


def _table(a: argparse.Namespace) -> None:
    data = {"nbody": "data/nbody", "iphyre": "data/generated/iphyre"}[a.task]
    for k, v in (("data", data), ("config", f"models/{a.task}/config.json"), ("ckpt", f"models/{a.task}/nff.pt"),
                 ("runs", f"runs/bench/{a.task}"), ("results", f"out/results/bench/{a.task}")):
        if getattr(a, k) is None:
            setattr(a, k, v)
    (_nbody if a.task == "nbody" else _iphyre)(a)


def _command() -> str:
    return "nff " + " ".join(shlex.quote(x) for x in sys.argv[1:])


def _iphyre(a: argparse.Namespace) -> None:
    from pathlib import Path

    from ..domains.iphyre import api, compare
    from ..report import machine, replace_section

    names = [n for n in a.only.split(",") if n] or list(compare.ENTRIES)
    unknown = [n for n in names if n not in compare.ENTRIES]
    if unknown:
        raise ValueError(f"unknown I-PHYRE entries {unknown}; valid: {list(compare.ENTRIES)}")
    if a.plan:
        compare.nff_plan_config(a.nff_plan)  # the protocol to repeat must exist before any training
    if not a.render_only:
        base = api.load_experiment(a.config, a.set)
        for name in names:
            if name == "nff":
                res = compare.run_nff(a.ckpt, a.data, a.results, a.nff_threads)
            else:
                res = compare.run_baseline(name, a.data, a.runs, a.results, base, a.minutes)
                if a.plan:
                    compare.plan_baseline(name, a.runs, a.nff_plan)
            print(f"{name}: " + ", ".join(f"{s} rmse {ev['rmse']:.3f}" for s, ev in res["eval"].items()))
    plans = compare.plan_summaries(a.runs, a.nff_plan) if Path(a.nff_plan).exists() else {}
    block = compare.render(a.results, plans, _command(), machine(), datetime.date.today().isoformat())
    replace_section(a.doc, "bench-iphyre", block)
    print(block)
    print(f"rewrote the bench-iphyre section of {a.doc}")


def _nbody(a: argparse.Namespace) -> None:
    from pathlib import Path

    from ..domains.nbody import api, compare
    from ..report import machine, replace_section

    names = [n for n in a.only.split(",") if n] or list(compare.ENTRIES)
    methods = _methods(a.methods)  # bad input fails before any work
    if not a.render_only:
        base = api.load_experiment(a.config, a.set)
        compare.constant_velocity(a.data, a.results)
        for name in names:
            res = compare.run_entry(name, a.data, a.runs, a.results, base, a.minutes, plan=a.plan,
                                    plan_n=a.plan_n, plan_cross_n=a.plan_cross_n)
            ev = res["eval"]
            print(f"{name}: " + ", ".join(f"{s} rmse {ev[s]['rmse']:.3f}" for s in ev))
        if a.integrators:
            nw, nc = (int(x) for x in a.sweep_n.split(","))
            compare.integrator_sweep(a.ckpt, a.data, Path(a.results) / "integrators.json", nw, nc,
                                     methods or compare.INTEGRATORS)
    block = compare.render(a.results, Path(a.results) / "integrators.json", _command(), machine(),
                           datetime.date.today().isoformat())
    replace_section(a.doc, "bench-nbody", block)
    print(block)
    print(f"rewrote the bench-nbody section of {a.doc}")


def _methods(text: str) -> tuple[tuple[str, float], ...]:
    """``"euler:1e-3,adaptive:1e-5"`` -> ``(("euler", 0.001), ("adaptive", 1e-05))``."""
    out = []
    for item in filter(None, text.split(",")):
        method, _, value = item.partition(":")
        try:
            out.append((method, float(value)))
        except ValueError:
            raise ValueError(f"--methods item {item!r} is not method:number (e.g. rk4:5e-3)") from None
    return tuple(out)
