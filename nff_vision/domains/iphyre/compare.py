"""Baselines on I-PHYRE side by side with the NFF (Table 1 I-PHYRE columns, Table A5 planning rows).

The Interaction Network and SlotFormer are the core's registered baselines, configured here for I-PHYRE
scenes: an object is described by ball / half-length / radius / dynamic / present flags (``present``: not yet
eliminated at the current time, so an action reaches them, as it reaches the NFF, only through elimination
times), eliminated and padding objects neither act nor are acted on, and the Interaction Network's edges
see the pin joints and springs of the game with their rest lengths. Both step once per recorded frame
(0.1 s). They are trained by the one trainer on the same ``train.npz`` with the shipped NFF's training
settings and seed, for a budget of minutes (epochs timed first, at most the paper's 3000), and scored by the
same evaluation and the same planner (same candidates, rounds, trials and refinement) as the NFF. The NFF
row is the shipped checkpoint with the budget its card states, and its recorded planning run.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from ...config import from_dict
from ...core.budget import budgeted_run, stored_result, training_record
from ...core.checkpoint import read_checkpoint
from ...core.registry import create_model
from ...io import read_json, write_json
from . import api, plan
from .data import load_trajectories

SCENE = {"dims": 3, "node_ctx": ["ball", "half_length", "radius", "dynamic", "present"], "exists": "present"}
BASELINES = {
    "interaction_network": ("interaction_network", {**SCENE, "node_q": [2], "receivers": "movable",
                                                    "edge_ctx": ["bond=1", "bond=2", "bond_length"]},
                            "IN (learned transition)"),
    "slotformer": ("slotformer", dict(SCENE), "SlotFormer (state tokens)"),
}
ENTRIES = ("nff", *BASELINES)
PAPER_EPOCHS = 3000  # Appendix C.1, I-PHYRE

# Table 1 (I-PHYRE columns): (rmse, fpe, pce, r) within and cross; Table A5: cumulative success, rounds 1-5.
PAPER = {"nff": {"within": (0.048, 0.042, 0.001, 0.997), "cross": (0.131, 0.111, 0.003, 0.980)},
         "interaction_network": {"within": (0.124, 0.129, 0.004, 0.993), "cross": (0.194, 0.178, 0.005, 0.974)},
         "slotformer": {"within": (0.067, 0.068, 0.002, 0.997), "cross": (0.206, 0.198, 0.004, 0.967)}}
PAPER_PLAN = {("nff", "refined"): (0.51, 0.62, 0.69, 0.74, 0.77), ("nff", "fixed"): (0.51, 0.55, 0.58, 0.60, 0.62),
              ("interaction_network", "refined"): (0.25, 0.39, 0.48, 0.57, 0.63),
              ("interaction_network", "fixed"): (0.25, 0.33, 0.39, 0.42, 0.45),
              ("slotformer", "refined"): (0.30, 0.42, 0.49, 0.55, 0.60),
              ("slotformer", "fixed"): (0.30, 0.36, 0.39, 0.41, 0.43),
              (None, "random"): (0.24, 0.37, 0.45, 0.51, 0.56)}
METRICS = ("rmse", "fpe", "pce", "r")


def label(name: str) -> str:
    return "NFF (shipped checkpoint)" if name == "nff" else BASELINES[name][2]


def run_nff(ckpt: str | Path, data_dir: str | Path, results: str | Path, threads: int) -> dict[str, Any]:
    """The NFF row: the shipped checkpoint evaluated (once; kept in ``results/nff.json``); ``threads``: the
    cores it was trained on (its card), which checkpoints do not record."""
    out_json = Path(results) / "nff.json"
    if out_json.exists():
        return read_json(out_json)
    meta = read_checkpoint(ckpt)
    res = {"entry": "nff", "label": label("nff"), "ckpt": str(ckpt), "model": meta["model_name"],
           **training_record(meta), "init": meta.get("train_config", {}).get("init"), "threads": threads,
           "budget_minutes": None, "eval": api.evaluate(ckpt, data_dir)}
    write_json(out_json, res)
    return res


def run_baseline(name: str, data_dir: str | Path, runs: str | Path, results: str | Path,
                 base: api.ExperimentConfig, minutes: float, progress: bool = True) -> dict[str, Any]:
    """Trains (or resumes) baseline ``name`` on the budget and evaluates it; writes ``results/<name>.json``."""
    if name not in BASELINES:
        raise KeyError(f"unknown I-PHYRE baseline {name!r}; valid: {list(BASELINES)}")
    model_name, model_cfg, lab = BASELINES[name]
    data_dir, run_dir, out_json = Path(data_dir), Path(runs) / name, Path(results) / f"{name}.json"
    res = stored_result(out_json, minutes)
    if res is not None:
        return res
    train = load_trajectories(data_dir / "train.npz")
    torch.manual_seed(base.train.seed)
    model = create_model(model_name, model_cfg)

    def fit_run(cfg):
        exp = api.ExperimentConfig(model=model_name, model_config=model_cfg, train=cfg)
        api.train(data_dir, run_dir, exp, progress=progress)

    res = {"entry": name, "label": lab, "model": model_name,
           **budgeted_run(run_dir, model, train, base.train, minutes, fit_run, lambda ckpt: api.evaluate(ckpt, data_dir),
                          max_epochs=PAPER_EPOCHS, loss_fn=api.dynamic_loss)}
    write_json(out_json, res)
    return res


def nff_plan_config(nff_plan: str | Path) -> tuple[plan.PlanConfig, list[str]]:
    """The protocol of the NFF's recorded planning run and the games it planned (the baselines repeat both)."""
    recs = sorted(Path(nff_plan).glob("*.json"))
    if not recs:
        raise FileNotFoundError(f"{nff_plan}: no NFF planning records (run `nff iphyre plan` first, or pass --nff-plan)")
    rec = read_json(recs[0])
    return from_dict(plan.PlanConfig, rec["config"]), [read_json(r)["game"] for r in recs]


