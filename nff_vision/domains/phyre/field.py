"""The force field a red ball feels, true and learned (the paper's Fig. 3(a)).

The red ball is placed, at rest, at every point of an ``n × n`` grid over the scene. Its acceleration over
the first ``h`` seconds is the second finite difference of its positions at ``0, h, 2h`` — from the real
simulator for the true field, and from the model's rollout of the same initial scene for the learned one
(the same estimator on both sides, as the paper does). Grid points where phyre rejects the ball (it
overlaps an object) have no value.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .dataset import STEPS_PER_S, GenerateConfig, Shard, shard_arrays
from .masks import SIZE


def grid_actions(n: int, radius: float) -> np.ndarray:
    """``[n * n, 3]`` actions (x, y, r): cell centres of an ``n × n`` grid, row-major from the bottom."""
    c = (np.arange(n) + 0.5) / n
    y, x = np.meshgrid(c, c, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), np.full(n * n, radius)], 1)


def second_difference(pos: np.ndarray, h: float) -> np.ndarray:
    """``[K, 2]`` acceleration from positions ``[K, 3, 2]`` at ``0, h, 2h``."""
    return (pos[:, 2] - 2 * pos[:, 1] + pos[:, 0]) / h ** 2


def true_field(worker, task_id: str, actions: np.ndarray, steps: int = 6, chunk: int = 256
               ) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration ``[K, 2]`` (px/s²) of the red ball from the real simulator over ``steps`` simulator steps
    (1/60 s each), NaN where invalid; and the validity ``[K]``."""
    handle, _, _ = worker.init([task_id])
    acc = np.full((len(actions), 2), np.nan)
    valid = np.zeros(len(actions), bool)
    for i in range(0, len(actions), chunk):
        part = actions[i:i + chunk]
        roll = worker.simulate(handle, 0, part, stride=steps, need_images=False, need_featurized_objects=True)
        for j, f in enumerate(roll.split("features")):
            if roll.statuses[j] == 0 or len(f) < 3:
                continue  # invalid, or a rollout that stopped before 2h
            valid[i + j] = True
            acc[i + j] = second_difference(f[None, :3, -1, :2].astype(np.float64) * SIZE, steps / STEPS_PER_S)[0]
    return acc, valid


def learned_field(model, worker, task_id: str, actions: np.ndarray, valid: np.ndarray, steps: int = 6
                  ) -> np.ndarray:
    """Acceleration ``[K, 2]`` (px/s²) of the red ball in the model's rollout from each initial scene."""
    from .api import predict_shard

    first = int(np.flatnonzero(valid)[0])
    handle, _, _ = worker.init([task_id])
    roll = worker.collect_one(handle, 0, actions[first])
    one = shard_arrays(task_id, roll, actions[first], np.array([-1]), GenerateConfig().frames)
    idx = np.flatnonzero(valid)
    arrays = {k: (np.repeat(v[:, :1], len(idx), 0) if k in ("images", "features", "poses", "velocities")
                  else np.repeat(v, len(idx), 0) if k in ("actions", "cache_index", "statuses", "lengths", "ball_radius")
                  else v) for k, v in one.items()}
    arrays["features"][:, 0, -1, :2] = actions[idx, :2]
    arrays["poses"][:, 0, -1, :2] = actions[idx, :2] * SIZE
    arrays["lengths"][:] = 1
    pred = predict_shard(model, Shard(Path(task_id), arrays, stride=steps), frames=3)
    acc = np.full((len(actions), 2), np.nan)
    acc[idx] = second_difference(pred["com"][:, :3, -1], steps / STEPS_PER_S)
    return acc


def agreement(true: np.ndarray, learned: np.ndarray) -> dict[str, float]:
    """Mean cosine between true and learned vectors ``[K, 2]`` (over points where the true field is not ~0)
    and the relative error ``|learned - true| / |true|`` of the whole field."""
    nt, nl = np.linalg.norm(true, axis=1), np.linalg.norm(learned, axis=1)
    big = nt > 0.05 * (nt.max() if len(nt) else 0)
    cos = (true * learned).sum(1)[big] / np.maximum(nt * nl, 1e-12)[big]
    return {"cosine": float(cos.mean()) if big.any() else float("nan"),
            "relative_error": float(np.linalg.norm(learned - true) / max(np.linalg.norm(true), 1e-12))}


def plot_fields(path: str | Path, panels: list[dict], n: int) -> None:
    """One column per task: the scene with the true field (top) and the learned field (bottom).

    Each panel: ``task``, ``image`` (colour codes [256, 256], row 0 at the bottom), ``true`` and ``learned``
    accelerations ``[n * n, 2]``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .masks import to_rgb

    fig, axes = plt.subplots(2, len(panels), figsize=(4 * len(panels), 8), squeeze=False)
    every = max(1, n // 32)  # at most 32 × 32 arrows per panel
    c = (np.arange(n) + 0.5) / n * SIZE
    x, y = (g[::every, ::every] for g in np.meshgrid(c, c))
    for j, p in enumerate(panels):
        # the true field's 95th-percentile magnitude spans 0.8 arrow spacings, on both rows
        m95 = np.nanpercentile(np.linalg.norm(p["true"], axis=1), 95)
        scale = (m95 if m95 > 0 else 1.0) / (0.8 * every * SIZE / n)
        for i, key in enumerate(("true", "learned")):
            ax = axes[i, j]
            ax.imshow(to_rgb(p["image"]), extent=(0, SIZE, 0, SIZE), alpha=0.5)
            a = np.ma.masked_invalid(p[key].reshape(n, n, 2)[::every, ::every])
            arrows = ax.quiver(x, y, a[..., 0], a[..., 1], np.ma.sqrt((a ** 2).sum(-1)), angles="xy",
                               scale_units="xy", scale=scale, cmap="viridis", width=0.004)
            arrows.set_clim(0, 1.5 * m95)  # one colour scale for the true and the learned field
            ax.set_xlim(0, SIZE)
            ax.set_ylim(0, SIZE)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{p['task']} {'ground truth' if key == 'true' else 'learned'}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
