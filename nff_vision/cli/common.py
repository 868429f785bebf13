"""Shared CLI helpers: the ``train`` verb's options, printing a metrics table and writing ``--json``."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Callable

from ..io import write_json

REPO = Path(__file__).resolve().parents[2]


def shipped(rel: str) -> str:
    """A shipped file's default path: ``rel`` where the working directory has it (the repository root),
    else the repository's own, so that commands run from anywhere find the shipped models."""
    return rel if Path(rel).exists() else str(REPO / rel)


def report(results: dict[str, dict[str, Any]], json_path: str | None, keys: tuple[str, ...]) -> None:
    """Prints ``results`` (setting -> metrics) as a table of ``mean ± sem``; writes it as JSON if asked."""
    print(f"{'setting':<12}" + "".join(f"{k:>20}" for k in keys))
    for name, res in results.items():
        cells = []
        for k in keys:
            v, s = res.get(k), res.get(f"{k}_sem")
            cells.append("-" if v is None else (f"{v:.4g} ± {s:.2g}" if s is not None else f"{v:.4g}"))
        print(f"{name:<12}" + "".join(f" {c:>19}" for c in cells))
    if json_path:
        write_json(json_path, results)
        print(f"wrote {json_path}")


def add_integrator_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--integrator", default=None, metavar="METHOD[:STEP]",
                   help=f"test-time integrator of {what}, replacing the checkpoint's (e.g. verlet:0.05, or "
                        "adaptive:1e-6 for dopri5 at that tolerance)")


def integrator_option(a: argparse.Namespace):
    """The ``IntegratorConfig`` of ``--integrator``, or None; a bad spec exits naming it."""
    if not a.integrator:
        return None
    from ..core.integrate import IntegratorConfig

    try:
        return IntegratorConfig.parse(a.integrator)
    except ValueError as e:
        raise SystemExit(f"--integrator: {e}") from e


def add_train_parser(verbs, help: str, data: str, out: str, config: str, example: str,
                     func: Callable[[argparse.Namespace], None], name: str = "train",
                     data_help: str = "dataset directory") -> argparse.ArgumentParser:
    """The ``train`` verb every domain has (and any other model's training verb, ``name``): data and run
    directories, an experiment JSON, overrides, device, data-parallel processes."""
    t = verbs.add_parser(name, help=help)
    t.add_argument("--data", default=data, help=f"{data_help} (default {data})")
    t.add_argument("--out", default=out, help=f"run directory: checkpoints, log, resume state (default {out})")
    t.add_argument("--config", default=None, help=f"experiment JSON (e.g. {config})")
    t.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help=f"e.g. {example}")
    t.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda (default cpu)")
    t.add_argument("--procs", type=int, default=1,
                   help="data-parallel processes of one thread each (CPU; e.g. 2 on a 2-core machine)")
    t.set_defaults(func=func)
    return t


def run_train(a: argparse.Namespace, train: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
    """``train(*args, **kwargs)`` in ``a.procs`` processes (``core.parallel.launch``); prints what it wrote."""
    import torch

    from ..core.parallel import is_main, launch, rank_world

    if a.procs > 1 and kwargs.get("device", "cpu") != "cpu":
        raise SystemExit(f"--procs {a.procs} runs CPU processes; it cannot be combined with --device {kwargs['device']}")
    if a.procs > 1 and rank_world()[1] > 1:
        raise SystemExit(f"--procs {a.procs} under a launcher's process group: give the processes to torchrun only")
    if rank_world()[1] > 1 and kwargs.get("device", "cpu") != "cpu":
        kwargs["device"] = f"cuda:{torch.cuda.current_device()}"  # torchrun: each rank on its own GPU
    launch(a.procs, _call, train, args, kwargs)
    if not is_main():
        return
    print(f"wrote {Path(a.out) / 'model.pt'}; training curves (CSV, one row per epoch): {Path(a.out) / 'metrics.csv'}")


def _call(fn: Callable[..., Any], args: tuple, kwargs: dict) -> None:
    fn(*args, **kwargs)
