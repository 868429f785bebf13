"""Do the predicted contacts set the right objects in motion, turning the right way? A probe of chains of events.

    .venv/bin/python scripts/studies/phyre_motion_probe.py --run shipped=models/phyre/nff.pt \
        --run "third law=runs/d2/third_law_reduced/model.pt" --section phyre-motion-probe

For the first solving candidate (in cache order) of the first ``--tasks-per-template`` tasks of each template
of the development benchmark, the real simulator's rollout (frames 1 s apart) is set beside each model's
prediction from the same initial state. Per model, over the movable objects:

- set in motion: of the objects the real rollout moves more than ``MOVED_PX`` by ``MOVE_S`` (or its last
  frame; the placed ball excepted), the share the prediction moves that far;
- turning the right way: of the objects that really turn more than ``TURNED_DEG`` by ``TURN_S``, the share
  whose predicted rotation then has the same sign;
- centre error at 1 s and 3 s (median over the objects that really move, px);
- still moving at the end: of all movable objects (the placed ball included), the share that moves more than
  ``REST_PX`` over the last second of the real rollout, predicted and real (real objects come to rest;
  predicted ones may keep creeping).

A scene whose solution is a chain (one object strikes or tips another) fails the first two when the
momentum is not passed on. The JSON is kept under out/results/<section>.json.
"""
from __future__ import annotations

import numpy as np

MOVED_PX = 10.0
TURNED_DEG = 10.0
MOVE_S, TURN_S = 5, 2  # frames are 1 s apart
REST_PX = 1.0  # an object that moves less than this over the last real second has come to rest


def motion(shard, pred: dict[str, np.ndarray] | None) -> dict[str, np.ndarray]:
    """Per movable object but the placed ball: displacement at ``MOVE_S`` and rotation at ``TURN_S`` (real, or
    predicted with ``pred``), and the centre error at 1 s and 3 s; per movable object, the placed ball
    included: the displacement over the last real second (``last``)."""
    from nff_vision.domains.phyre.states import SCENE, is_movable

    n = int(shard.lengths[0])
    f = shard.features[0].astype(np.float64)  # [T, N, F]: x, y in scene units, angle / 2 pi
    movable = is_movable(shard.colors())
    keep = movable.copy()
    keep[-1] = False  # the placed ball moves by construction
    tm, tt, t1, t3 = (min(t, n - 1) for t in (MOVE_S, TURN_S, 1, 3))
    com = f[:n, :, :2] * SCENE
    real_turn = np.angle(np.exp(2j * np.pi * (f[tt, :, 2] - f[0, :, 2])))
    last = slice(max(n - 2, 0), n)  # the last real second
    out = {"moved": np.linalg.norm(com[tm] - com[0], axis=-1)[keep], "turn": real_turn[keep],
           "last": np.linalg.norm(np.diff(com[last], axis=0).sum(0), axis=-1)[movable]}
    if pred is not None:
        p = pred["com"][0]
        out = {"moved": np.linalg.norm(p[tm] - p[0], axis=-1)[keep], "turn": pred["rotation"][0, tt][keep],
               "err1": np.linalg.norm(p[t1] - com[t1], axis=-1)[keep], "err3": np.linalg.norm(p[t3] - com[t3], axis=-1)[keep],
               "last": np.linalg.norm(np.diff(p[last], axis=0).sum(0), axis=-1)[movable]}
    return out


def summarize(rows: list[dict]) -> dict[str, float]:
    """Shares and medians over every case's objects (see the module doc)."""
    moved = np.concatenate([r["real"]["moved"] > MOVED_PX for r in rows])
    pred_moved = np.concatenate([r["pred"]["moved"] > MOVED_PX for r in rows])
    turned = np.concatenate([np.abs(r["real"]["turn"]) > np.radians(TURNED_DEG) for r in rows])
    same = np.concatenate([np.sign(r["pred"]["turn"]) == np.sign(r["real"]["turn"]) for r in rows])
    err = {k: np.concatenate([r["pred"][k][r["real"]["moved"] > MOVED_PX] for r in rows]) for k in ("err1", "err3")}
    still = {side: np.concatenate([r[side]["last"] > REST_PX for r in rows]) for side in ("pred", "real")}
    return {"movers": int(moved.sum()), "set_in_motion": float(pred_moved[moved].mean()) if moved.any() else float("nan"),
            "turners": int(turned.sum()), "right_turn": float(same[turned].mean()) if turned.any() else float("nan"),
            "err1_px": float(np.median(err["err1"])) if len(err["err1"]) else float("nan"),
            "err3_px": float(np.median(err["err3"])) if len(err["err3"]) else float("nan"),
            "still_moving_pred": float(still["pred"].mean()), "still_moving_real": float(still["real"].mean())}


def main() -> None:
    from nff_vision.domains.phyre import devbench

    a = devbench.probe_parser(__doc__, "phyre-motion-probe").parse_args()

    from nff_vision.domains.phyre.api import predict_shard

    runs, models = devbench.probe_models(a.run, a.set)
    rows: dict[str, list[dict]] = {name: [] for name, _ in runs}
    cases = []
    for task, shard in devbench.probe_cases(a.bench, a.tasks_per_template, "probe"):
        cases.append(task)
        real = motion(shard, None)
        for name, model in models.items():
            rows[name].append({"task": task, "real": real, "pred": motion(shard, predict_shard(model, shard))})
    intro = (f"the first solving candidate of {len(cases)} benchmark tasks ({a.tasks_per_template} per template), "
             f"real rollout beside the prediction; movers moved > {MOVED_PX:g} px by {MOVE_S} s in reality (the "
             f"placed ball excepted), turners turned > {TURNED_DEG:g}° by {TURN_S} s; still moving: moved > "
             f"{REST_PX:g} px over the last real second (every movable object).")
    columns = ["movers", "set in motion", "turners", "turning the right way", "centre error 1 s / 3 s, px",
               "still moving at the end, predicted / real (%)"]
    devbench.probe_publish(
        "scripts/studies/phyre_motion_probe.py", a.section, a.results, runs, rows, summarize, intro, columns,
        lambda s: [f"{s['movers']}", f"{s['set_in_motion']:.2f}", f"{s['turners']}", f"{s['right_turn']:.2f}",
                   f"{s['err1_px']:.0f} / {s['err3_px']:.0f}",
                   f"{100 * s['still_moving_pred']:.0f} / {100 * s['still_moving_real']:.0f}"])

if __name__ == "__main__":
    main()
