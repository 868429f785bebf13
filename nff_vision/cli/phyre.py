"""``nff phyre <verb>``: a thin layer over ``nff_vision.domains.phyre``."""
from __future__ import annotations

import argparse
import time


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("phyre", help="PHYRE ball tier through the real simulator (Python 3.9 bridge)")
    v = p.add_subparsers(dest="verb", required=True)

    g = v.add_parser("generate", help="sample rollout datasets (paper default: 20 templates x 20 tasks x 30)")
    g.add_argument("--setup", default="ball_cross_template")
    g.add_argument("--fold", type=int, default=1)
    g.add_argument("--out", default=None, help="default data/generated/phyre/<setup>_fold<fold>")
    g.add_argument("--templates", type=int, default=20, help="number of train/dev templates (0 = all)")
    g.add_argument("--template-ids", default="", help="comma-separated templates, e.g. 00000,00018")
    g.add_argument("--tasks-per-template", type=int, default=20)
    g.add_argument("--actions-per-task", type=int, default=30)
    g.add_argument("--max-scan", type=int, default=20_000, help="candidates simulated per task at most")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--workers", type=int, default=2)
    g.add_argument("--limit", type=int, default=None, help="stop after this many new shards")
    g.set_defaults(func=_generate)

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

    cfg = GenerateConfig(setup=args.setup, fold=args.fold, templates=args.templates,
                         template_ids=tuple(t for t in args.template_ids.split(",") if t),
                         tasks_per_template=args.tasks_per_template, actions_per_task=args.actions_per_task,
                         max_scan=args.max_scan, seed=args.seed)
    out = args.out or f"data/generated/phyre/{args.setup}_fold{args.fold}"
    t0 = time.perf_counter()
    ds = generate(out, cfg, workers=args.workers, limit=args.limit)
    info = ds.summary()
    dt = time.perf_counter() - t0
    print(f"{out}: {info['tasks']}/{info['planned_tasks']} tasks, {info['trajectories']} trajectories "
          f"({info['solved']} solved), {info['bytes'] / 2**20:.1f} MiB; this run {dt:.1f} s")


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
