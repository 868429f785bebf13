"""Pictures of I-PHYRE plays: the scene's blocks and balls, true paths (black) beside predicted ones (colour)."""
from __future__ import annotations

import numpy as np
import torch

from . import games as G
from .data import ANGLE_SCALE


def draw_capsules(ax, q: np.ndarray, half: np.ndarray, radius: np.ndarray, colors, alpha: float = 1.0) -> None:
    """Capsules at poses ``q`` ``[N, 3]`` (canvas units, 0.1 θ) on a px axis."""
    from matplotlib.patches import Circle

    for (x, y, a), h, r, c in zip(q, half, radius, colors):
        th = a / ANGLE_SCALE
        dx, dy = np.cos(th) * h * G.CANVAS, np.sin(th) * h * G.CANVAS
        cx, cy = x * G.CANVAS, y * G.CANVAS
        if h > 0:
            ax.plot([cx - dx, cx + dx], [cy - dy, cy + dy], color=c, lw=2 * r * G.CANVAS * 0.36,
                    solid_capstyle="round", alpha=alpha)
        else:
            ax.add_patch(Circle((cx, cy), r * G.CANVAS, color=c, alpha=alpha))


def plot_plays(traj, pred: torch.Tensor, titles: list[str], path: str) -> None:
    """One panel per play: the initial scene, the true centre paths (black dots), the predicted (coloured)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(traj)
    fig, axes = plt.subplots(1, n, figsize=(4 * n, 4), squeeze=False)
    for k, ax in enumerate(axes[0]):
        L, valid = int(traj.length[k]), traj.valid[k].numpy()
        ctx = {key: v[k].numpy() for key, v in traj.ctx.items() if v.dim() >= 2}
        colors = ["tab:red" if b else ("tab:blue" if d else ("0.6" if np.isfinite(e) else "k"))
                  for b, d, e in zip(ctx["ball"], ctx["dynamic"], ctx["elim_time"])]
        keep = np.flatnonzero(valid)
        draw_capsules(ax, traj.q[k, 0, keep].numpy(), ctx["half_length"][keep], ctx["radius"][keep],
                      [colors[i] for i in keep], alpha=0.35)
        for i in keep[ctx["dynamic"][keep] > 0]:
            t = traj.q[k, :L, i, :2].numpy() * G.CANVAS
            p = pred[k, :L, i, :2].numpy() * G.CANVAS
            ax.plot(t[:, 0], t[:, 1], "k.", ms=2)
            ax.plot(p[:, 0], p[:, 1], ".", ms=2, color=colors[i])
        ax.set_xlim(0, G.CANVAS)
        ax.set_ylim(G.CANVAS, 0)
        ax.set_aspect("equal")
        ax.set_title(titles[k], fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
