"""Checks that docs/RESULTS.md's script-written blocks regenerate to the same text: each chosen block's
recorded command is run again, writing into a scratch copy of the file, and the new block is compared
with the kept one line by line (the first line's date and machine aside; a shipped checkpoint replaced since
the block was produced is read from where its weights are kept now, ``REPLACED``); a block whose numbers all repeat
in order, but whose words changed since (the scripts' wording evolves) or that reports more numbers now
(a column added since), is reported as such.

    .venv/bin/python scripts/results/regenerate.py --script phyre_devbench_results.py pooled_differences.py
    .venv/bin/python scripts/results/regenerate.py --block phyre-devbench-vote --show-diff

Only blocks whose first line says ``Produced ... by `python scripts/...` `` can be rerun; the others are
listed as not rerunnable. A block whose command reads a file that is not here (a run directory of an
earlier machine, a generated dataset) is reported as missing its inputs, not as differing. Exit status 1
if any rerun block differs.
"""
from __future__ import annotations

import argparse
import datetime
import difflib
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from nff_vision.report import machine, publish, read_section

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"<!-- ([\w.-]+):begin -->\n(.*?)<!-- \1:end -->", re.S)
COMMAND = re.compile(r"^(?:Produced|Measured) .*? by\s+`(python (scripts/[\w/]+\.py)[^`]*)`", re.S)
FIRST_LINE = re.compile(r"^(Produced|Measured) [^\n]*? on .*? by")  # the date and machine change; the rest must not
PRODUCED = re.compile(r"^(?:Produced|Measured) (\d{4}-\d{2}-\d{2})")
# shipped weights replaced since: (path, first day it held them, day it was replaced, where they are kept now)
REPLACED = [("models/phyre/nff.pt", "2026-12-16", "2026-12-25", "models/phyre/nff_sparse.pt")]


def blocks(results: Path) -> list[tuple[str, str | None, str | None]]:
    """``(name, command, script)`` of every block of ``results``; command and script None if not recorded."""
    out = []
    for name, body in BLOCK.findall(results.read_text()):
        m, day = COMMAND.match(body), PRODUCED.match(body)
        out.append((name, as_produced(m.group(1), day and day.group(1)) if m else None, m.group(2) if m else None))
    return out


def as_produced(command: str, produced: str | None) -> str:
    """``command`` with each shipped checkpoint it names replaced by where the weights it read on the day
    ``produced`` (``YYYY-MM-DD``) are kept now; the command itself when none was replaced since."""
    for path, first, replaced, kept in REPLACED:
        if produced and first <= produced < replaced:
            command = re.sub(rf"(?<![\w/.]){re.escape(path)}(?![\w/.])", kept, command)
    return command


def missing_inputs(command: str) -> list[str]:
    """Paths the command names (its arguments, and the paths inside NAME=PATH ones; a part with a space is a
    name) that do not exist here."""
    missing = []
    for arg in shlex.split(command)[2:]:
        for part in re.split(r"[=+:]", arg):
            if "/" in part and " " not in part and not part.startswith("-") and not (ROOT / part).exists():
                missing.append(part)
    return missing


def normalized(block: str) -> list[str]:
    """The block's lines, its first without the date, the machine and a ``--results`` option."""
    lines = FIRST_LINE.sub(r"\1 by", block.strip()).splitlines()
    return [re.sub(r" --results [^\s`]+", "", lines[0]), *lines[1:]] if lines else lines


def rerun(name: str, command: str, results: Path, timeout: int) -> tuple[str, list[str]]:
    """``(verdict, diff lines)``: same, same numbers (only words changed, or numbers added), differs, missing
    inputs, or failed."""
    missing = missing_inputs(command)
    if missing:
        return f"missing inputs ({', '.join(sorted(set(missing))[:3])})", []
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp) / "RESULTS.md"
        shutil.copy(results, scratch)
        args = shlex.split(command)[1:]
        args = [a for i, a in enumerate(args) if a != "--results" and (i == 0 or args[i - 1] != "--results")]
        try:
            proc = subprocess.run([sys.executable, *args, "--results", str(scratch)], cwd=ROOT, capture_output=True,
                                  text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return f"failed (ran past --timeout {timeout} s)", []
        if proc.returncode:
            return f"failed (exit {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]})", []
        old, new = normalized(read_section(results, name)), normalized(read_section(scratch, name))
    diff = list(difflib.unified_diff(old, new, "kept", "regenerated", lineterm="", n=0))
    if not diff:
        return "same", diff
    changed = sum(ln.startswith("+") for ln in diff[2:])
    kept, now = numbers(old), numbers(new)
    if kept == now:
        return f"same numbers ({changed} lines worded differently)", diff
    rest = iter(now)
    if all(x in rest for x in kept):  # every kept number repeats, in order, among more (a column added since)
        return f"same numbers and {len(now) - len(kept)} more ({changed} lines)", diff
    return f"differs ({changed} lines)", diff


def numbers(lines: list[str]) -> list[str]:
    """Every number of ``lines``, in order, as written (the digits a reader compares)."""
    return re.findall(r"[-+−]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", "\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--block", nargs="*", default=[], help="these blocks (default: every rerunnable one of --script)")
    ap.add_argument("--script", nargs="*", default=[],
                    help="only blocks written by these scripts (file names, e.g. phyre_devbench_results.py)")
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"))
    ap.add_argument("--timeout", type=int, default=1800, help="seconds one block's command may run")
    ap.add_argument("--show-diff", action="store_true", help="print the differing lines")
    ap.add_argument("--section", default=None,
                    help="also write the verdicts as a table into this block of --results (its own block is never rerun)")
    a = ap.parse_args()
    results = Path(a.results)
    chosen = [(n, c, s) for n, c, s in blocks(results)
              if (not a.block or n in a.block) and (not a.script or (s and Path(s).name in a.script))
              and Path(s or "").name != Path(__file__).name]
    unknown = sorted(set(a.block) - {n for n, _, _ in chosen})
    if unknown:
        raise SystemExit(f"--block {unknown}: no such block in {results} (or not written by --script)")
    if not chosen:
        raise SystemExit(f"--script {a.script}: no block of {results} is written by these scripts")
    differ, rows = 0, []
    for name, command, script in chosen:
        if command is None:
            verdict, diff = "not rerunnable (its first line names no `python scripts/...` command)", []
        else:
            verdict, diff = rerun(name, command, results, a.timeout)
        differ += verdict.startswith("differs")
        rows.append(f"| `{name}` | {f'`{script}`' if script else '—'} | {verdict} |")
        print(f"{name}: {verdict}", flush=True)
        if diff and a.show_diff:
            print("\n".join(diff[2:]))
    if a.section:
        cmd = "python scripts/results/regenerate.py " + " ".join(shlex.quote(x) for x in sys.argv[1:])
        publish(str(results), a.section, [f"Produced {datetime.date.today()} on {machine()} by `{cmd}`:", "",
                                          "| block | written by | regenerated |", "| --- | --- | --- |", *rows])
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
