"""One trained N-body field under several test-time integrators: Table 1 and backward planning per integrator.

    python scripts/studies/nbody_test_integrators.py --ckpt runs/inv/full5000/model.pt \
        --integrator verlet:0.1 --integrator verlet:0.02 --integrator adaptive:1e-6 [--results docs/RESULTS.md]

Each integrator's evaluation and planning (``nff_vision.domains.nbody.api``, the same calls as
``nff nbody evaluate`` / ``plan --integrator M``) is kept as ``<out>/<M>.json`` and reused when present, so an
interrupted run resumes; the table goes between ``<!-- nbody-test-integrators:begin -->`` and ``:end -->``
(``--section`` names other markers).
"""
from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

from nff_vision.core.integrate import IntegratorConfig
from nff_vision.domains.nbody.api import evaluate, plan
from nff_vision.io import write_json
from nff_vision.report import machine, publish
from nff_vision.runtime import configure

SETTINGS = ("within_T", "within_3T", "cross_3T")
PAPER = "| paper's NFF (Euler 1e-3) | 0.097 | 0.525 | 1.226 | 1.418 | — | 0.067 | 0.140 | — |"


def measure(ckpt: str, data: str, spec: str, path: Path) -> dict:
    """``{"evaluate": ..., "plan": ...}`` of ``ckpt`` integrated by ``spec``, from ``path`` when it is there."""
    if path.exists():
        return json.loads(path.read_text())
    integ = IntegratorConfig.parse(spec)
    res = {"evaluate": evaluate(ckpt, data, integrator=integ), "plan": plan(ckpt, data, integrator=integ)}
    write_json(path, res)
    return res


def row(spec: str, res: dict) -> str:
    ev, pl = res["evaluate"], res["plan"]
    rmse = [f"{ev[s]['rmse']:.3f} ± {ev[s]['rmse_sem']:.3f}" for s in SETTINGS]
    nfe = ev["cross_3T"]["nfe_per_frame"]
    return (f"| {spec} | {' | '.join(rmse)} | {ev['cross_3T']['fpe']:.3f} | {nfe:.1f} | "
            f"{pl['within']['mse']:.3f} ± {pl['within']['mse_sem']:.3f} | {pl['cross']['mse']:.3f} ± {pl['cross']['mse_sem']:.3f} | "
            f"{ev['cross_3T']['rollout_s'] + pl['cross']['wall_s']:.0f} |")


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--data", default="data/nbody")
    ap.add_argument("--integrator", action="append", required=True, metavar="METHOD[:STEP]")
    ap.add_argument("--out", default="out/results/nbody/test_integrators")
    ap.add_argument("--results", default="docs/RESULTS.md", help='"" = print only')
    ap.add_argument("--section", default="nbody-test-integrators", help="the docs/RESULTS.md markers to write between")
    a = ap.parse_args()
    rows = [row(spec, measure(a.ckpt, a.data, spec, Path(a.out) / f"{spec}.json")) for spec in a.integrator]
    cmd = " ".join(["python scripts/studies/nbody_test_integrators.py --ckpt", a.ckpt, *(f"--integrator {s}" for s in a.integrator),
                    *([f"--out {a.out} --section {a.section}"] if a.section != "nbody-test-integrators" else [])])
    publish(a.results, a.section, [
        f"Produced {datetime.date.today().isoformat()} on {machine()} by `{cmd}` (RMSE ± SEM over positions, 200 "
        "trajectories per split; planning MSE over positions and velocities of the state recovered at t = 0 from "
        "step 50; evaluations per frame of the cross rollouts; seconds of one thread for the cross rollouts and "
        "the cross planning; JSON per integrator in " + f"`{a.out}`):", "",
        "| test-time integrator | within [0,T] RMSE | within [0,3T] RMSE | cross RMSE | cross FPE | evaluations / frame "
        "(cross) | plan within | plan cross | cross s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |", *rows, PAPER])


if __name__ == "__main__":
    main()