def plan_baseline(name: str, runs: str | Path, nff_plan: str | Path, progress: bool = True) -> dict[str, Any]:
    """Plans baseline ``name`` with the NFF's protocol on the NFF's games (records under ``runs/<name>/plan``);
    its own step (one transition per frame) replaces the NFF's integration step."""
    cfg, games = nff_plan_config(nff_plan)
    cfg = dataclasses.replace(cfg, games=",".join(games), step_size=0.0)
    return plan.run(Path(runs) / name / "model.pt", Path(runs) / name / "plan", cfg, progress=progress)


def plan_summaries(runs: str | Path, nff_plan: str | Path) -> dict[str, dict[str, Any]]:
    """Cumulative success per round of every entry with records, each over the NFF's games it has planned.

    Every baseline record must have executed the same random sequences as the NFF's record of that game
    (same seeds, same candidates); a mismatch is refused by name.
    """
    cfg, games = nff_plan_config(nff_plan)
    cfg = dataclasses.replace(cfg, games=",".join(games))
    out = {"nff": plan.summary(nff_plan, cfg)}
    for name in BASELINES:
        d = Path(runs) / name / "plan"
        if not d.exists():
            continue
        for rec in sorted(d.glob("*.json")):
            mine, nff = read_json(rec), read_json(Path(nff_plan) / rec.name)
            if mine["actions"]["random"] != nff["actions"]["random"]:
                raise ValueError(f"{rec} executed other random sequences than {Path(nff_plan) / rec.name}: "
                                 "the runs did not share seeds and candidates")
        out[name] = plan.summary(d, dataclasses.replace(cfg, step_size=0.0))
    return {k: v for k, v in out.items() if v["games"]}


def _cell(res: dict, k: str) -> str:
    return f"{res[k]:.3f} ± {res[k + '_sem']:.3f}"


def _official(res: dict) -> str:
    o = res.get("official")
    return f"{o['rmse']:.3f} ± {o['rmse_sem']:.3f} / {o['pce']:.4f} / {o['r']:.4f}" if o else "—"


def _rounds(s: dict) -> str:
    rounds = [k for k in s if not k.endswith("_sem")]
    return " | ".join(f"{s[r]:.2f}" + (f" ± {s[r + '_sem']:.2f}" if s[r + "_sem"] is not None else "") for r in rounds)


