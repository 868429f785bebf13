"""Force responses of a trained I-PHYRE model under controlled variations (the paper's Fig. A1).

Each probe is a two-object scene — a static block (object 0) and a ball of radius 20 px (object 1) — where
one quantity varies and everything else is fixed; the reported force is the model's acceleration of the
ball minus gravity (canvas units / s², y down), i.e. what the block does to it.

- ``support``: a ball resting on a horizontal block at varying heights (gap from -4 to +20 px)
- ``angle``: a ball touching a block tilted from 0° to 90°
- ``impact``: a ball touching a horizontal block, falling onto it at varying speeds
- ``spring``: a ball hanging 100 px below a block on a spring of iphyre's rest length (20 px), displaced
  sideways; pymunk's law there, -k (|d| - 20 px) d/|d| with k = 1 /s², pulls back with a slope of
  -(1 - 20/100) px/s² per px at small displacements (``SPRING_SLOPE`` in canvas units / s² per px)
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from . import games as G
from .data import ANGLE_SCALE
from .simulate import SPRING

BALL_R, HALF = 20.0, 100.0  # px
SPRING_REST, SPRING_DROP = 20.0, 100.0  # px: iphyre's spring rest length; the probe ball's depth below the block
SPRING_SLOPE = -(1.0 - SPRING_REST / SPRING_DROP) / G.CANVAS  # pymunk's small-displacement slope, see above


def scene(ball_xy: torch.Tensor, block_angle: torch.Tensor, ball_v: torch.Tensor, spring: bool = False):
    """``q, qd, ctx`` of K scenes: the block centred at (300, 300) px, the ball at ``ball_xy`` [K, 2] px."""
    K = len(ball_xy)
    q = torch.zeros(K, 2, 3)
    q[:, 0, :2] = 300.0 / G.CANVAS
    q[:, 0, 2] = block_angle * ANGLE_SCALE
    q[:, 1, :2] = ball_xy / G.CANVAS
    qd = torch.zeros(K, 2, 3)
    qd[:, 1, :2] = ball_v / G.CANVAS
    bond = torch.zeros(K, 2, 2, dtype=torch.long)
    if spring:
        bond[:, 0, 1] = bond[:, 1, 0] = SPRING
    rest = torch.full((K, 2, 2), SPRING_REST / G.CANVAS)
    ctx = {"half_length": torch.tensor([HALF, 0.0]).repeat(K, 1) / G.CANVAS,
           "radius": torch.tensor([G.BAR_RADIUS, BALL_R]).repeat(K, 1) / G.CANVAS,
           "ball": torch.tensor([0.0, 1.0]).repeat(K, 1), "dynamic": torch.tensor([0.0, 1.0]).repeat(K, 1),
           "movable": torch.tensor([0.0, 1.0]).repeat(K, 1), "elim_time": torch.full((K, 2), math.inf),
           "bond": bond, "bond_length": rest, "t0": torch.zeros(K), "t": torch.zeros(()), "mass": torch.ones(K, 2)}
    return q, qd, ctx


@torch.no_grad()
def responses(model: torch.nn.Module, n: int = 61) -> dict[str, Any]:
    """The four probes' varied quantity and the ball's (Fx, Fy) from the block."""
    force = model.force
    gravity = float(force.gravity)
    touch = G.BAR_RADIUS + BALL_R  # centre distance at contact, px
    out: dict[str, Any] = {"gravity": gravity}

    def probe(name, x, xy, angle, v, spring=False):
        q, qd, ctx = scene(xy, angle, v, spring)
        f = force(q, qd, ctx)[:, 1, :2].clone()
        f[:, 1] -= gravity
        out[name] = {"x": x.tolist(), "fx": f[:, 0].tolist(), "fy": f[:, 1].tolist()}

    gap = torch.linspace(-4, 20, n)
    probe("support", gap, torch.stack([torch.full_like(gap, 300.0), 300.0 - touch - gap], -1), torch.zeros(n),
          torch.zeros(n, 2))
    deg = torch.linspace(0, 90, n)
    a = deg * math.pi / 180
    normal = torch.stack([a.sin(), -a.cos()], -1)  # the block's upper normal (y down)
    probe("angle", deg, 300.0 + normal * touch, a, torch.zeros(n, 2))
    speed = torch.linspace(0, 300, n)
    probe("impact", speed, torch.tensor([300.0, 300.0 - touch]).repeat(n, 1), torch.zeros(n),
          torch.stack([torch.zeros(n), speed], -1))
    dx = torch.linspace(-60, 60, n)
    probe("spring", dx, torch.stack([300.0 + dx, torch.full_like(dx, 300.0 + SPRING_DROP)], -1), torch.zeros(n),
          torch.zeros(n, 2), spring=True)
    return out


def plot(res: dict[str, Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {"support": "ball height above contact (px)", "angle": "block angle (deg)",
              "impact": "ball's downward speed (px/s)", "spring": "horizontal displacement (px)"}
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    for ax, (name, xl) in zip(axes, labels.items()):
        r = res[name]
        ax.plot(r["x"], r["fx"], label="Fx")
        ax.plot(r["x"], r["fy"], label="Fy (y down)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel(xl)
        ax.set_title(name)
    axes[0].set_ylabel("acceleration from the block (canvas / s²)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary(res: dict[str, Any]) -> dict[str, float]:
    """Signs a physicist expects, as numbers: support pushes up at contact and vanishes when apart; impact
    grows with speed; the spring pulls back toward rest."""
    s, i, sp = res["support"], res["impact"], res["spring"]
    gap = np.array(s["x"])
    return {"support_at_contact": float(np.interp(0.0, gap, s["fy"])),
            "support_far": float(np.interp(20.0, gap, s["fy"])),
            "impact_slope": float(np.polyfit(i["x"], i["fy"], 1)[0]),
            "spring_slope": float(np.polyfit(sp["x"], sp["fx"], 1)[0])}
