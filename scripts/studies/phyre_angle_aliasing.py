"""How often 1-s frames alias an object's rotation: the training targets of the sparse recipe.

    .venv/bin/python scripts/studies/phyre_angle_aliasing.py --data data/generated/phyre/within1_a30_s6 \
        --section phyre-angle-aliasing

The data's angles are phyre's, wrapped to one turn; the loader unwraps them over time
(``states.shard_angles``). On dense frames (``--data`` must be recorded with a stride that divides 60) the
unwrapped rotation is the true one unless an object turns more than half a turn between two frames; on the
1-s frames of the sparse recipe (every ``60 / stride``-th frame of the same rollouts) any object that turns
more than half a turn in one second gets a rotation off by whole turns, and the model learns that target.
This counts, over the real frames of movable objects, the 1-s steps whose true turn exceeds half a turn
(discs, whose masks do not show their rotation, apart from the rest) and the rollouts with at least one.
"""
from __future__ import annotations

import argparse
import datetime

import numpy as np
from tqdm import tqdm

from nff_vision.domains.phyre.api import one_second_step
from nff_vision.domains.phyre.dataset import PhyreDataset
from nff_vision.domains.phyre.states import disc_radii, is_movable
from nff_vision.report import machine, replace_section


def one_second_turns(shard, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per 1-s step of every rollout's movable objects: the true turn (rad, from the dense frames), whether the
    object is a disc, and the rollout index; ``[M]`` each."""
    raw = shard.features[..., 2].astype(np.float64) * 2 * np.pi  # [K, T, N], wrapped
    dense = np.unwrap(raw, axis=1)[:, ::k]  # the true rotation at the 1-s frames
    step = np.diff(dense, axis=1)  # [K, T1 - 1, N]
    n_real = (shard.lengths.astype(np.int64) - 1) // k  # 1-s steps within each rollout's real frames
    real = np.arange(step.shape[1])[None, :] < n_real[:, None]  # [K, T1 - 1]
    movable = is_movable(shard.colors())  # [N]
    disc = np.stack([disc_radii(shard.shapes(j)) > 0 for j in range(len(shard))])  # [K, N]
    keep = real[:, :, None] & movable[None, None, :]
    rollout = np.broadcast_to(np.arange(len(shard))[:, None, None], step.shape)
    return step[keep], np.broadcast_to(disc[:, None, :], step.shape)[keep], rollout[keep]


def measure(data: str) -> dict:
    ds = PhyreDataset(data)
    k = one_second_step(ds.config.stride, data)
    if k == 1:
        raise SystemExit(f"{data}: recorded at stride {ds.config.stride}, 1 s apart already; this needs dense frames")
    rows = {"discs": [0, 0, 0, 0, 0.0], "other objects": [0, 0, 0, 0, 0.0]}  # steps, aliased, rollouts, any, max
    for i in tqdm(range(len(ds)), desc="shards"):
        shard = ds.shard(i, images=False)
        turn, disc, rollout = one_second_turns(shard, k)
        for name, sel in (("discs", disc), ("other objects", ~disc)):
            t, r = np.abs(turn[sel]), rollout[sel]
            row = rows[name]
            row[0] += len(t)
            row[1] += int((t > np.pi).sum())
            row[2] += len(np.unique(r))
            row[3] += len(np.unique(r[t > np.pi]))
            row[4] = max(row[4], float(t.max(initial=0.0)))
    return {"data": data, "stride": ds.config.stride, "rows": rows}


def block(res: dict, command: str) -> str:
    lines = [f"Produced {datetime.date.today()} on {machine()} by `{command}` (the 1-s frames: one "
             f"of every {60 // res['stride']} frames of the dense data, as the sparse recipe records them):", "",
             "| movable objects | 1-s steps | steps turning more than half a turn (aliased by 1-s frames) | "
             "rollouts with such an object | of them with at least one such step | largest turn in 1 s (rad) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for name, (steps, bad, rolls, any_bad, biggest) in res["rows"].items():
        lines.append(f"| {name} | {steps} | {bad} ({bad / max(steps, 1):.1%}) | {rolls} | {any_bad} "
                     f"({any_bad / max(rolls, 1):.1%}) | {biggest:.1f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="a dataset recorded densely (stride dividing 60, below 60)")
    ap.add_argument("--results", default="docs/RESULTS.md", help="the file whose section is rewritten")
    ap.add_argument("--section", default="", help="write the table into this <!-- section:begin/end --> block")
    a = ap.parse_args()
    res = measure(a.data)
    command = f"python scripts/studies/phyre_angle_aliasing.py --data {a.data}" + (
        f" --section {a.section}" if a.section else "")
    text = block(res, command)
    print(text)
    if a.section:
        replace_section(a.results, a.section, text)


if __name__ == "__main__":
    main()