def render(results: str | Path, plans: dict[str, dict[str, Any]], cmd: str, machine: str, date: str) -> str:
    """Markdown of the I-PHYRE comparison from the per-entry JSON under ``results`` and the plan summaries."""
    results = Path(results)
    rows = {n: read_json(results / f"{n}.json") for n in ENTRIES if (results / f"{n}.json").exists()}
    segs = sorted({r["train_config"]["segment"] for r in rows.values() if "train_config" in r})
    lines = [f"Produced {date} on {machine} by `{cmd}`. Baselines: the 100 training plays, seed, "
             f"{'/'.join(map(str, segs)) or '?'}-frame segments, "
             "batch, optimiser and cosine schedule of the NFF's recipe (`models/iphyre/config.json`), for as many "
             f"epochs as their budget buys (timed before training, at most the paper's {PAPER_EPOCHS}); one "
             "transition per 0.1 s frame. The NFF row is the shipped checkpoint (`models/iphyre/nff.pt`).", "",
             "**Prediction (Table 1, I-PHYRE columns)** — centres of moving objects, canvas units, mean ± SEM over "
             "plays; plays whose rollout diverged are counted and left out of that model's row; then RMSE / PCE / R "
             "as the official code counts them (x, y and θ/10 clipped to [0, 1], every play: `api.official_metrics`), "
             "the count of the paper's numbers beside:", "",
             "| split | model | params | epochs | train min × threads | RMSE | FPE | PCE | R | "
             "official count: RMSE / PCE / R | paper RMSE / FPE / PCE / R |",
             "| --- " * 11 + "|"]
    for split in ("within", "cross"):
        refs = [r["eval"][f"{split}_static"] for r in rows.values() if f"{split}_static" in r["eval"]]
        ref = max(refs, key=lambda x: x["n"]) if refs else None  # every play (a row without diverged ones)
        if ref:
            lines.append(f"| {split} | constant velocity ({ref['n']} plays) | — | — | — | " +
                         " | ".join(_cell(ref, k) for k in METRICS) + f" | {_official(ref)} | — |")
        for name, r in rows.items():
            ev = r["eval"].get(split)
            if not ev:
                continue
            gone = f", {ev['diverged']} diverged" if ev.get("diverged") else ""
            epochs = f"{r['epochs_run']}" + (f" from `{r['init']}`" if r.get("init") else "")
            lines.append(f"| {split} | {r['label']} ({ev['n']} plays{gone}) | {r['parameters'] / 1e3:.0f}k | "
                         f"{epochs} | {r['train_wall_s'] / 60:.1f} × {r['threads']} | " +
                         " | ".join(_cell(ev, k) for k in METRICS) + f" | {_official(ev)} | " +
                         " / ".join(f"{x:g}" for x in PAPER[name][split]) + " |")
    if plans:
        ref = plans.get("nff") or next(iter(plans.values()))
        lines += ["", f"**Interactive planning (Table A5)** — cumulative success 1 − Π(1 − p_i), mean ± SEM over "
                  f"games (the cross games the NFF's recorded run planned), {ref['trials']} trial(s) each, "
                  f"{ref['candidates']} candidates per round; every model is offered the same candidates, so "
                  "*random* (which picks among them with the same seed) is one row:", "",
                  "| model | variant | games | round 1 | round 2 | round 3 | round 4 | round 5 | paper rounds 1–5 |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for name, s in plans.items():
            for v in ("refined", "fixed"):
                if v in s:
                    paper = " / ".join(f"{x:g}" for x in PAPER_PLAN[(name, v)])
                    lines.append(f"| {label(name)} | {'+ refinement' if v == 'refined' else 'no refinement'} | "
                                 f"{s['games']} | {_rounds(s[v])} | {paper} |")
        lines.append(f"| random | — | {ref['games']} | {_rounds(ref['random'])} | "
                     f"{' / '.join(f'{x:g}' for x in PAPER_PLAN[(None, 'random')])} |")
    return "\n".join(lines)
