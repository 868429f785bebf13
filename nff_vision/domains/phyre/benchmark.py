"""PHYRE on the standard protocol: every fold of a setup, from one resumable command (``nff phyre benchmark``).

Each fold runs four stages, each one ``nff phyre`` verb in its own process (its command, wall time, the
peak memory of its main process and when it ran are recorded):

1. ``generate``: the fold's training rollouts from the real simulator (train + dev tasks);
2. ``train``: the vision NFF with the recipe of record (``models/phyre/config.json``);
3. ``train-classifier``: the rollout classifier (``models/phyre/classifier.json``);
4. ``plan``: every test task of the fold with the default planner, judged by the real simulator.

Layout of ``out``: ``benchmark.json`` (the config, which a resumed run must repeat), and per fold
``fold<F>/{data, nff, classifier, plan}`` plus ``fold<F>/stages.json`` (a stage is skipped once recorded
done). A stage killed midway is simply run again: every verb resumes by itself. Folds shard over processes
or machines (``shard = (i, n)``: folds ``i::n``); ``merge`` reads every fold's ``plan.json``. Within a fold,
``jobs = 2`` runs the two trainings side by side and the plan in two task shards (each process on its share of
the cores), which is how a fold fits a 2-core machine's budget; a fold's wall time is the union of the times its
stages ran.

Everything but ``data`` is small, so ``out`` can live in a git checkout and be committed as the run goes (each
fold holds a ``.gitignore`` of ``data/``): a fresh checkout then resumes where the commit left off. The
generate stage records its data's digest; where a later stage still needs the data and finds none, the data
is generated again and must repeat that digest.
"""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

from ...config import to_dict
from ...io import read_json, write_json

ROOT = Path(__file__).resolve().parents[3]
STAGES = ("generate", "train", "train-classifier", "plan")
TOGETHER = (("generate",), ("train", "train-classifier"), ("plan",))  # stages that may run side by side
NEEDS_DATA = ("train", "train-classifier")
SETUPS = ("ball_cross_template", "ball_within_template")


@dataclasses.dataclass
class BenchmarkConfig:
    """The recipe of every fold; the defaults are the recipe of record (the shipped models' data and configs,
    the plan of record's 1,000 candidates; ``candidates = 10000`` is the standard count of RPIN and SlotFormer)."""

    setup: str = "ball_cross_template"
    folds: tuple[int, ...] = (0,)
    templates: int = 0  # training templates per fold (0 = all)
    tasks_per_template: int = 20
    actions_per_task: int = 10
    max_scan: int = 5000
    stride: int = 6  # simulator steps between the training rollouts' frames (6 = 0.1 s, the shipped recipe's)
    nff_config: str = "models/phyre/config.json"  # relative: to the working directory, else to the repository
    nff_set: tuple[str, ...] = ()  # --set overrides of the NFF training, e.g. ("train.epochs=2",)
    classifier_config: str = "models/phyre/classifier.json"
    classifier_set: tuple[str, ...] = ()
    candidates: int = 1000
    plan_tasks_per_template: int = 0  # 0 = every test task of the fold
    workers: int = 2  # simulator processes of the generate stage
    jobs: int = 1  # processes a fold runs side by side: both trainings at once, the plan in this many task shards
    device: str = "cpu"  # torch device of training and planning (cpu or cuda)

    def __post_init__(self) -> None:
        self.folds, self.nff_set, self.classifier_set = tuple(self.folds), tuple(self.nff_set), tuple(self.classifier_set)
        if self.setup not in SETUPS:
            raise ValueError(f"--setup {self.setup!r}: one of {SETUPS}")
        bad = [f for f in self.folds if not 0 <= f <= 9]
        if bad or not self.folds:
            raise ValueError(f"--folds: phyre has folds 0-9, got {list(self.folds) or 'none'}")
        if self.jobs < 1:
            raise ValueError(f"--jobs {self.jobs}: at least 1 process")


RESOURCES = ("workers", "device", "jobs")  # how a fold is computed, not what: a resumed benchmark may change them


def parse_folds(spec: str) -> tuple[int, ...]:
    """``"0-9"``, ``"0,1,2"`` or ``"3"`` as fold numbers; a bad spec fails by name."""
    folds: list[int] = []
    try:
        for part in spec.split(","):
            lo, _, hi = part.partition("-")
            folds += range(int(lo), int(hi or lo) + 1)
    except ValueError:
        raise ValueError(f"--folds {spec!r}: expected e.g. 0-9 or 0,1,2") from None
    return tuple(dict.fromkeys(folds))


