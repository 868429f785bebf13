"""PHYRE dataset generation throughput with 1 and 2 workers, measured in one run on the same tasks.

Generates the same small dataset (default: 4 tasks of each of templates 00000 and 00001, 30 actions) into
two scratch directories, first with one worker, then with two, and prints trajectories/s and the ratio.
The action cache is built (or read) before timing. The two results must be byte-identical.

    .venv/bin/python scripts/bench/bench_phyre_generate.py
"""
from __future__ import annotations

import argparse
import filecmp
import tempfile
import time
from pathlib import Path

from nff_vision.domains.phyre.dataset import GenerateConfig, generate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--templates", default="00000,00001")
    p.add_argument("--tasks-per-template", type=int, default=4)
    p.add_argument("--actions-per-task", type=int, default=30)
    args = p.parse_args()
    cfg = GenerateConfig(template_ids=tuple(args.templates.split(",")), tasks_per_template=args.tasks_per_template,
                         actions_per_task=args.actions_per_task)
    with tempfile.TemporaryDirectory() as tmp:
        generate(Path(tmp) / "warm", GenerateConfig(template_ids=cfg.template_ids[:1], tasks_per_template=1,
                                                     actions_per_task=2), workers=1, progress=False)
        rate = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            ds = generate(Path(tmp) / f"w{workers}", cfg, workers=workers, progress=False)
            wall = time.perf_counter() - t0
            n = sum(len(e["statuses"]) for e in ds.entries)
            rate[workers] = n / wall
            print(f"workers={workers}: {len(ds)} tasks, {n} trajectories in {wall:.1f} s = {rate[workers]:.1f} trajectories/s")
        same = all(filecmp.cmp(Path(tmp) / "w1" / "shards" / f.name, f, shallow=False)
                   for f in sorted((Path(tmp) / "w2" / "shards").iterdir()))
        print(f"2 workers / 1 worker: {rate[2] / rate[1]:.2f}x; shards byte-identical: {same}")


if __name__ == "__main__":
    main()
