"""Baselines and ablations side by side on the N-body data (Tables 1, 2, 3, A1, A2, A3).

Every entry is a registered model with a config, trained by the one trainer (``api.train`` -> ``core.fit``)
on the same ``train.npz`` with the same seed and training settings, under the same *compute budget*: a
number of minutes, turned into a number of epochs by timing a few steps of that model first (so every
cosine schedule runs to its end). Each entry then gets the same Table 1 evaluation and, where asked, the
Table 3 planner that suits it: backward integration for ODE models, gradient optimisation of the initial
state for discrete transition models (which cannot run backward). Results are kept per entry as JSON; a
rerun skips entries already done, and an interrupted training resumes from its checkpoint.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from ...core.budget import budgeted_run, stored_result
from ...core.integrate import IntegratorConfig
from ...core.metrics import summarize, trajectory_metrics
from ...core.registry import create_model
from ...io import read_json, write_json
from . import api
from .data import load_trajectories


@dataclasses.dataclass(frozen=True)
class Entry:
    """One row: a registered model, its config overrides, its label and the planner that suits it."""

    model: str
    model_config: dict
    label: str
    planner: str  # "backward" (ODE models) or "gradient" (discrete transitions)


ENTRIES: dict[str, Entry] = {
    "nff": Entry("nbody_nff", {}, "NFF (DeepONet + ODE)", "backward"),
    "nff_mlp": Entry("nbody_nff", {"operator": "mlp"}, "w/o NOL (MLP pair force + ODE)", "backward"),
    "interaction_network": Entry("interaction_network", {}, "IN (learned transition, one per frame)", "gradient"),
    "wo_ode": Entry("interaction_network", {"substeps": 20}, "w/o ODE (IN stepping at 5e-3)", "gradient"),
    "slotformer": Entry("slotformer", {}, "SlotFormer (state tokens)", "gradient"),
    "segno": Entry("segno", {}, "SEGNO (equivariant graph ODE)", "backward"),
    "gcn": Entry("gcn", {}, "GCN", "gradient"),
    "egnn": Entry("egnn", {}, "EGNN", "gradient"),
    "graph_ode": Entry("graph_ode", {}, "GraphODE", "backward"),
}

# The paper's RMSE: (within [0,T], within [0,3T], cross [0,3T]) from Table 1 (NFF, IN, SlotFormer, SEGNO),
# Table A1 (GCN, EGNN, GraphODE) and Table 2 (w/o NOL); Table 3 planning MSE (within, cross).
PAPER_RMSE = {"nff": (0.097, 0.525, 1.226), "nff_mlp": (0.120, 0.540, 1.347),
              "interaction_network": (0.200, 0.752, 6.942), "slotformer": (0.214, 1.092, 2.533),
              "segno": (0.079, 0.690, 2.759), "gcn": (0.256, 0.890, 4.343), "egnn": (0.096, 0.718, 8.394),
              "graph_ode": (0.252, 0.974, 3.920), "wo_ode": (0.354, 0.949, 3.518)}  # wo_ode: Table 2
PAPER_PLAN = {"nff": (0.067, 0.140), "interaction_network": (0.651, 4.654), "slotformer": (0.837, 4.018)}
# Table A2: Euler 5e-3 and adaptive 1e-5 share Table 2's numbers; (within [0,T], cross) RMSE and relative steps.
PAPER_INTEGRATORS = {"euler 0.001": (0.097, 1.226, None), "euler 0.005": (0.120, 1.251, 1.00),
                     "midpoint 0.005": (0.097, 1.736, 2.00), "heun3 0.005": (0.096, 1.489, 3.00),
                     "rk4 0.005": (0.094, 1.292, 4.00), "adaptive 0.0001": (0.095, 1.712, 0.28),
                     "adaptive 1e-05": (0.092, 1.788, 0.36), "adaptive 1e-06": (0.097, 1.609, 0.56),
                     "adaptive 1e-07": (0.095, 1.556, 1.07)}


def model_config(entry: Entry, base: api.ExperimentConfig) -> dict:
    """The entry's model config; entries of the base experiment's model start from its config."""
    return {**base.model_config, **entry.model_config} if entry.model == base.model else dict(entry.model_config)


def run_entry(name: str, data_dir: str | Path, runs: str | Path, results: str | Path, base: api.ExperimentConfig,
              minutes: float, plan: bool = False, plan_n: int = 200, plan_cross_n: int = 40,
              progress: bool = True) -> dict[str, Any]:
    """Trains (or resumes), evaluates and optionally plans entry ``name``; writes ``results/<name>.json``.

    ``base`` (the shipped N-body experiment) gives the training settings every entry shares, and the NFF
    entries' model config; ``minutes`` is each entry's training budget.
    """
    if name not in ENTRIES:
        raise KeyError(f"unknown comparison entry {name!r}; valid: {list(ENTRIES)}")
    entry, data_dir = ENTRIES[name], Path(data_dir)
    out_json, run_dir = Path(results) / f"{name}.json", Path(runs) / name
    res = stored_result(out_json, minutes)
    if res is None:
        res = train_and_evaluate(name, data_dir, run_dir, base, minutes, progress)
        write_json(out_json, res)
    if plan and "plan" not in res:
        res["plan"] = {}
        ckpt = run_dir / "model.pt"
        for split, n in (("within", plan_n), ("cross", plan_cross_n)):
            res["plan"].update(api.plan(ckpt, data_dir, n=n, method=entry.planner, splits=(split,)))
        write_json(out_json, res)
    return res


def train_and_evaluate(name: str, data_dir: Path, run_dir: Path, base: api.ExperimentConfig, minutes: float,
                       progress: bool) -> dict[str, Any]:
    """Trains on the budget (resuming a started run with the epochs it chose) and evaluates (Table 1)."""
    entry = ENTRIES[name]
    torch.manual_seed(base.train.seed)
    model = create_model(entry.model, model_config(entry, base))

    def fit_run(cfg):
        exp = api.ExperimentConfig(model=entry.model, model_config=model_config(entry, base), train=cfg)
        api.train(data_dir, run_dir, exp, progress=progress)

    return {"entry": name, "label": entry.label, "model": entry.model,
            **budgeted_run(run_dir, model, load_trajectories(data_dir / "train.npz"), base.train, minutes, fit_run,
                           lambda ckpt: api.evaluate(ckpt, data_dir))}


def constant_velocity(data_dir: str | Path, results: str | Path, horizon: int = 50) -> dict[str, Any]:
    """The no-model reference row: every body keeps its initial velocity (same settings and metrics)."""
    out: dict[str, Any] = {}
    for name, split, frames in (("within_T", "within", horizon), ("within_3T", "within", 3 * horizon),
                                ("cross_3T", "cross", 3 * horizon)):
        traj = load_trajectories(Path(data_dir) / f"{split}.npz").truncate(frames)
        pred = traj.constant_velocity()
        out[name] = {**summarize(trajectory_metrics(pred, traj.q, traj.valid, traj.length)), "n": len(traj)}
    res = {"entry": "constant_velocity", "label": "constant velocity (no model)", "eval": out}
    write_json(Path(results) / "constant_velocity.json", res)
    return res


INTEGRATORS = (("euler", 1e-3), ("euler", 5e-3), ("midpoint", 5e-3), ("heun3", 5e-3), ("rk4", 5e-3),
               ("adaptive", 1e-4), ("adaptive", 1e-5), ("adaptive", 1e-6), ("adaptive", 1e-7),
               ("verlet", 0.1), ("rk4", 0.1))


def integrator_sweep(ckpt: str | Path, data_dir: str | Path, out_json: str | Path, n_within: int = 200,
                     n_cross: int = 40, methods=INTEGRATORS) -> dict[str, Any]:
    """One trained field integrated at test time by each method (within [0,T] and cross [0,3T]); resumable."""
    out_json = Path(out_json)
    res = read_json(out_json) if out_json.exists() else {}
    for method, x in methods:
        key = f"{method} {x:g}"
        if key in res:
            had = (res[key]["within_T"]["n"], res[key]["cross_3T"]["n"])
            if had != (n_within, n_cross):
                raise ValueError(f"{out_json}: {key!r} was measured on {had} within/cross trajectories, not "
                                 f"{(n_within, n_cross)}; pass that --sweep-n, or use another --results directory")
            continue
        integ = IntegratorConfig(method=method, step_size=x if method != "adaptive" else 1e-3,
                                 tol=x if method == "adaptive" else 1e-5)
        ev = api.evaluate(ckpt, data_dir, integrator=integ, settings=("within_T",), n=n_within)
        ev.update(api.evaluate(ckpt, data_dir, integrator=integ, settings=("cross_3T",), n=n_cross))
        res[key] = ev
        write_json(out_json, res)
    return res


def _cell(res: dict | None, key: str = "rmse") -> str:
    if not res:
        return "—"
    cell = f"{res[key]:.3g} ± {res[key + '_sem']:.2g} ({res[key + '_median']:.3g})"
    return cell + (f", {res['diverged']} of {res['n']} diverged" if res.get("diverged") else "")


def _plan_cell(res: dict) -> str:
    cell = f"{res['mse']:.3g} ± {res['mse_sem']:.2g}"
    return cell + (f", {res['diverged']} of {res['n']} diverged" if res.get("diverged") else "")


def render(results: str | Path, integrators: str | Path | None, cmd: str, machine: str, date: str) -> str:
    """Markdown of the comparison tables from the per-entry JSON under ``results``."""
    results = Path(results)
    rows = {n: read_json(results / f"{n}.json") for n in ENTRIES if (results / f"{n}.json").exists()}
    lines = [f"Produced {date} on {machine} by `{cmd}`. Every model: the same 200 training trajectories, seed, "
             "5-frame segments, batch, optimiser and cosine schedule as the shipped NFF (`models/nbody/config.json`), "
             "for as many epochs as its budget buys (timed before training).", "",
             "**Prediction (Table 1 / Table 2 / Table A1)** — RMSE mean ± SEM over trajectories (median), "
             "positions; rollouts that reached NaN/inf are counted and left out of that cell; paper's RMSE beside each:", "",
             "| model | params | budget | epochs | train min | within [0,T] | paper | within [0,3T] | paper | cross [0,3T] | paper |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    ref = results / "constant_velocity.json"
    if ref.exists():
        ev = read_json(ref)["eval"]
        lines.append("| constant velocity (no model) | — | — | — | — | " + " | ".join(
            f"{_cell(ev.get(s))} | —" for s in ("within_T", "within_3T", "cross_3T")) + " |")
    for name, r in rows.items():
        ev, paper_txt = r["eval"], [f"{a:.3f}" for a in PAPER_RMSE[name]]
        lines.append(f"| {ENTRIES[name].label} | {r['parameters'] / 1e3:.0f}k | {r['budget_minutes']:g} min × {r['threads']} thr | "
                     f"{r['epochs_run']} | {r['train_wall_s'] / 60:.1f} | " + " | ".join(
                         f"{_cell(ev.get(s))} | {p}" for s, p in zip(("within_T", "within_3T", "cross_3T"), paper_txt)) + " |")
    planned = {n: r for n, r in rows.items() if "plan" in r}
    if planned:
        lines += ["", "**Initial-state recovery from the state after 50 steps (Table 3 / A3)** — MSE over positions "
                  "and velocities, mean ± SEM; wall time on this CPU:", "",
                  "| model | planner | within n | within MSE | paper | within s | cross n | cross MSE | paper | cross s |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for name, r in planned.items():
            w, c = r["plan"].get("within"), r["plan"].get("cross")
            pw, pc = (f"{x:.3f}" for x in PAPER_PLAN[name]) if name in PAPER_PLAN else ("—", "—")
            lines.append(f"| {ENTRIES[name].label} | {ENTRIES[name].planner} | {w['n']} | {_plan_cell(w)} | {pw} | "
                         f"{w['wall_s']:.1f} | {c['n']} | {_plan_cell(c)} | {pc} | {c['wall_s']:.1f} |")
    if integrators and Path(integrators).exists():
        sweep = read_json(integrators)
        base = sweep.get("euler 0.005", {}).get("within_T", {}).get("nfe_per_frame")
        lines += ["", "**Integrators at test time (Table 2 / A2 methods)** on the shipped field `models/nbody/nff.pt` "
                  "(trained with Verlet 0.1; the paper trains one model per method) — RMSE mean ± SEM (median); "
                  "force evaluations per frame and relative to Euler 5e-3:", "",
                  "| method | evals/frame | relative | paper relative | within [0,T] (n) | paper | cross [0,3T] (n) | paper |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        order = [f"{m} {x:g}" for m, x in INTEGRATORS]
        for key, ev in sorted(sweep.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)):
            w, c = ev["within_T"], ev["cross_3T"]
            pw, pc, prel = PAPER_INTEGRATORS.get(key, (None, None, None))
            nfe = (w["nfe_per_frame"] * w["n"] + c["nfe_per_frame"] * c["n"]) / (w["n"] + c["n"])
            rel = f"{nfe / base:.2f}" if base else "—"
            lines.append(f"| {key} | {nfe:.1f} | {rel} | {prel if prel is not None else '—'} | {_cell(w)} ({w['n']}) | "
                         f"{pw if pw is not None else '—'} | {_cell(c)} ({c['n']}) | {pc if pc is not None else '—'} |")
    return "\n".join(lines)