def config_path(path: str) -> str:
    """``path`` as given where it exists (relative to the working directory), else the repository's file of
    that relative name, so a benchmark directory records no machine's absolute paths."""
    p = Path(path)
    return path if p.exists() or p.is_absolute() else str(ROOT / p)


def commands(cfg: BenchmarkConfig, fold: int, d: Path) -> dict[str, list[str]]:
    """The ``nff phyre`` arguments of each stage of ``fold`` in directory ``d``."""
    sets = lambda flag, xs: [flag, *xs] if xs else []  # noqa: E731
    return {
        "generate": ["generate", "--setup", cfg.setup, "--fold", str(fold), "--out", str(d / "data"),
                     "--templates", str(cfg.templates), "--tasks-per-template", str(cfg.tasks_per_template),
                     "--actions-per-task", str(cfg.actions_per_task), "--max-scan", str(cfg.max_scan),
                     "--stride", str(cfg.stride), "--workers", str(cfg.workers)],
        "train": ["train", "--data", str(d / "data"), "--config", config_path(cfg.nff_config), "--out", str(d / "nff"),
                  *sets("--set", cfg.nff_set), "--device", cfg.device],
        "train-classifier": ["train-classifier", "--data", str(d / "data"), "--config", config_path(cfg.classifier_config),
                             "--out", str(d / "classifier"), *sets("--set", cfg.classifier_set), "--device", cfg.device],
        "plan": ["plan", "--setup", cfg.setup, "--fold", str(fold), "--candidates", str(cfg.candidates),
                 "--tasks-per-template", str(cfg.plan_tasks_per_template), "--nff", str(d / "nff" / "model.pt"),
                 "--classifier", str(d / "classifier" / "model.pt"), "--out", str(d / "plan"),
                 "--json", str(d / "plan.json"), "--device", cfg.device],
    }


def run_stage(args: list[str], log: Path) -> dict:
    """``python -m nff_vision phyre <args>`` with its output in ``log``; its record (``run_together``)."""
    return checked(run_together([(args, log)]))[0]


def run_together(stages: list[tuple[list[str], Path]], threads: int = 0) -> list[dict]:
    """Each ``(args, log)`` as ``python -m nff_vision phyre <args>`` in its own process, all side by side (each on
    ``threads`` torch threads; 0 = the environment's), output in ``log``; waits for all. Per stage: its command,
    wall time, the peak resident memory of its main process (GiB; the phyre simulator processes it starts are
    not counted), when it ran (``started`` / ``ended``, Unix time) and its ``exit`` status (see ``checked``)."""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads)) if threads else None
    running = []
    for args, log in stages:
        f = open(log, "a")
        proc = subprocess.Popen([sys.executable, "-m", "nff_vision", "phyre", *args], stdout=f,
                                stderr=subprocess.STDOUT, env=env)
        running.append((args, log, f, proc, time.time(), time.perf_counter()))
    done: dict[int, dict] = {}
    while len(done) < len(running):
        for k, (args, log, f, proc, started, t0) in enumerate(running):
            pid, status, usage = (0, 0, None) if k in done else os.wait4(proc.pid, os.WNOHANG)
            if pid:
                f.close()
                done[k] = {"command": "nff phyre " + " ".join(args), "wall_s": time.perf_counter() - t0,
                           "peak_gib": usage.ru_maxrss / 2**20, "started": started, "ended": time.time(),
                           "exit": os.waitstatus_to_exitcode(status), "log": str(log)}
        if len(done) < len(running):
            time.sleep(0.2)
    return [done[k] for k in range(len(running))]


def checked(records: list[dict]) -> list[dict]:
    """``records`` without their ``exit`` and ``log``; the first that failed raises, with the end of its log."""
    for r in records:
        if r.get("exit", 0) != 0:
            tail = Path(r["log"]).read_text()[-1500:]
            raise RuntimeError(f"stage `{r['command']}` failed (exit {r['exit']}); the end of {r['log']}:\n{tail}")
    return [{k: v for k, v in r.items() if k not in ("exit", "log")} for r in records]


def plan_sharded(args: list[str], d: Path, jobs: int, threads: int) -> dict:
    """The plan stage as ``jobs`` task shards side by side, then merged into ``plan.json``; one record for the
    stage (its unsharded command, the time from the first shard's start to the merge's end, the shards' peak)."""
    k = args.index("--json")
    shards = [(args[:k] + args[k + 2:] + ["--shard", f"{i}/{jobs}"], d / f"plan_{i}.log") for i in range(jobs)]
    runs = checked(run_together(shards, threads))
    merged = run_stage(["plan", "--out", str(d / "plan"), "--merge", "--json", str(d / "plan.json")], d / "plan.log")
    started = min(r["started"] for r in runs)
    return {"command": "nff phyre " + " ".join(args), "shards": jobs, "wall_s": merged["ended"] - started,
            "peak_gib": max(r["peak_gib"] for r in runs), "started": started, "ended": merged["ended"]}


