"""PHYRE on the standard protocol: every fold of a setup, from one resumable command (``nff phyre benchmark``).

Each fold runs four stages, each one ``nff phyre`` verb in its own process (its command, wall time and the
peak memory of its main process are recorded):

1. ``generate``: the fold's training rollouts from the real simulator (train + dev tasks);
2. ``train``: the vision NFF with the recipe of record (``models/phyre/config.json``);
3. ``train-classifier``: the rollout classifier (``models/phyre/classifier.json``);
4. ``plan``: every test task of the fold with the default planner, judged by the real simulator.

Layout of ``out``: ``benchmark.json`` (the config, which a resumed run must repeat), and per fold
``fold<F>/{data, nff, classifier, plan}`` plus ``fold<F>/stages.json`` (a stage is skipped once recorded
done). A stage killed midway is simply run again: every verb resumes by itself. Folds shard over processes
or machines (``shard = (i, n)``: folds ``i::n``); ``merge`` reads every fold's ``plan.json``.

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
    device: str = "cpu"  # torch device of training and planning (cpu or cuda)

    def __post_init__(self) -> None:
        self.folds, self.nff_set, self.classifier_set = tuple(self.folds), tuple(self.nff_set), tuple(self.classifier_set)
        if self.setup not in SETUPS:
            raise ValueError(f"--setup {self.setup!r}: one of {SETUPS}")
        bad = [f for f in self.folds if not 0 <= f <= 9]
        if bad or not self.folds:
            raise ValueError(f"--folds: phyre has folds 0-9, got {list(self.folds) or 'none'}")


RESOURCES = ("workers", "device")  # how a fold is computed, not what: a resumed benchmark may change them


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
    """``python -m nff_vision phyre <args>`` with its output in ``log``; its wall time and the peak resident
    memory of its main process (GiB; the phyre simulator processes it starts are not counted)."""
    t0 = time.perf_counter()
    with open(log, "a") as f:
        proc = subprocess.Popen([sys.executable, "-m", "nff_vision", "phyre", *args], stdout=f, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        tail = log.read_text()[-1500:]
        raise RuntimeError(f"stage `nff phyre {' '.join(args)}` failed (exit {code}); the end of {log}:\n{tail}")
    return {"command": "nff phyre " + " ".join(args), "wall_s": time.perf_counter() - t0,
            "peak_gib": usage.ru_maxrss / 2**20}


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
        d = out / f"fold{fold}"
        d.mkdir(exist_ok=True)
        if not (d / ".gitignore").exists():
            (d / ".gitignore").write_text("data/\n")
        record_path = d / "stages.json"
        record = read_json(record_path) if record_path.exists() else {}
        cmds = commands(cfg, fold, d)
        for k, (stage, args) in enumerate(cmds.items()):
            tag = f"[{cfg.setup} fold {fold}] {k + 1}/{len(STAGES)} {stage}"
            if stage in record:
                say(f"{tag}: done before")
                continue
            if stage in NEEDS_DATA and "generate" in record and not data_complete(d / "data"):
                say(f"{tag}: the fold's data is missing, generating it again: nff phyre {' '.join(cmds['generate'])}")
                again = run_stage(cmds["generate"], d / "generate.log")
                check_digest(d / "data", record["generate"].get("digest"))
                record.setdefault("regenerated", []).append(again)
                write_json(record_path, record)
            say(f"{tag}: nff phyre {' '.join(args)}")
            record[stage] = run_stage(args, d / f"{stage}.log")
            if stage == "generate":
                record[stage]["digest"] = data_digest(d / "data")
            write_json(record_path, record)
            say(f"[{cfg.setup} fold {fold}] {stage} done in {record[stage]['wall_s'] / 60:.1f} min, "
                f"peak {record[stage]['peak_gib']:.2f} GiB")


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
             "stages, min (generate / train / classifier / plan) | peak GiB | " + " | ".join(pub) + " |",
             "| --- " * (9 + len(pub)) + "|"]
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
                     f"{mins} | {peak:.2f} | {others} |")
    if ours:
        done = [int(f) for f in res["folds"]]
        pub_mean = " | ".join(_mean_std([v[f] for f in done]) for v in pub.values())
        lines.append(f"| {kind} | mean ± std over {len(ours)} | | {np.mean(ours):.2f} ± {np.std(ours):.2f} | | | | | | "
                     f"{pub_mean} |")
    lines.append("")
    lines.append(f"{cfg['candidates']} candidates per task (the first of phyre's 100k action cache); "
                 f"folds not finished: {res['missing'] or 'none'}.")
    return lines


def _mean_std(values: list) -> str:
    import numpy as np

    v = [x for x in values if x is not None]
    return "—" if not v else (f"{v[0]:.2f}" if len(v) == 1 else f"{np.mean(v):.2f} ± {np.std(v):.2f}")
