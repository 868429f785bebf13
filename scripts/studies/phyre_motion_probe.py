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

import argparse
import datetime
import shlex
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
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
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", required=True, metavar="NAME=CKPT", help="a model (repeatable)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=model.KEY=VALUE",
                    help="a test-time change to run NAME's model config (repeatable), e.g. "
                         "'dense + impulses=model.contact_solver=impulse'")
    ap.add_argument("--tasks-per-template", type=int, default=4, help="solved tasks per template (default 4)")
    ap.add_argument("--bench", default=None, help="the benchmark file (default: the benchmark of record)")
    ap.add_argument("--section", default="phyre-motion-probe", help="the <!-- NAME:begin/end --> block to rewrite")
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"), help='"" = print only')
    a = ap.parse_args()

    from tqdm import tqdm

    from nff_vision.core.checkpoint import fingerprint, load_model
    from nff_vision.domains.phyre import devbench
    from nff_vision.domains.phyre.api import action_shard, predict_shard
    from nff_vision.domains.phyre.bridge import PhyreWorker
    from nff_vision.domains.phyre.dataset import action_cache
    from nff_vision.io import write_json
    from nff_vision.report import machine, named_runs, publish

    runs = named_runs(a.run)
    changes = {name: [] for name, _ in runs}
    for item in a.set:
        name, _, change = item.partition("=")
        if name not in changes or not change:
            raise SystemExit(f"--set {item!r}: expected NAME=model.KEY=VALUE with NAME one of {sorted(changes)}")
        changes[name].append(change)
    models = {name: devbench.with_overrides(load_model(ckpt, domain="phyre"), changes[name]).eval()
              for name, ckpt in runs}
    bench = devbench.load(a.bench or devbench.DEFAULT)
    rows: dict[str, list[dict]] = {name: [] for name, _ in runs}
    with PhyreWorker() as w:
        todo = bench.first_solutions(action_cache(w), a.tasks_per_template)
        for task, action in tqdm(todo, desc="probe"):
            shard = action_shard(w, task, action)
            real = motion(shard, None)
            for name, model in models.items():
                rows[name].append({"task": task, "real": real, "pred": motion(shard, predict_shard(model, shard))})
    res = {"cases": [t for t, _ in todo], "runs": {}}
    for name, ckpt in runs:
        per_template = {}
        for template in sorted({r["task"].split(":")[0] for r in rows[name]}):
            per_template[template] = summarize([r for r in rows[name] if r["task"].startswith(template)])
        res["runs"][name] = {"nff": fingerprint(ckpt), "all": summarize(rows[name]), "per_template": per_template}
    write_json(ROOT / "out" / "results" / f"{a.section}.json", res)
    cmd = "python scripts/studies/phyre_motion_probe.py " + " ".join(shlex.quote(x) for x in sys.argv[1:])
    lines = [f"Produced {datetime.date.today()} on {machine()} by `{cmd}`: the first solving candidate of "
             f"{len(todo)} benchmark tasks ({a.tasks_per_template} per template), real rollout beside the "
             f"prediction; movers moved > {MOVED_PX:g} px by {MOVE_S} s in reality (the placed ball excepted), "
             f"turners turned > {TURNED_DEG:g}° by {TURN_S} s; still moving: moved > {REST_PX:g} px over the last "
             "real second (every movable object).", "",
             "| run | template | movers | set in motion | turners | turning the right way | centre error 1 s / 3 s, px "
             "| still moving at the end, predicted / real (%) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, _ in runs:
        r = res["runs"][name]
        for template, s in [("all", r["all"]), *r["per_template"].items()]:
            lines.append(f"| {name} | {template} | {s['movers']} | {s['set_in_motion']:.2f} | {s['turners']} | "
                         f"{s['right_turn']:.2f} | {s['err1_px']:.0f} / {s['err3_px']:.0f} | "
                         f"{100 * s['still_moving_pred']:.0f} / {100 * s['still_moving_real']:.0f} |")
    publish(a.results, a.section, lines)


if __name__ == "__main__":
    main()