def fold_hours(stages: dict) -> float:
    """The hours a fold's stages (and any regenerated data) ran, time that two of them ran side by side
    counted once: the union of their ``started``-``ended`` intervals (a record without them adds its wall time)."""
    records = [r for r in stages.values() if isinstance(r, dict)] + list(stages.get("regenerated", []))
    spans = sorted((r["started"], r["ended"]) for r in records if "started" in r)
    total, end = sum(r["wall_s"] for r in records if "started" not in r), float("-inf")
    for a, b in spans:
        total += max(0.0, b - max(a, end))
        end = max(end, b)
    return total / 3600


def run(out: str | os.PathLike, cfg: BenchmarkConfig, shard: tuple[int, int] = (0, 1),
        say: Callable[[str], None] = print) -> None:
    """Runs (or resumes) every stage of this shard's folds."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta, wanted = out / "benchmark.json", json.loads(json.dumps(to_dict(cfg)))
    recipe = lambda c: {k: v for k, v in c.items() if k not in RESOURCES}  # noqa: E731
    if meta.exists() and recipe(read_json(meta)) != recipe(wanted):
        raise ValueError(f"{meta} belongs to a benchmark with another config ({read_json(meta)}); "
                         "resume it with the same flags, or use a new --out")
    write_json(meta, wanted)
    i, n = shard
    for fold in cfg.folds[i::n]:
        run_fold(cfg, fold, out / f"fold{fold}", say)


def run_fold(cfg: BenchmarkConfig, fold: int, d: Path, say: Callable[[str], None]) -> None:
    """Every stage of one fold not recorded done in ``d/stages.json``, the ``TOGETHER`` groups side by side
    when ``cfg.jobs > 1``."""
    d.mkdir(exist_ok=True)
    if not (d / ".gitignore").exists():
        (d / ".gitignore").write_text("data/\n")
    record_path = d / "stages.json"
    record = read_json(record_path) if record_path.exists() else {}
    cmds = commands(cfg, fold, d)
    threads = max(1, (os.cpu_count() or 1) // cfg.jobs) if cfg.jobs > 1 else 0
    tag = lambda stage: f"[{cfg.setup} fold {fold}] {STAGES.index(stage) + 1}/{len(STAGES)} {stage}"  # noqa: E731
    for group in TOGETHER:
        todo = [s for s in group if s not in record]
        for stage in group:
            if stage not in todo:
                say(f"{tag(stage)}: done before")
        if not todo:
            continue
        if any(s in NEEDS_DATA for s in todo) and "generate" in record and not data_complete(d / "data"):
            say(f"{tag(todo[0])}: the fold's data is missing, generating it again: nff phyre {' '.join(cmds['generate'])}")
            again = run_stage(cmds["generate"], d / "generate.log")
            check_digest(d / "data", record["generate"].get("digest"))
            record.setdefault("regenerated", []).append(again)
            write_json(record_path, record)
        for batch in [todo] if cfg.jobs > 1 else [[stage] for stage in todo]:  # side by side, or in turn
            for stage in batch:
                shards = f" (in {cfg.jobs} task shards)" if stage == "plan" and cfg.jobs > 1 else ""
                say(f"{tag(stage)}: nff phyre {' '.join(cmds[stage])}{shards}")
            if batch == ["plan"] and cfg.jobs > 1:
                results = [plan_sharded(cmds["plan"], d, cfg.jobs, threads)]
            else:
                results = run_together([(cmds[stage], d / f"{stage}.log") for stage in batch], threads)
            for stage, res in zip(batch, results):  # what finished is recorded before a failure is raised
                if res.get("exit", 0) == 0:
                    record[stage] = {k: v for k, v in res.items() if k not in ("exit", "log")}
                    if stage == "generate":
                        record[stage]["digest"] = data_digest(d / "data")
                    say(f"[{cfg.setup} fold {fold}] {stage} done in {res['wall_s'] / 60:.1f} min, "
                        f"peak {res['peak_gib']:.2f} GiB")
            write_json(record_path, record)
            checked(results)


def data_digest(data: Path) -> str:
    from .dataset import PhyreDataset

    return PhyreDataset(data).digest()


def data_complete(data: Path) -> bool:
    """Whether ``data`` holds a finished dataset (a fresh checkout has none: ``data/`` is not committed)."""
    from .dataset import PhyreDataset

    return (data / "manifest.json").is_file() and PhyreDataset(data).complete


def check_digest(data: Path, recorded: str | None) -> None:
    """Refuses regenerated data that differs from what the fold's generate stage recorded (naming both)."""
    got = data_digest(data)
    if recorded is not None and got != recorded:
        raise RuntimeError(f"{data}: regenerated data has digest {got}, but the fold's generate stage recorded "
                           f"{recorded}; the later stages were computed from other data, so start this fold anew")


