"""Shared CLI helpers: the ``train`` verb's options, printing a metrics table and writing ``--json``."""
from __future__ import annotations

import argparse
import dataclasses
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
                   help=f"test-time integrator of {what}, replacing the checkpoint's (e.g. verlet:0.05, "
                        "adaptive:1e-6 for dopri5 at that tolerance, or adaptive:1e-6:own for a step size of "
                        "each trajectory's own)")


def integrator_option(a: argparse.Namespace):
    """The ``IntegratorConfig`` of ``--integrator``, or None; a bad spec exits naming it."""
    if not a.integrator:
        return None
    from ..core.integrate import IntegratorConfig

    try:
        return IntegratorConfig.parse(a.integrator)
    except ValueError as e:
        raise SystemExit(f"--integrator: {e}") from e


def add_device_option(p: argparse.ArgumentParser, what: str = "the rollouts") -> None:
    p.add_argument("--device", default="cpu", help=f"torch device of {what}, e.g. cpu or cuda (default cpu)")


def device_option(a: argparse.Namespace) -> str:
    """``--device``, checked to exist on this machine; a bad or absent device is an error naming it."""
    from ..runtime import device

    try:
        return str(device(a.device))
    except ValueError as e:
        raise ValueError(f"--device: {e}") from None


def add_config_options(p: argparse.ArgumentParser, cls: type, section: str, helps: dict[str, str],
                       aliases: dict[str, str] | None = None) -> None:
    """The options of a verb whose settings are the dataclass ``cls``: ``--config`` (a JSON of its fields),
    ``--set SECTION.KEY=VALUE`` and one flag per field named as the field (``touch_window``:
    ``--touch-window``), each with its help text from ``helps`` and its default. ``aliases`` (old flag ->
    field) keep recorded commands working. Resolved by ``config_option`` through the one strict override path."""
    p.add_argument("--config", default=None, help=f"a JSON of {cls.__name__}'s fields (default: its defaults)")
    defaults = cls()
    first = dataclasses.fields(cls)[0].name
    p.add_argument("--set", nargs="*", default=[], metavar=f"{section}.KEY=VALUE",
                   help=f"override fields of {cls.__name__}, e.g. {section}.{first}={getattr(defaults, first)}")
    for f in dataclasses.fields(cls):
        old = [a for a, field in (aliases or {}).items() if field == f.name]
        p.add_argument("--" + f.name.replace("_", "-"), *old, dest=f"{section}__{f.name}", default=None,
                       metavar=type(getattr(defaults, f.name)).__name__.upper(),
                       help=f"{helps[f.name]} (default {getattr(defaults, f.name)})")


def config_option(a: argparse.Namespace, cls: type, section: str):
    """The ``cls`` of ``add_config_options``: ``--config``'s JSON (or the defaults), then the flags given, then
    ``--set``; a wrong type or unknown key is an error naming ``SECTION.KEY``."""
    from ..config import apply_overrides, from_dict
    from ..io import read_json

    cfg = from_dict(cls, read_json(a.config), where=a.config) if a.config else cls()
    flags = [f"{f.name}={v}" for f in dataclasses.fields(cls) if (v := getattr(a, f"{section}__{f.name}")) is not None]
    other = [s for s in a.set if not s.startswith(section + ".")]
    if other:
        raise ValueError(f"--set {other[0]}: this verb's settings are {section}.KEY=VALUE")
    return apply_overrides(cfg, flags + [s[len(section) + 1:] for s in a.set], where=section)


def add_generate_parser(verbs, help: str, out: str, what: str,
                        func: Callable[[argparse.Namespace], None]) -> argparse.ArgumentParser:
    """The ``generate`` verb of a domain whose data are the four splits train/val/within/cross: output
    directory, which splits, and whether to replace existing files; the domain adds its own options."""
    g = verbs.add_parser("generate", help=help)
    g.add_argument("--out", default=out, help=f"output directory (default {out})")
    g.add_argument("--splits", default="train,val,within,cross", help=f"comma-separated splits to {what} (default all four)")
    g.add_argument("--overwrite", action="store_true", help="replace existing split files instead of keeping them")
    g.set_defaults(func=func)
    return g


def add_train_parser(verbs, help: str, data: str, out: str, config: str, example: str,
                     func: Callable[[argparse.Namespace], None], name: str = "train",
                     data_help: str = "dataset directory") -> argparse.ArgumentParser:
    """The ``train`` verb every domain has (and any other model's training verb, ``name``): data and run
    directories, an experiment JSON, overrides, device, data-parallel processes."""
    t = verbs.add_parser(name, help=help)
    t.add_argument("--data", default=data, help=f"{data_help} (default {data})")
    t.add_argument("--out", default=out, help=f"run directory: checkpoints, log, resume state (default {out})")
    t.add_argument("--config", default=None, help=f"experiment JSON (e.g. {config})")
    t.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help=f"override fields as model.KEY=VALUE, train.KEY=VALUE or experiment.KEY=VALUE, e.g. {example}")
    add_device_option(t, "training")
    t.add_argument("--procs", type=int, default=1,
                   help="data-parallel processes of one thread each (CPU; e.g. 2 on a 2-core machine)")
    t.set_defaults(func=func)
    return t


def run_train(a: argparse.Namespace, train: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
    """``train(*args, **kwargs)`` in ``a.procs`` processes (``core.parallel.launch``); prints what it wrote."""
    import torch

    from ..core.parallel import is_main, launch, rank_world

    if "device" in kwargs:
        kwargs["device"] = device_option(a)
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
