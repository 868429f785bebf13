"""Helpers for the scripts that write docs/RESULTS.md and model cards: the machine, peak memory, sections."""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
from pathlib import Path
from typing import Any, Callable

from .io import atomic_path, write_json


def cpu_name() -> str:
    """The CPU model, as /proc/cpuinfo names it."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    """``<cpu>, <n> threads, no GPU`` (or the GPU's name)."""
    import torch

    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    return f"{cpu_name()}, {os.cpu_count()} threads, {gpu}"


def peak_rss_gib(time_log: str | os.PathLike | None) -> float | None:
    """Peak resident memory from a ``/usr/bin/time -v`` log, in GiB."""
    if not time_log or not Path(time_log).exists():
        return None
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", Path(time_log).read_text())
    return int(m[1]) / 2 ** 20 if m else None


def cached_json(path: str | os.PathLike, reuse: bool, source: str | os.PathLike, compute: Callable[[], Any]) -> Any:
    """``compute()``, written to ``path`` as JSON; with ``reuse``, the file's content instead when it is newer
    than ``source`` (the checkpoint it measures). A results script re-renders its text this way without
    measuring again."""
    path = Path(path)
    if reuse and path.exists() and path.stat().st_mtime > Path(source).stat().st_mtime:
        return json.loads(path.read_text())
    value = compute()
    write_json(path, value)
    return value


def replace_section(path: str | os.PathLike, name: str, block: str) -> None:
    """Rewrites the text between ``<!-- name:begin -->`` and ``<!-- name:end -->`` of ``path`` atomically."""
    text = Path(path).read_text()
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    if begin not in text or end not in text:
        raise ValueError(f"{path} has no {begin} ... {end} markers")
    new = re.sub(f"{re.escape(begin)}.*?{re.escape(end)}", lambda m: f"{begin}\n{block}\n{end}", text, count=1, flags=re.S)
    with atomic_path(path) as tmp:
        tmp.write_text(new)


def read_section(path: str | os.PathLike, name: str) -> str:
    """The text between ``<!-- name:begin -->`` and ``<!-- name:end -->`` of ``path``; missing markers named."""
    text = Path(path).read_text()
    m = re.search(f"<!-- {re.escape(name)}:begin -->\n(.*?)<!-- {re.escape(name)}:end -->", text, flags=re.S)
    if m is None:
        raise ValueError(f"{path} has no section <!-- {name}:begin --> ... <!-- {name}:end -->")
    return m[1]


def table_row(section: str, *first: str, where: str = "the section") -> list[str]:
    """The cells of the first Markdown table row of ``section`` whose leading cells are ``first``; a row that
    is not there is an error naming it and ``where``."""
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")] if line.lstrip().startswith("|") else []
        if cells[:len(first)] == list(first):
            return cells
    raise ValueError(f"{where}: no table row starting | {' | '.join(first)} |")


def produced_by(section: str, where: str = "the section") -> str:
    """The command a script-written section says produced it (its first `` `...` `` after "by", or its
    first line's leading command)."""
    m = re.search(r"\bby\s*`([^`]+)`", section) or re.match(r"\s*`([^`]+)`", section)
    if m is None:
        raise ValueError(f"{where}: no `command` that produced it")
    return m[1]


def named_runs(specs: list[str], flag: str = "--run NAME=CKPT") -> list[tuple[str, str]]:
    """``["NAME=CKPT", ...]`` (the ablation scripts' ``--run``; ``flag`` names the option in errors) as
    ``[(name, ckpt), ...]``; bad ones named."""
    runs = [tuple(s.split("=", 1)) for s in specs]
    bad = [s for s, r in zip(specs, runs) if len(r) != 2 or not all(r)]
    if bad:
        raise SystemExit(f"{flag.split()[0]} takes {flag.split()[-1]}, got {bad}")
    return runs


def epochs_run(ck: dict) -> int:
    """Epochs a checkpoint's training ran (``read_checkpoint``'s dict; 0 when it records no history)."""
    hist = ck.get("history", {})
    return hist["epoch"][-1] if hist.get("epoch") else 0


def ablation_command(script: str, runs: list[str], *extra: str) -> str:
    """How an ablation script was called: ``python scripts/<script> --run "NAME=CKPT" ... <extra>`` (``script``
    relative to scripts/, e.g. ``results/nbody_ablation.py``)."""
    return " ".join([f"python scripts/{script}", *(f'--run "{r}"' for r in runs), *(e for e in extra if e)])


def publish(results: str | os.PathLike | None, name: str, lines: list[str]) -> None:
    """Prints a rendered section and, unless ``results`` is empty, writes it between ``name``'s markers."""
    block = "\n".join(lines)
    if results:
        replace_section(results, name, block)
    print(block)


def ablation_parser(doc: str | None, data: str, out: str) -> argparse.ArgumentParser:
    """The ablation scripts' common arguments: repeatable ``--run NAME=CKPT``, ``--data``, ``--out``, ``--results``."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", required=True, metavar="NAME=CKPT", help="repeatable")
    ap.add_argument("--data", default=data)
    ap.add_argument("--out", default=out, help="JSON of every row's metrics")
    ap.add_argument("--results", default="docs/RESULTS.md", help="\"\" = print only")
    return ap
