"""Shared CLI helpers: printing a metrics table and writing ``--json``."""
from __future__ import annotations

from typing import Any

from ..io import write_json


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
