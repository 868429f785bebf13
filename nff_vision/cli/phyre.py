"""``nff phyre <verb>``: a thin layer over ``nff_vision.domains.phyre``."""
from __future__ import annotations

import argparse
import dataclasses
import time

from ..planning.records import parse_shard
from .common import (add_config_options, add_device_option, add_integrator_option, add_train_parser, config_option,
                     device_option, integrator_option, run_train, shipped)


PLAN_HELP = {  # nff phyre plan's settings (domains.phyre.plan.PlanConfig)
    "setup": "phyre eval setup",
    "fold": "phyre fold, 0-9",
    "candidates": "the first K actions of the 100k cache per test task",
    "tasks_per_template": "test tasks per template (0 = every test task)",
    "batch": "candidates per NFF rollout batch",
    "seed": "of the random baseline's orders",
    "analytic": "the analytic scorer's order: touching = reached first, by frames touching; margin = deepest "
                "overlap first (plans before 2026-12-17)",
    "touch_tolerance_px": "the analytic order's touching rule: a gap of at most this many px (plans before "
                          "2026-12-18 used 2.5, the rule that reproduces phyre's label on real rollouts)",
    "touch_window": "for this many consecutive frames, 1 s apart (4 before 2026-12-18)",
    "spread": "after a failed attempt, pass over candidates whose predicted goal-gap series lies within this "
              "distance of it (plan.spread_order; 1.0 ~ 12 px in every frame); 0 = plain best-first (plans "
              "before 2026-12-18)",
    "refine": "refine the NFF on the task's failed attempts after each of the first N failures and re-rank the "
              "rest (PHYRE's online setting; not in the paper); 0 = off",
    "refine_steps": "fine-tuning steps per refinement",
    "refine_lr": "their learning rate",
    "hybrid": "also rank by the hybrid order: the candidates the analytic rule says reach the goal first, each "
              "group by the classifier (needs --classifier; not in the paper)",
}


def add_nff_option(p: argparse.ArgumentParser) -> None:
    """``--nff`` (alias ``--ckpt``): the one NFF checkpoint a verb takes, the shipped one by default."""
    p.add_argument("--nff", "--ckpt", dest="nff", default=shipped("models/phyre/nff.pt"),
                   help="the NFF checkpoint (default models/phyre/nff.pt; --ckpt is the same flag)")


NAME, HELP = "phyre", "PHYRE ball tier through the real simulator (Python 3.9 bridge)"


