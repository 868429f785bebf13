"""Writes paired AUCCESS differences of one question, measured on disjoint task sets, and their pooled
estimate into docs/RESULTS.md: nothing is typed in by hand.

    .venv/bin/python scripts/results/pooled_differences.py --section phyre-pooled-dense-within \
        --diff "plan tasks" plan:models/phyre_within/plan_within_fold1_250_dense:analytic \
                            plan:models/phyre_within/plan_within_fold1_250:analytic \
        --diff "bench tasks" bench:data/phyre/devbench_within_fold1_150.npz:models/phyre_within_dense/devbench_within_fold1_150:analytic \
                             bench:data/phyre/devbench_within_fold1_150.npz:models/phyre_within/devbench_within_fold1_150:analytic

Each ``--diff LABEL A B`` is A − B over the same tasks, task by task; A and B are rankings read from kept
records: ``plan:DIR:RANKING`` (a ``nff phyre plan`` run; random, analytic, classifier or hybrid) or
``bench:BENCH:DIR:SCORER`` (a ``nff phyre devbench`` scoring run of that benchmark; analytic, classifier or
hybrid). The task sets of different ``--diff`` must not overlap: the pooled estimate weights them by their
inverse variances as independent measurements.
"""
from __future__ import annotations

import argparse
import datetime
import functools
import json
import shlex
import sys
from pathlib import Path

import numpy as np

from nff_vision.domains.phyre import devbench, plan
from nff_vision.planning.planners import paired, pooled
from nff_vision.report import machine, publish

ROOT = Path(__file__).resolve().parents[2]


@functools.lru_cache(maxsize=None)
def merged_plan(plan_dir: str) -> tuple[list[str], dict]:
    """A plan's tasks and merged rankings (``plan.merge``), read once however many specs name it."""
    return json.loads((Path(plan_dir) / "plan.json").read_text())["tasks"], plan.merge(plan_dir)


load_bench = functools.lru_cache(maxsize=None)(devbench.load)


def ranking(spec: str) -> tuple[list[str], np.ndarray]:
    """The tasks and per-task AUCCESS ``[tasks]`` of one ranking named by ``spec`` (see the module doc)."""
    kind, _, rest = spec.partition(":")
    parts = rest.split(":")
    try:
        if kind == "plan" and len(parts) == 2:
            tasks, res = merged_plan(parts[0])
            if parts[1] not in res or not isinstance(res[parts[1]], dict):
                raise SystemExit(f"{spec}: plan {parts[0]} has no ranking {parts[1]!r}")
            return tasks, np.asarray(res[parts[1]]["per_task_auccess"])
        if kind == "bench" and len(parts) == 3:
            bench = load_bench(parts[0])
            res = devbench.compare(bench, [("run", parts[1])], {"run": parts[2]})
            return list(bench.tasks), np.asarray(res["runs"]["run"]["per_task_auccess"])
    except (OSError, ValueError) as e:  # a missing plan or benchmark, a corrupt record, an unknown scorer
        raise SystemExit(f"{spec}: {e}") from None
    raise SystemExit(f"{spec!r}: a ranking is plan:DIR:RANKING or bench:BENCH:DIR:SCORER")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--diff", nargs=3, action="append", required=True, metavar=("LABEL", "A", "B"),
                    help="A − B, task by task (repeatable; disjoint task sets)")
    ap.add_argument("--section", required=True, help="the <!-- NAME:begin/end --> block of --results to rewrite")
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"), help='"" = print only')
    a = ap.parse_args()
    rows, seen = [], {}
    for label, sa, sb in a.diff:
        (ta, pa), (tb, pb) = ranking(sa), ranking(sb)
        if ta != tb:
            raise SystemExit(f"--diff {label!r}: {sa} and {sb} rank different tasks")
        shared = sorted(set(ta) & set(seen))
        if shared:
            raise SystemExit(f"--diff {label!r}: tasks {shared[:3]} are in --diff {seen[shared[0]]!r} too; pooling "
                             "needs disjoint task sets")
        seen.update(dict.fromkeys(ta, label))
        rows.append((label, sa, sb, len(ta), paired(pa, pb)))
    cmd = "python scripts/results/pooled_differences.py " + " ".join(shlex.quote(x) for x in sys.argv[1:])
    lines = [f"Produced {datetime.date.today()} on {machine()} by `{cmd}` from kept records.", "",
             "| difference | A | B | tasks | A − B, paired ± SE | tasks ahead / behind |", "| --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {label} | `{sa}` | `{sb}` | {n} | {d['mean']:+.2f} ± {d['se']:.2f} | {d['ahead']} / {d['behind']} |"
              for label, sa, sb, n, d in rows]
    if len(rows) > 1:
        p = pooled([d for *_, d in rows])
        apart = (f"; the two lie {np.sqrt(p['chi2']):.1f} SE of their difference apart" if len(rows) == 2
                 else f"; their spread around it: chi² {p['chi2']:.2f} on {p['dof']} degrees of freedom")
        lines += ["", f"Pooled over the {len(seen)} tasks, each difference weighted by its inverse variance: "
                      f"**{p['mean']:+.2f} ± {p['se']:.2f}**{apart}."]
    publish(a.results, a.section, lines)


if __name__ == "__main__":
    main()
