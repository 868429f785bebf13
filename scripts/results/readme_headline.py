"""Writes the headline table at the top of README.md and of docs/RESULTS.md (block ``headline`` in both) from
the script-written sections of docs/RESULTS.md: nothing in it is typed in. Each row names the section it comes from, the checkpoint and the
command that reproduces it; a section or row that is missing fails by name.

    python scripts/results/readme_headline.py            # rewrite both blocks
    python scripts/results/readme_headline.py --print    # only print it
"""
from __future__ import annotations

import argparse
import re
from pathlib import Path

from nff_vision.report import produced_by, read_section, replace_section, table_row

ROOT = Path(__file__).resolve().parents[2]


def first_number(cell: str) -> float:
    """The first number of a cell such as ``0.612 ± 0.026`` or ``2.07e+11 ± 2.1e+11 (0.718)``."""
    m = re.search(r"-?\d+(?:\.\d+)?(?:e[+-]?\d+)?", cell)
    if m is None:
        raise ValueError(f"no number in table cell {cell!r}")
    return float(m[0])


def best_peer(section: str, rows: list[str], column: int, where: str) -> str:
    """``name value`` of the lowest paper number in ``column`` over the peer ``rows`` of a bench table."""
    found = []
    for name in rows:
        cell = table_row(section, name, where=where)[column]
        if cell not in ("—", ""):
            found.append((first_number(cell), name.split(" (")[0]))
    value, name = min(found)
    return f"{name} {value:g}"


def paper_scores(cell: str) -> dict[str, float]:
    """``{"NFF": 49.22, "RPIN": 36.58, ...}`` from a PHYRE plan block's paper row (``RPIN (paper) 36.58; ...``)."""
    return {m[1]: float(m[2]) for m in re.finditer(r"(\w+) \([^)]*paper\) ([\d.]+)", cell)}


def rows(results: Path) -> list[list[str]]:
    """The headline rows: domain and result, ours, the paper's NFF, the best other published, checkpoint,
    command."""
    sec = lambda name: (read_section(results, name), f"{results.name} section {name}")  # noqa: E731
    out = []

    nb, w = sec("nbody")
    bench, wb = sec("bench-nbody")
    peers = ["IN (learned transition, one per frame)", "SlotFormer (state tokens)", "SEGNO (equivariant graph ODE)",
             "GCN", "EGNN", "GraphODE", "w/o ODE (IN stepping at 5e-3)"]
    rmse = table_row(nb, "RMSE", where=w)
    cmd = produced_by(nb, w)
    out.append(["N-body: position RMSE, within [0,T] (Table 1)", rmse[1], rmse[2], best_peer(bench, peers, 6, wb),
                "models/nbody/nff.pt", cmd])
    out.append(["N-body: position RMSE, cross [0,3T] (Table 1)", rmse[5], rmse[6], best_peer(bench, peers, 10, wb),
                "models/nbody/nff.pt", cmd])
    back = table_row(nb, "NFF backward", where=w)
    recovery = bench[bench.index("**Initial-state recovery"):]  # the bench's Table 3, not its Table 1
    plan_peers = ["IN (learned transition, one per frame)", "SlotFormer (state tokens)"]
    out.append(["N-body: initial state recovered backward, cross MSE (Table 3)", back[6], back[7],
                best_peer(recovery, plan_peers, 8, wb), "models/nbody/nff.pt", cmd])

    off, w = sec("iphyre-official")
    cmd = produced_by(off, w)
    for split in ("within", "cross"):
        ours = table_row(off, "shipped (models/iphyre/nff.pt)", split, where=w)[3].split(" / ")[0]
        paper = table_row(off, "paper: NFF", split, where=w)[3].split(" / ")[0]
        peer = min((first_number(table_row(off, p, split, where=w)[3]), p[len("paper: "):]) for p in ("paper: IN", "paper: SlotFormer"))
        out.append([f"I-PHYRE: position RMSE, {split} (Table 1, the official code's count)", ours, paper,
                    f"{peer[1]} {peer[0]:g}", "models/iphyre/nff.pt", cmd])

    a5, w = sec("iphyre-plan")
    refine = table_row(a5, "NFF + refinement", where=w)
    out.append(["I-PHYRE: solved within 5 rounds, 30 cross games (Table A5)", refine[5],
                refine[6].split(" / ")[-1], "—", "models/iphyre/planned/nff.pt", produced_by(a5, w)])

    for name, label, ckpt in (("phyre-plan", "PHYRE: AUCCESS, cross-template fold 1", "models/phyre/"),
                              ("phyre-plan-within", "PHYRE: AUCCESS, within-template fold 1", "models/phyre_within/")):
        plan, w = sec(name)
        row = lambda start: next((line for line in plan.splitlines() if line.startswith(start)), None)  # noqa: E731
        scored = [row("| NFF rollouts + analytic"), row("| NFF rollouts + rollout classifier"), row("| paper")]
        if None in scored:
            raise ValueError(f"{w}: no analytic, classifier or paper row")
        paper = paper_scores(scored[2])
        tasks = re.search(r"fold 1, (\d+) tasks", plan)
        peer = max(((k, v) for k, v in paper.items() if k not in ("NFF", "random")), key=lambda kv: kv[1])
        planned = re.search(r"after\s*`(nff [^`]+)`", plan)
        out.append([f"{label}, {tasks[1] if tasks else '?'} test tasks (analytic / classifier scorer)",
                    " / ".join(line.split("|")[2].strip() for line in scored[:2]),
                    f"{paper['NFF']:g}" if "NFF" in paper else "—", f"{peer[0]} {peer[1]:g}",
                    f"{ckpt}nff.pt, {ckpt}classifier.pt", planned[1] if planned else produced_by(plan, w)])
    return out


def render(table: list[list[str]]) -> str:
    head = ("| result | ours | paper's NFF | best other, published | checkpoint | reproduce |\n"
            "| --- | --- | --- | --- | --- | --- |")
    lines = [f"| {r[0]} | **{r[1]}** | {r[2]} | {r[3]} | `{r[4]}` | `{r[5]}` |" for r in table]
    return ("Headline results (written by `python scripts/results/readme_headline.py` from docs/RESULTS.md; lower is "
            "better for RMSE and MSE, higher for success and AUCCESS):\n\n" + head + "\n" + "\n".join(lines)
            + "\n\nThe Table A5 command was recorded when `models/iphyre/nff.pt` was the file now kept as "
            "`models/iphyre/planned/nff.pt` (its planning records name its sha256).")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"), help="the lab notebook to read")
    ap.add_argument("--readme", default=str(ROOT / "README.md"), help="the other file whose headline block is rewritten")
    ap.add_argument("--print", action="store_true", help="print the block instead of writing it")
    a = ap.parse_args()
    try:
        block = render(rows(Path(a.results)))
    except (ValueError, OSError) as e:
        raise SystemExit(f"readme_headline: {e}") from None
    if a.print:
        print(block)
    else:
        for doc in (a.readme, a.results):
            replace_section(doc, "headline", block)
            print(f"{doc}: headline block rewritten ({block.count(chr(10) + '| ') - 2} results)")


if __name__ == "__main__":
    main()