def add_parser(sub: argparse._SubParsersAction) -> None:
    from ..domains.phyre.benchmark import SETUPS, BenchmarkConfig
    from ..domains.phyre.plan import PlanConfig

    p = sub.add_parser(NAME, help=HELP)
    v = p.add_subparsers(dest="verb", required=True)

    g = v.add_parser("generate", help="sample rollout datasets (paper default: 20 templates x 20 tasks x 30)")
    g.add_argument("--setup", default="ball_cross_template", help="phyre eval setup (default ball_cross_template)")
    g.add_argument("--fold", type=int, default=1, help="phyre fold, 0-9 (default 1)")
    g.add_argument("--split", choices=["train", "test"], default="train", help="train = phyre's train + dev tasks")
    g.add_argument("--out", default=None, help="default data/generated/phyre/<setup>_fold<fold>[_test]")
    g.add_argument("--templates", type=int, default=20, help="number of train/dev templates (0 = all)")
    g.add_argument("--template-ids", default="", help="comma-separated templates, e.g. 00000,00018")
    g.add_argument("--tasks-per-template", type=int, default=20, help="tasks per template (default 20, the paper's)")
    g.add_argument("--actions-per-task", type=int, default=30,
                   help="simulated actions per task, half solving where possible (default 30, the paper's)")
    g.add_argument("--max-scan", type=int, default=20_000, help="candidates simulated per task at most")
    g.add_argument("--seed", type=int, default=0, help="seed of the task and action choice (default 0)")
    g.add_argument("--stride", type=int, default=60,
                   help="simulator steps (1/60 s) between recorded frames: 60 = 1 s, the paper's (default); 6 = 0.1 s, "
                        "every contact seen (train with e.g. --set train.segment=11)")
    g.add_argument("--workers", type=int, default=2, help="simulator processes (default 2)")
    g.add_argument("--limit", type=int, default=None, help="stop after this many new shards")
    g.set_defaults(func=_generate)

    im = v.add_parser("import", help="object-mask videos of your own (plain .npz, one task each) as a dataset")
    im.add_argument("--npz", nargs="+", required=True,
                    help="plain files: masks [K, T, N, 256, 256], colors [N], dt; optional lengths, status, task "
                         "(data/README.md)")
    im.add_argument("--out", required=True, help="the new dataset directory")
    im.set_defaults(func=_import)

    add_train_parser(v, "train the vision NFF on a generated dataset", "data/generated/phyre/ball_cross_template_fold1",
                     "runs/phyre", "models/phyre/config.json", "train.epochs=2", _train)

    tc = add_train_parser(v, "train the rollout classifier on a dataset's rollouts (label: solved)",
                          "data/generated/phyre/ball_cross_template_fold1", "runs/phyre_classifier",
                          "models/phyre/classifier.json", "train.epochs=2", _train_classifier, name="train-classifier")
    tc.add_argument("--rollouts", choices=["true", "nff", "both", "unseen"], default=None,
                    help="learn from the real simulator's rollouts (the config's default), the NFF's predictions "
                         "of them from frame 0 (what planning scores), both, or unseen: each predicted by an NFF "
                         "that never saw its template (--nff A,B,...: checkpoints trained with "
                         "--set experiment.template_fold=i/k, one per i)")
    tc.add_argument("--nff", default=None, help="the NFF checkpoint predicting them (with --rollouts nff|both; "
                                                "comma-separated checkpoints with --rollouts unseen)")

    c = v.add_parser("score", help="classifier and analytic scorer on real and NFF-predicted rollouts")
    add_nff_option(c)
    c.add_argument("--classifier", default=shipped("models/phyre/classifier.pt"),
                   help="the classifier checkpoint (default models/phyre/classifier.pt)")
    c.add_argument("--data", required=True, help="a dataset directory of held-out tasks")
    c.add_argument("--held-out", action="store_true", help="only the tasks the classifier's training held out")
    c.add_argument("--json", default=None, help="also write the results here")
    add_device_option(c, "the rollouts and the classifier")
    c.set_defaults(func=_score)

    pl = v.add_parser("plan", help="rank candidate actions with NFF rollouts; AUCCESS by the real simulator")
    add_nff_option(pl)
    pl.add_argument("--classifier", default=shipped("models/phyre/classifier.pt"), help="'none' = analytic scorer only")
    pl.add_argument("--out", default="runs/phyre_plan", help="one record per task here (resumable)")
    pl.add_argument("--shard", default="0/1", help="i/n: plan every n-th task from the i-th")
    pl.add_argument("--merge", action="store_true", help="only combine the records into AUCCESS")
    pl.add_argument("--json", default=None, help="also write the merged AUCCESS here")
    add_device_option(pl, "the NFF's rollouts, its refinement and the classifier")
    add_config_options(pl, PlanConfig, "plan", PLAN_HELP, aliases={"--touch-tolerance": "touch_tolerance_px"})
    pl.set_defaults(func=_plan)

    d = v.add_parser("devbench", help="the fixed development benchmark: real outcomes cached once, a model's "
                                      "AUCCESS, ROC AUC and overlap in minutes, paired over tasks")
    d.add_argument("--bench", default=None,
                   help="the benchmark file (default: the repository's data/phyre/devbench_cross_fold1_150.npz, "
                        "tasks 21-50 of each cross-template test template of fold 1)")
    d.add_argument("--build", action="store_true",
                   help="(re)build --bench: place and really simulate every candidate of its tasks")
    add_nff_option(d)
    d.add_argument("--classifier", default="none",
                   help="also score every candidate with this rollout classifier checkpoint (default 'none': the "
                        "analytic scorer only); --report --scorer classifier ranks by it")
    d.add_argument("--set", nargs="*", default=[], metavar="SECTION.KEY=VALUE",
                   help="model.KEY=VALUE: test-time changes to the NFF's model config, e.g. "
                        "model.project_contacts=true; bench.KEY=VALUE: which tasks --build takes (BenchConfig: "
                        "setup, fold, candidates, skip_per_template, tasks_per_template)")
    d.add_argument("--out", default=None, help="score into this directory, one file per task (resumable)")
    d.add_argument("--jitter-px", type=float, default=0.0,
                   help="roll out from initial states whose movable objects are moved by Gaussian noise of this "
                        "standard deviation (px per axis; default 0: as planned), one member of an ensemble "
                        "over initial states")
    d.add_argument("--jitter-seed", type=int, default=0, help="seed of --jitter-px's noise (with the task id)")
    d.add_argument("--shard", default="0/1", help="i/n: score every n-th task from the i-th")
    d.add_argument("--report", nargs="*", default=None, metavar="DIR",
                   help="report these scored directories (DIR1+DIR2: the ensemble of those runs, ranked by "
                        "their vote); each after the first also as a paired difference from the first")
    # devbench.SCORERS, spelled out: the CLI imports the domain modules only when a verb runs
    d.add_argument("--scorer", default="analytic", choices=("analytic", "classifier", "hybrid"),
                   help="which score --report ranks by (classifier: the runs must have been scored with one; "
                        "hybrid: the candidates the analytic rule says reach the goal first, each group by the "
                        "classifier)")
    d.add_argument("--json", default=None, help="write the report here")
    add_device_option(d)
    d.set_defaults(func=_devbench)

    e = v.add_parser("evaluate", help="centre error and mask IoU over time against the real simulator")
    add_nff_option(e)
    e.add_argument("--data", required=True, help="a dataset directory of held-out tasks")
    e.add_argument("--json", default=None, help="also write the results here")
    e.add_argument("--held-out", action="store_true",
                   help="only the tasks the checkpoint's training held out (within-template test)")
    add_integrator_option(e, "the rollouts")
    add_device_option(e)
    e.set_defaults(func=_evaluate)

    r = v.add_parser("rollout", help="true frames (real phyre) beside the model's predicted frames")
    add_nff_option(r)
    r.add_argument("--task", required=True, help="task id, e.g. 00023:471")
    r.add_argument("--action", required=True, help="x,y,r in [0, 1]")
    r.add_argument("--out", required=True, help=".gif or .png")
    r.add_argument("--set", nargs="*", default=[], metavar="model.KEY=VALUE",
                   help="test-time changes to the NFF's model config, e.g. model.contact_solver=impulse")
    add_device_option(r)
    r.set_defaults(func=_rollout)

    f = v.add_parser("field", help="the force field on a red ball: real simulator vs learned (Fig. 3(a))")
    add_nff_option(f)
    f.add_argument("--tasks", required=True, help="comma-separated task ids, e.g. 00000:001,00002:017")
    f.add_argument("--grid", type=int, default=64, help="balls per side of the grid (paper: 64)")
    f.add_argument("--radius", type=float, default=0.2, help="the ball's action radius in [0, 1]")
    f.add_argument("--steps", type=int, default=6, help="simulator steps (1/60 s) per finite-difference step")
    f.add_argument("--out", required=True, help=".png")
    f.add_argument("--json", default=None, help="also write the fields and their agreement here")
    add_device_option(f)
    f.set_defaults(func=_field)
    bm = v.add_parser("benchmark", help="every fold of a setup: data -> NFF -> classifier -> plan, resumable per "
                                        "fold and stage (phyre's own folds)")
    bm.add_argument("--setup", default="ball_cross_template", choices=SETUPS,
                    help="phyre eval setup (default ball_cross_template)")
    bm.add_argument("--folds", default="0-9", help="folds to run, e.g. 0-9 (default), 0,1,2 or 3")
    bm.add_argument("--out", required=True, help="benchmark directory: one folder per fold (resumable)")
    bm.add_argument("--shard", default="0/1", help="i/n: run every n-th fold from the i-th (one process or machine each)")
    bm.add_argument("--merge", action="store_true", help="only report the finished folds")
    bm.add_argument("--json", default=None, help="also write the merged report here")
    defaults = BenchmarkConfig()
    for field, help_text in (("candidates", "the first K actions of the 100k cache per test task (default 1000, "
                                            "the plan of record's; 10000 is RPIN's and SlotFormer's)"),
                             ("templates", "training templates per fold (default 0 = all)"),
                             ("tasks_per_template", "training tasks per template (default 20, the paper's)"),
                             ("actions_per_task", "simulated actions per training task (default 10, the recipe of record)"),
                             ("max_scan", "candidates simulated per training task at most (default 5000)"),
                             ("stride", "simulator steps (1/60 s) between the training rollouts' frames "
                                        "(default 6: 0.1 s, the shipped recipe's; 60 = 1 s for models/phyre/config_sparse.json)"),
                             ("plan_tasks_per_template", "test tasks per test template (default 0 = all)"),
                             ("workers", "simulator processes of the generate stage (default 2)"),
                             ("jobs", "processes a fold runs side by side (default 1; 2 on a 2-core machine: "
                                      "both trainings at once, the plan in 2 task shards, one thread each)")):
        bm.add_argument("--" + field.replace("_", "-"), dest=field, type=int, default=getattr(defaults, field), help=help_text)
    add_device_option(bm, "training and planning")
    bm.add_argument("--nff-config", dest="nff_config", default=defaults.nff_config,
                    help="the NFF's experiment JSON (default models/phyre/config.json)")
    bm.add_argument("--nff-set", dest="nff_set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="overrides of the NFF training, e.g. train.epochs=2")
    bm.add_argument("--classifier-config", dest="classifier_config", default=defaults.classifier_config,
                    help="the classifier's experiment JSON (default models/phyre/classifier.json)")
    bm.add_argument("--classifier-set", dest="classifier_set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="overrides of the classifier training")
    bm.set_defaults(func=_benchmark)

    s = v.add_parser("show", help="render a task (optionally with an action) or a stored rollout as PNG/GIF")
    s.add_argument("--out", required=True, help=".png (grid of frames) or .gif")
    s.add_argument("--task", default=None, help="task id, e.g. 00008:012")
    s.add_argument("--action", default=None, help="x,y,r in [0, 1]")
    s.add_argument("--data", default=None, help="a dataset directory (with --task: one of its tasks)")
    s.add_argument("--index", type=int, default=0, help="rollout index within the task's shard")
    s.add_argument("--masks", action="store_true", help="show per-object masks beside the frames")
    s.set_defaults(func=_show)


def _generate(args: argparse.Namespace) -> None:
    from ..domains.phyre.dataset import GenerateConfig, generate

    cfg = GenerateConfig(setup=args.setup, fold=args.fold, split=args.split, templates=args.templates,
                         template_ids=tuple(t for t in args.template_ids.split(",") if t),
                         tasks_per_template=args.tasks_per_template, actions_per_task=args.actions_per_task,
                         max_scan=args.max_scan, seed=args.seed, stride=args.stride)
    out = args.out or f"data/generated/phyre/{args.setup}_fold{args.fold}" + ("_test" if args.split == "test" else "")
    t0 = time.perf_counter()
    ds = generate(out, cfg, workers=args.workers, limit=args.limit)
    info = ds.summary()
    dt = time.perf_counter() - t0
    print(f"{out}: {info['tasks']}/{info['planned_tasks']} tasks, {info['trajectories']} trajectories "
          f"({info['solved']} solved), {info['bytes'] / 2**20:.1f} MiB; this run {dt:.1f} s; digest {info['digest']}")


def _import(args: argparse.Namespace) -> None:
    from ..domains.phyre.dataset import STEPS_PER_S
    from ..domains.phyre.mask_video import import_videos

    ds = import_videos(args.npz, args.out)
    info = ds.summary()
    print(f"wrote {args.out}: {info['tasks']} task(s), {info['trajectories']} videos, frames "
          f"{ds.config.stride / STEPS_PER_S:g} s apart")


def _train(args: argparse.Namespace) -> None:
    from ..domains.phyre.api import load_experiment, train

    run_train(args, train, args.data, args.out, load_experiment(args.config, args.set), device=args.device)


def _train_classifier(args: argparse.Namespace) -> None:
    from ..domains.phyre.api import load_classifier_experiment, train_classifier

    exp = load_classifier_experiment(args.config, args.set)
    chosen = {k: v for k, v in (("rollouts", args.rollouts), ("nff", args.nff)) if v is not None}
    run_train(args, train_classifier, args.data, args.out, dataclasses.replace(exp, **chosen), device=args.device)


def _score(args: argparse.Namespace) -> None:
    from ..domains.phyre.api import evaluate_scorers
    from .common import report

    res = evaluate_scorers(args.nff, args.classifier, args.data, held_out=args.held_out, device=device_option(args))
    print(f"{res['rollouts']} rollouts of {res['tasks']} tasks (true = real simulator, nff = predicted):")
    report({k: v for k, v in res.items() if isinstance(v, dict)}, None, ("accuracy", "auc", "brier", "ece"))
    _write(args.json, res)


def _plan(args: argparse.Namespace) -> None:
    from ..core.checkpoint import fingerprint, load_model
    from ..domains.phyre import plan
    from ..domains.phyre.bridge import PhyreWorker
    from .common import report

    i, n = parse_shard(args.shard)
    if not args.merge:
        cfg = config_option(args, plan.PlanConfig, "plan")
        device = device_option(args)
        nff = load_model(args.nff, device, domain="phyre")
        clf = None if args.classifier == "none" else load_model(args.classifier, device, domain="phyre")
        models = {"nff": fingerprint(args.nff), **({} if clf is None else {"classifier": fingerprint(args.classifier)})}
        plan.run(args.out, nff, clf, cfg, shard=(i, n), models=models)
    try:
        with PhyreWorker() as w:
            res = plan.merge(args.out, w)
    except FileNotFoundError as e:
        print(f"not merged yet: {e}")
        return
    print(f"{res['tasks']} tasks, {res['valid_candidates_mean']:.0f} valid candidates each on average, "
          f"{res['wall_s_per_task']:.1f} s per task ({res['score_s_per_task']:.1f} s scoring)")
    rankings = {k: v for k, v in res.items() if isinstance(v, dict) and "auccess" in v}
    report(rankings, None, ("auccess", "auccess_phyre", "solved_at_1", "solved_at_100", "attempts_per_task"))
    print(plan.ATTEMPTS_NOTE)
    _write(args.json, res)


def _devbench(args: argparse.Namespace) -> None:
    from ..core.checkpoint import fingerprint, load_model
    from ..domains.phyre import devbench

    from ..config import apply_overrides

    path = args.bench or devbench.DEFAULT
    bench_set = [o[len("bench."):] for o in args.set if o.startswith("bench.")]
    args.set = [o for o in args.set if not o.startswith("bench.")]
    if bench_set and not args.build:
        raise ValueError(f"--set bench.{bench_set[0]}: the benchmark's tasks are chosen when it is built (--build)")
    if args.build:
        b = devbench.build(path, apply_overrides(devbench.BenchConfig(), bench_set, where="bench"))
        print(f"wrote {path}: {len(b.tasks)} tasks, {len(b.index)} valid candidates, "
              f"{100 * (b.status > 0).mean():.1f} % solve")
    bench = devbench.load(path)
    if args.out:
        i, n = parse_shard(args.shard)
        nff = devbench.with_overrides(load_model(args.nff, device_option(args), domain="phyre"), args.set)
        meta = {"nff": fingerprint(args.nff), "set": sorted(args.set)}
        clf = None
        if args.classifier != "none":
            clf = load_model(args.classifier, device_option(args), domain="phyre").eval()
            meta["classifier"] = fingerprint(args.classifier)
        if args.jitter_px:
            meta["jitter"] = {"px": args.jitter_px, "seed": args.jitter_seed}
        devbench.score(bench, nff, clf, args.out, (i, n), meta, jitter_px=args.jitter_px,
                       jitter_seed=args.jitter_seed)
    if args.report:
        res = devbench.compare(bench, [(d, d.split("+") if "+" in d else d) for d in args.report], args.scorer)
        print(devbench.format_report(res))
        _write(args.json, res)


def _benchmark(args: argparse.Namespace) -> None:
    from ..domains.phyre import benchmark

    fields = {f.name for f in dataclasses.fields(benchmark.BenchmarkConfig)} - {"setup", "folds"}
    if not args.merge:
        args.device = device_option(args)
        cfg = benchmark.BenchmarkConfig(setup=args.setup, folds=benchmark.parse_folds(args.folds),
                                        **{k: getattr(args, k) for k in fields})
        benchmark.run(args.out, cfg, shard=parse_shard(args.shard))
    res = benchmark.merge(args.out)
    print("\n".join(benchmark.table(res)))
    _write(args.json, res)


def _write(path: str | None, res: dict) -> None:
    from ..io import write_json

    if path:
        write_json(path, res)
        print(f"wrote {path}")


def _evaluate(args: argparse.Namespace) -> None:
    from ..domains.phyre.api import evaluate
    from ..io import write_json

    res = evaluate(args.nff, args.data, held_out=args.held_out, integrator=integrator_option(args),
                   device=device_option(args))
    print(f"{res['rollouts']} rollouts; per frame (model | nothing moves):")
    for t, (ce, cs, i, i0, dv) in enumerate(zip(res["center_err_median"], res["center_err_static_median"],
                                                res["iou"], res["iou_static"], res["diverged"])):
        print(f"  t={t:2d}  median centre error {ce:7.2f} | {cs:7.2f} px    IoU {i:.3f} | {i0:.3f}    "
              f"diverged {dv:.3f}")
    if args.json:
        write_json(args.json, res)
        print(f"wrote {args.json}")


def _rollout(args: argparse.Namespace) -> None:
    from ..core.checkpoint import load_model
    from ..domains.phyre import viz
    from ..domains.phyre.api import rollout_frames
    from ..domains.phyre.bridge import PhyreWorker
    from ..domains.phyre.devbench import with_overrides
    from ..domains.phyre.masks import to_rgb

    action = viz.parse_action(args.action)
    model = with_overrides(load_model(args.nff, device_option(args), domain="phyre"), args.set)
    with PhyreWorker() as w:
        true, pred, status = rollout_frames(model, w, args.task, action)
    viz.save_frames(viz.side_by_side(to_rgb(true), to_rgb(pred)), args.out)
    print(f"wrote {args.out}: real phyre (left, {'solved' if status == 1 else 'not solved'}) | NFF (right)")


def _field(args: argparse.Namespace) -> None:
    import numpy as np

    from ..core.checkpoint import load_model
    from ..domains.phyre import field
    from ..domains.phyre.bridge import PhyreWorker
    from ..io import write_json

    model = load_model(args.nff, device_option(args), domain="phyre")
    actions = field.grid_actions(args.grid, args.radius)
    panels, report = [], {}
    tasks = [t for t in args.tasks.split(",") if t]
    if not tasks:
        raise ValueError(f"--tasks {args.tasks!r} names no task; give e.g. 00000:001,00002:197")
    with PhyreWorker() as w:
        for task in tasks:
            true, valid = field.true_field(w, task, actions, args.steps)
            if not valid.any():
                raise ValueError(f"no grid point is a valid action on task {task}")
            learned = field.learned_field(model, w, task, actions, valid, args.steps)
            _, scenes, _ = w.init([task])
            panels.append({"task": task, "image": scenes[0], "true": true, "learned": learned})
            agree = field.agreement(true[valid], learned[valid])
            report[task] = {**agree, "valid_points": int(valid.sum())}
            print(f"{task}: {int(valid.sum())} valid grid points; cosine {agree['cosine']:.3f}, "
                  f"relative error {agree['relative_error']:.3f}")
    field.plot_fields(args.out, panels, args.grid)
    print(f"wrote {args.out}")
    if args.json:
        write_json(args.json, {"grid": args.grid, "radius": args.radius, "steps": args.steps, "tasks": report,
                               "fields": {p["task"]: {k: [[None if np.isnan(v) else float(v) for v in row]
                                                          for row in p[k]] for k in ("true", "learned")}
                                          for p in panels}})  # null where the ball could not be placed
        print(f"wrote {args.json}")


def _show(args: argparse.Namespace) -> None:
    from ..domains.phyre import viz

    if args.data:
        from ..domains.phyre.dataset import PhyreDataset

        ds = PhyreDataset(args.data)
        tasks = [e["task"] for e in ds.entries]
        task = args.task or tasks[0]
        if task not in tasks:
            raise ValueError(f"task {task!r} is not in {args.data} (it has {len(tasks)} tasks, e.g. {tasks[:3]})")
        shard = ds.shard(tasks.index(task))
        if not 0 <= args.index < len(shard):
            raise ValueError(f"--index {args.index}: task {task} has {len(shard)} rollouts")
        n = int(shard.lengths[args.index])
        masks = shard.masks(args.index, slice(0, n)) if args.masks else None
        frames = viz.rollout_frames(shard.images[args.index, :n], masks)
        status = int(shard.statuses[args.index])
    else:
        if not args.task:
            raise ValueError("give --task (and optionally --action), or --data")
        from ..domains.phyre.bridge import PhyreWorker

        action = viz.parse_action(args.action) if args.action else None
        with PhyreWorker() as w:
            frames, status = viz.task_frames(w, args.task, action, with_masks=args.masks)
    viz.save_frames(frames, args.out)
    label = {1: "solved", -1: "not solved", 0: "initial scene"}[status]
    print(f"wrote {args.out} ({len(frames)} frames, {label})")
