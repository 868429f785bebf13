"""Names the checkpoint in I-PHYRE planning records written before records kept it (``ckpt_sha256``).

A record gets the checkpoint's sha256 only when the checkpoint replays it: for the checked trials, the
round-1 sequence the checkpoint would execute (``plan.first_pick``) must equal the recorded one. A record
that does not replay is left as it is and named, and the script exits non-zero.

    python scripts/studies/iphyre_plan_fingerprint.py --ckpt models/iphyre/nff.pt --plan runs/iphyre_plan_t20
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tqdm import tqdm

from nff_vision.config import from_dict
from nff_vision.core.checkpoint import fingerprint, load_model
from nff_vision.domains.iphyre.plan import PlanConfig, first_pick
from nff_vision.io import read_json, write_json
from nff_vision.runtime import configure


def main() -> int:
    configure()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--plan", required=True, help="a directory of `nff iphyre plan` records")
    ap.add_argument("--trials", default="last", help="trials to replay: 'last', 'all' or a comma-separated list")
    args = ap.parse_args()
    sha, model = fingerprint(args.ckpt), load_model(args.ckpt)
    bad = []
    for path in tqdm(sorted(Path(args.plan).glob("*.json")), desc="replay"):
        rec = read_json(path)
        if rec.get("ckpt_sha256") == sha:
            continue
        cfg = from_dict(PlanConfig, rec["config"])
        held = len(rec["success_fixed"])
        trials = {"last": [held - 1], "all": range(held)}.get(args.trials) or [int(t) for t in args.trials.split(",")]
        if rec.get("ckpt_sha256") is not None or any(
                first_pick(model, rec["game"], cfg, t) != rec["actions"]["fixed"][t * cfg.rounds] for t in trials):
            bad.append(path.name)
            continue
        write_json(path, {**rec, "ckpt_sha256": sha})
    if bad:
        print(f"not planned by {args.ckpt} (left unchanged): {', '.join(bad)}")
        return 1
    print(f"every record of {args.plan} names {args.ckpt} (sha256 {sha[:12]}…)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
