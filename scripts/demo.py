"""The main job on its small default (PHYRE, real simulator): data -> train -> render -> AUCCESS.

    make demo              # or: .venv/bin/python scripts/demo.py [--out out/demo] [--nff-minutes 4] ...

1. generates rollouts of a few cross-template fold-1 training templates with the real phyre simulator,
2. trains the vision NFF on them for a few minutes (models/phyre/config.json, shortened),
3. trains the rollout classifier on the same real rollouts (models/phyre/classifier.json, shortened),
4. writes a GIF of real vs predicted frames of a held-out task,
5. plans on held-out test tasks of the fold (templates never trained on): candidates ranked by the
   analytic goal scorer and by the classifier, both on NFF-predicted rollouts, submitted to the real
   simulator, AUCCESS beside the random baseline's on the same tasks;
6. does the same with the shipped models (models/phyre/nff.pt, classifier.pt: trained on the full set).

About 10 minutes on 2 cores (9 min measured, peak 2.2 GiB). Data is reused by a second run; models and plans
are redone.
"""
from __future__ import annotations

import argparse
import dataclasses
import shutil
import time
from pathlib import Path

from nff_vision.cli.common import report
from nff_vision.core.checkpoint import fingerprint, load_model
from nff_vision.domains.phyre import api, plan, viz
from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.domains.phyre.dataset import GenerateConfig, generate
from nff_vision.domains.phyre.masks import to_rgb
from nff_vision.io import write_json
from nff_vision.runtime import configure

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("auccess", "auccess_phyre", "solved_at_1", "solved_at_100", "attempts_per_task")


def shortened(exp, epochs: int, minutes: float):
    return dataclasses.replace(exp, train=dataclasses.replace(exp.train, epochs=epochs, max_minutes=minutes))


def plan_and_report(out: Path, nff_ckpt: Path, clf_ckpt: Path, cfg: plan.PlanConfig, name: str) -> dict:
    shutil.rmtree(out, ignore_errors=True)
    plan.run(out, load_model(nff_ckpt), load_model(clf_ckpt), cfg,
             models={"nff": fingerprint(nff_ckpt), "classifier": fingerprint(clf_ckpt)})
    with PhyreWorker() as w:
        res = plan.merge(out, w)
    print(f"      {name}: {res['tasks']} held-out tasks, {res['valid_candidates_mean']:.0f} valid candidates each")
    report({k: v for k, v in res.items() if isinstance(v, dict) and "auccess" in v}, None, KEYS)
    print(f"      {plan.ATTEMPTS_NOTE}")
    write_json(out.with_suffix(".json"), res)
    return res


def main(argv: list[str] | None = None) -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/demo", help="output folder (data, checkpoints, plans); default out/demo")
    ap.add_argument("--templates", type=int, default=5, help="training templates of cross fold 1")
    ap.add_argument("--tasks-per-template", type=int, default=4, help="training tasks per template (default 4)")
    ap.add_argument("--actions-per-task", type=int, default=10, help="simulated actions per training task (default 10)")
    ap.add_argument("--nff-minutes", type=float, default=4.0, help="wall-time cap of the NFF training (default 4.0)")
    ap.add_argument("--classifier-epochs", type=int, default=4, help="classifier training epochs (default 4)")
    ap.add_argument("--plan-tasks-per-template", type=int, default=2, help="held-out test tasks per test template")
    ap.add_argument("--candidates", type=int, default=300, help="first K actions of the 100k cache per task")
    a = ap.parse_args(argv)
    out = Path(a.out)
    data = out / "data"
    t0 = time.perf_counter()

    print(f"[1/6] generating PHYRE rollouts with the real simulator -> {data}")
    gen = GenerateConfig(templates=a.templates, tasks_per_template=a.tasks_per_template,
                         actions_per_task=a.actions_per_task, max_scan=3000,
                         stride=6)  # frames 0.1 s apart: models/phyre/config.json trains on 1-s windows of them
    ds = generate(data, gen, workers=2)
    info = ds.summary()
    print(f"      {info['tasks']} tasks, {info['trajectories']} rollouts ({info['solved']} solved)")

    print(f"[2/6] training the vision NFF for at most {a.nff_minutes} min")
    shutil.rmtree(out / "nff", ignore_errors=True)
    exp = shortened(api.load_experiment(ROOT / "models/phyre/config.json"), 50, a.nff_minutes)
    nff_ckpt = api.train(data, out / "nff", dataclasses.replace(exp, val_tasks=1))

    print(f"[3/6] training the rollout classifier for {a.classifier_epochs} epochs")
    shutil.rmtree(out / "classifier", ignore_errors=True)
    cexp = shortened(api.load_classifier_experiment(ROOT / "models/phyre/classifier.json"), a.classifier_epochs, 0.0)
    clf_ckpt = api.train_classifier(data, out / "classifier", cexp)

    print("[4/6] real vs predicted frames of a held-out task")
    val_task = api.held_out_shards(nff_ckpt, ds)[0]
    shard = ds.shard(val_task)
    k = int(shard.statuses.argmax())  # a solved action where there is one
    with PhyreWorker() as w:
        true, pred, status = api.rollout_frames(load_model(nff_ckpt), w, shard.task, shard.actions[k])
    viz.save_frames(viz.side_by_side(to_rgb(true), to_rgb(pred)), out / "rollout.gif")

    print(f"[5/6] planning held-out test tasks with {a.candidates} candidates each (real simulator judges)")
    cfg = plan.PlanConfig(candidates=a.candidates, tasks_per_template=a.plan_tasks_per_template)
    plan_and_report(out / "plan", nff_ckpt, clf_ckpt, cfg, "models trained above")
    shipped = ROOT / "models/phyre/nff.pt", ROOT / "models/phyre/classifier.pt"
    if all(p.exists() for p in shipped):
        print("[6/6] the same with the shipped models (trained on the full fold-1 set)")
        plan_and_report(out / "plan_default", *shipped, cfg, "shipped models")

    print(f"\ndone in {time.perf_counter() - t0:.0f} s. Outputs in {out}/:")
    for name in ("rollout.gif", "plan.json", "plan_default.json", "nff/model.pt", "classifier/model.pt", "data"):
        print(f"  {out / name}")


if __name__ == "__main__":
    main()
