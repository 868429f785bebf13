"""Writes the per-fold PHYRE table into docs/RESULTS.md (block ``phyre-folds``): nothing is typed in by hand.

    .venv/bin/python scripts/results/phyre_folds_results.py --bench runs/folds_cross [--bench runs/folds_within]

Every ``--bench DIR`` is an ``nff phyre benchmark --out DIR`` directory (one setup each); its finished folds
are one row each, then their mean ± std beside RPIN's and DQN's per-fold numbers. The JSON is kept under
out/results/phyre-folds.json.
"""
from __future__ import annotations

import argparse
import datetime
import shlex
import sys
from pathlib import Path

from nff_vision.domains.phyre import benchmark
from nff_vision.io import write_json
from nff_vision.report import machine, publish

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench", action="append", required=True, help="a benchmark directory (repeatable)")
    ap.add_argument("--section", default="phyre-folds", help="the <!-- NAME:begin/end --> block to rewrite")
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"), help='"" = print only')
    a = ap.parse_args()
    merged = {d: benchmark.merge(d) for d in a.bench}
    write_json(ROOT / "out" / "results" / f"{a.section}.json", merged)
    cmd = "python scripts/results/phyre_folds_results.py " + " ".join(shlex.quote(x) for x in sys.argv[1:])
    lines = [f"Produced {datetime.date.today()} on {machine()} by `{cmd}`; each fold by "
             "`nff phyre benchmark --setup SETUP --folds F --out DIR` (stage commands in DIR/fold<F>/stages.json):", ""]
    for d, res in merged.items():
        lines += [f"`{d}` ({res['config']['setup']}):", "", *benchmark.table(res), ""]
    publish(a.results, a.section, lines)


if __name__ == "__main__":
    main()
