"""The impulse solver on hand-made scenes (gravity and the solver alone, the network silent): a bar dropped flat
onto a static bar at several speeds, and a short bar set down on a static support 8 px or 3 px thick (phyre's
thin lines: the V of 00010, a jar's walls), with and without speculative contacts and the contact manifold
(``PhyreNFFConfig.speculative_margin``, ``impulse_manifold``). Writes the block ``phyre-rigid-contact``.

    .venv/bin/python scripts/studies/phyre_rigid_contact.py
"""
from __future__ import annotations

import argparse
import datetime
from pathlib import Path

import torch

from nff_vision.domains.phyre.scenes import BAR_Y, BLACK, GRAY, scene, silent
from nff_vision.domains.phyre.states import SCENE
from nff_vision.report import machine, replace_section
from nff_vision.runtime import configure

ROOT = Path(__file__).resolve().parents[2]

SOLVERS = {"contacts once overlapping, one point per pair (every checkpoint before 2026-12-25)": {},
           "speculative contacts (0.06) and a contact manifold": {"speculative_margin": 0.06, "impulse_manifold": True},
           "the same, an SDF at every pixel (sdf_cell 1), 0.25-px slop, 16 iterations":
               {"speculative_margin": 0.06, "impulse_manifold": True, "sdf_cell": 1, "contact_slop_px": 0.25,
                "impulse_iterations": 16}}
SPEEDS = (100.0, 200.0, 300.0, 400.0)  # px/s, dropped from speed / 10 px above (one 0.1-s flight)


def drop(speed: float, cfg: dict) -> tuple[float, float]:
    """Final height (px) and largest turn (deg) over 2 s of a bar falling flat at ``speed`` onto a static bar."""
    model, q0, ctx = scene([("bar", BLACK, 128.0, BAR_Y), ("bar", GRAY, 128.0, BAR_Y + 8 + speed / 10)],
                           project=False, contact_solver="impulse", **cfg)
    qd0 = torch.zeros_like(q0)
    qd0[0, 1, 1] = -speed / SCENE
    with torch.no_grad():
        q, _ = silent(model).rollout(q0, qd0, ctx, torch.linspace(0, 2, 41))
    extent = model.prepare(ctx, q0)["extent"][0, 1]
    return float(q[0, -1, 1, 1]) * SCENE, float((q[0, :, 1, 2] / extent).abs().max()) * 57.2958


SUPPORTS = {"bar": 8.0, "line": 3.0}  # scenes' static supports and their thickness (px)


def set_down(support: str, speed: float, cfg: dict) -> tuple[float, float]:
    """Height (px) above ``support``'s centre of a short bar (60 × 8 px) falling flat onto it at ``speed`` from
    one 0.1-s flight above it (0.5 px above at rest), after 3 s, and the lowest over those 3 s."""
    top = BAR_Y + SUPPORTS[support] / 2 + 4 + 0.5 + speed / 10
    model, q0, ctx = scene([(support, BLACK, 128.0, BAR_Y), ("short bar", GRAY, 128.0, top)], project=False,
                           contact_solver="impulse", **cfg)
    qd0 = torch.zeros_like(q0)
    qd0[0, 1, 1] = -speed / SCENE
    with torch.no_grad():
        q, _ = silent(model).rollout(q0, qd0, ctx, torch.linspace(0, 3, 61))
    y = q[0, :, 1, 1] * SCENE - BAR_Y
    return float(y[-1]), float(y.min())


def main() -> None:
    configure()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"), help="\"\" = print only")
    a = ap.parse_args()
    lines = [f"Produced {datetime.date.today().isoformat()} on {machine()} by "
             "`python scripts/studies/phyre_rigid_contact.py`. A bar (120 × 8 px) falls flat onto a static bar; "
             f"resting on top its centre is at {BAR_Y + 8:g} px (the solver tolerates 1 px of overlap).", "",
             "| solver | speed (px/s) | final height (px) | largest turn (deg) |", "| --- | --- | --- | --- |"]
    for name, cfg in SOLVERS.items():
        for v in SPEEDS:
            y, turn = drop(v, cfg)
            lines.append(f"| {name} | {v:g} | {y:.1f} | {turn:.1f} |")
    lines += ["", "A short bar (60 × 8 px) set down on a static support, at rest or falling flat onto it at 100 or 200 px/s "
              "(from one 0.1-s flight above); resting on top its "
              "centre is 8 px (on the bar) or 5.5 px (on the line) above the support's centre, and below the "
              "support's centre it has passed through:", "",
              "| solver | support | speed (px/s) | height after 3 s (px) | lowest (px) |", "| --- | --- | --- | --- | --- |"]
    for name, cfg in SOLVERS.items():
        for support, thickness in SUPPORTS.items():
            for v in (0.0, 100.0, 200.0):
                y, low = set_down(support, v, cfg)
                lines.append(f"| {name} | {support} ({thickness:g} px) | {v:g} | {y:.1f} | {low:.1f} |")
    block = "\n".join(lines)
    print(block)
    if a.results:
        replace_section(a.results, "phyre-rigid-contact", block)


if __name__ == "__main__":
    main()
