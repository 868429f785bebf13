"""Pictures of the learned N-body force field."""
from __future__ import annotations

import os
from typing import Any

from ...io import atomic_path


def plot_field(res: dict[str, Any], path: str | os.PathLike) -> None:
    """Radial force vs distance (learned and Newton's 1/r^2, log-log) and the relative error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = res["distance"]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax.loglog(r, res["newton"], "k--", label=r"Newton $G m_1 m_2 / r^2$")
    ax.loglog(r, [max(v, 1e-6) for v in res["learned_radial"]], "C0-", label="NFF (toward centre)")
    ax.loglog(r, [max(v, 1e-6) for v in res["learned_tangential"]], "C1:", label="NFF (tangential)")
    ax.axvspan(1, 3, color="0.9", label="training radii")
    ax.set_xlabel("distance r")
    ax.set_ylabel("force on test body")
    ax.set_title(f"central mass {res['central_mass']}, test mass {res['test_mass']}")
    ax.legend()
    ax2.semilogy(r, res["relative_error"], "C3-")
    ax2.axvspan(1, 3, color="0.9")
    ax2.set_xlabel("distance r")
    ax2.set_ylabel("|F_nff - F_newton| / F_newton")
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def plot_rollouts(true, pred, valid, path: str | os.PathLike, n: int = 4, title: str = "") -> None:
    """x-y paths of ``n`` trajectories: truth (solid) and the model's rollout (dashed). ``[S, T, N, 3]``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(n, len(true))
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.6), squeeze=False)
    for k, ax in enumerate(axes[0]):
        for j in range(true.shape[2]):
            if not valid[k, j]:
                continue
            ax.plot(true[k, :, j, 0], true[k, :, j, 1], "-", color=f"C{j}", lw=1.5)
            ax.plot(pred[k, :, j, 0], pred[k, :, j, 1], "--", color=f"C{j}", lw=1.2)
            ax.plot(true[k, 0, j, 0], true[k, 0, j, 1], "o", color=f"C{j}", ms=4)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"trajectory {k}", fontsize=9)
    fig.suptitle(title or "truth (solid) vs NFF rollout (dashed)", fontsize=10)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
