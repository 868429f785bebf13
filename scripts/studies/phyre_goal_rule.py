"""Checks the analytic scorer's premises and chooses its constants (goal.WINDOW, goal.TOLERANCE_PX).

    .venv/bin/python scripts/studies/phyre_goal_rule.py --data data/generated/phyre/ball_cross_template_fold1

1. Every ball-tier task (all 25 templates, train + dev + test of cross fold 1 = 2,500 tasks) has one goal
   relation, TOUCHING, and exactly one green and one blue-or-purple object.
2. On real rollouts of every ``--every``-th shard, the rule "gap <= tolerance in ``window`` consecutive
   frames" is compared with phyre's solved label for a grid of windows and tolerances.
"""
from __future__ import annotations

import argparse
import collections

import numpy as np

from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.domains.phyre.dataset import PhyreDataset
from nff_vision.domains.phyre.goal import BLUE, GREEN, PURPLE, goal_gap, goal_score
from nff_vision.domains.phyre.masks import object_colors
from nff_vision.domains.phyre.states import BankBuilder, shard_motion, shard_states

TOUCHING = 6  # phyre.SpatialRelationship.TOUCHING


def check_tasks() -> None:
    with PhyreWorker() as w:
        fold = w.get_fold("ball_cross_template", 1)
        tasks = sorted(fold["train"] + fold["dev"] + fold["test"])
        rels = collections.Counter(tuple(r) for r in w.relationships(tasks))
        _, _, feats = w.init(tasks)
    kinds = collections.Counter()
    for f in feats:
        c = object_colors(f)
        kinds[(int((c == GREEN).sum()), int(((c == BLUE) | (c == PURPLE)).sum()))] += 1
    print(f"{len(tasks)} tasks; goal relations {dict(rels)} (6 = TOUCHING); "
          f"(green, blue-or-purple) object counts {dict(kinds)}")


def sweep(data: str, every: int) -> None:
    ds = PhyreDataset(data)
    gaps, labels = [], []
    for i in range(0, len(ds), every):
        shard = ds.shard(i)
        bank = BankBuilder()
        st = shard_states(shard, bank)
        com, rot = shard_motion(shard)
        gaps.append(goal_gap(bank.build(), st["obj_id"], shard.colors(), com, rot))
        labels.append(shard.statuses > 0)
    gap, label = np.concatenate(gaps), np.concatenate(labels)
    print(f"{len(label)} real rollouts of {len(gaps)} tasks ({label.mean():.0%} solved); rule vs phyre's label:")
    print("window  tolerance px  agreement  false +  false -")
    for window in (1, 2, 3, 4):
        for tol in (0.5, 1.0, 1.5, 2.5, 4.0):
            pred = goal_score(gap, window) >= -tol
            print(f"{window:6d}  {tol:12.1f}  {(pred == label).mean():9.3f}  {(pred & ~label).mean():7.3f}  "
                  f"{(~pred & label).mean():7.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="data/generated/phyre/ball_cross_template_fold1")
    ap.add_argument("--every", type=int, default=7, help="use every n-th shard")
    a = ap.parse_args()
    check_tasks()
    sweep(a.data, a.every)


if __name__ == "__main__":
    main()