def merge(out: str | os.PathLike) -> dict:
    """Every finished fold's AUCCESS (ours and ``phyre.Evaluator``'s), solved at 1 and at 100 attempts per
    ranking, and its stages' cost; the folds not finished yet are listed."""
    out = Path(out)
    if not (out / "benchmark.json").is_file():
        raise FileNotFoundError(f"{out}: no benchmark.json, so not an `nff phyre benchmark --out` directory")
    cfg = read_json(out / "benchmark.json")
    folds, missing = {}, []
    for fold in cfg["folds"]:
        d = out / f"fold{fold}"
        if not (d / "plan.json").exists():
            missing.append(fold)
            continue
        plan = read_json(d / "plan.json")
        folds[str(fold)] = {"rankings": {k: v for k, v in plan.items() if isinstance(v, dict) and "auccess" in v},
                            "tasks": plan["tasks"], "stages": read_json(d / "stages.json")}
    return {"config": cfg, "folds": folds, "missing": missing}


# published per-fold AUCCESS beside ours (../shared/notes/phyre.md): RPIN's MODEL_ZOO (phyre 0.2.1, 10,000
# candidates) for every fold; DQN (the phyre paper) for fold 1 only
PUBLISHED = {
    "ball_cross_template": {"RPIN": (50.86, 36.58, 55.44, 38.34, 37.11, 47.23, 38.23, 47.19, 32.23, 38.76),
                            "DQN": (None, 30.96) + (None,) * 8},
    "ball_within_template": {"RPIN": (85.49, 86.57, 85.58, 84.11, 85.30, 85.18, 84.78, 84.32, 85.71, 85.17),
                             "DQN": (None, 79.72) + (None,) * 8},
}


def table(res: dict, ranking: str = "analytic") -> list[str]:
    """Markdown: one row per finished fold, then the mean ± std (population, as RPIN reports) over them."""
    import numpy as np

    cfg, setup = res["config"], res["config"]["setup"]
    pub = PUBLISHED[setup]
    kind = "cross" if "cross" in setup else "within"
    lines = [f"| setup | fold | tasks | AUCCESS ({ranking}) | phyre.Evaluator | random | solved at 1 / 100 (%) | "
             "stages, min (generate / train / classifier / plan) | fold, h | peak GiB | " + " | ".join(pub) + " |",
             "| --- " * (10 + len(pub)) + "|"]
    ours = []
    for fold, r in sorted(res["folds"].items(), key=lambda kv: int(kv[0])):
        rk, rnd = r["rankings"][ranking], r["rankings"].get("random", {})
        ours.append(rk["auccess"])
        st = r["stages"]
        mins = " / ".join(f"{st[s]['wall_s'] / 60:.0f}" for s in STAGES)
        peak = max(st[s]["peak_gib"] for s in STAGES)
        others = " | ".join("—" if v[int(fold)] is None else f"{v[int(fold)]:.2f}" for v in pub.values())
        lines.append(f"| {kind} | {fold} | {r['tasks']} | {rk['auccess']:.2f} | {rk.get('auccess_phyre', float('nan')):.2f} | "
                     f"{rnd.get('auccess', float('nan')):.2f} | {rk['solved_at_1']:.0f} / {rk['solved_at_100']:.0f} | "
                     f"{mins} | {fold_hours(st):.2f} | {peak:.2f} | {others} |")
    if ours:
        done = [int(f) for f in res["folds"]]
        pub_mean = " | ".join(_mean_std([v[f] for f in done]) for v in pub.values())
        lines.append(f"| {kind} | mean ± std over {len(ours)} | | {np.mean(ours):.2f} ± {np.std(ours):.2f} | | | | | | | "
                     f"{pub_mean} |")
    lines.append("")
    lines.append(f"{cfg['candidates']} candidates per task (the first of phyre's 100k action cache); "
                 f"folds not finished: {res['missing'] or 'none'}.")
    return lines


def _mean_std(values: list) -> str:
    import numpy as np

    v = [x for x in values if x is not None]
    return "—" if not v else (f"{v[0]:.2f}" if len(v) == 1 else f"{np.mean(v):.2f} ± {np.std(v):.2f}")
