"""Regenerates the N-body section of docs/RESULTS.md from a checkpoint: nothing is typed in by hand.

    .venv/bin/python scripts/results/nbody_results.py --ckpt models/nbody/nff.pt --data data/nbody [--gradient]

Runs the Table 1 evaluation, backward planning (and, with --gradient, the gradient-optimisation planner)
and the force-field probe, keeps their JSON under out/results/nbody/, and rewrites the text between the
``<!-- nbody:begin -->`` and ``<!-- nbody:end -->`` markers of docs/RESULTS.md.
"""
from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

import torch

from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.core.integrate import IntegratorConfig
from nff_vision.domains.nbody import api
from nff_vision.domains.nbody.model import not_in_paper
from nff_vision.domains.nbody.plots import plot_field
from nff_vision.io import atomic_path, write_json
from nff_vision.report import cpu_name, peak_rss_gib, replace_section
from nff_vision.runtime import configure

ROOT = Path(__file__).resolve().parents[2]
PAPER_T1 = {  # Table 1, NFF column: (within [0,T], within [0,3T], cross [0,3T])
    "rmse": (0.097, 0.525, 1.226), "fpe": (0.104, 0.592, 1.418), "pce": (0.007, 0.021, 0.035), "r": (0.996, 0.949, 0.803)}
PAPER_PLAN = {"within": 0.067, "cross": 0.140}  # Table 3, NFF
PAPER_PLAN_S = {"within": 1.717, "cross": 1.716}  # Table A3, NFF backward integration (GPU)


def fmt(res: dict, key: str) -> str:
    return f"{res[key]:.3f} ± {res[key + '_sem']:.3f}"


def loss_name(tc: dict) -> str:
    """``robust loss scale 0.0001`` or ``plain MSE loss``, from a checkpoint's train config."""
    c = tc.get("robust_scale", 0.0)
    return f"robust loss scale {c:g}" if c else "plain MSE loss"


def output_name(mc: dict) -> str:
    if mc.get("output", "force") == "field":
        return "read as force per unit receiver mass (`output=field`), so dv/dt is the network's output"
    return "divided by the explicit mass"


def integration(ck: dict) -> str:
    """``verlet step 0.1``, or, for a checkpoint with a test-time integrator (``nff checkpoint integrator``),
    ``trained with verlet step 0.1, evaluated and planned with verlet step 0.01``."""
    def name(i: dict) -> str:
        if i["method"] != "adaptive":
            return f"{i['method']} step {i['step_size']:g}"
        return f"adaptive tol {i['tol']:g}" + (", every trajectory on its own steps" if i.get("norm") == "own" else "")

    trained = name(ck["model_config"]["integrator"])
    test = ck.get("test_integrator")
    return trained if test is None else f"trained with {trained}, evaluated and planned with {name(test)}"


def structure(mc: dict) -> str:
    return "".join(f", {p}" for p in not_in_paper(mc))


def render(ckpt_path: Path, ev: dict, plans: dict, field: dict, cmd: str, official: dict | None = None) -> str:
    ck = read_checkpoint(ckpt_path)
    meta, tc = ck.get("meta", {}), ck.get("train_config", {})
    epochs = ck.get("history", {}).get("epoch", [0])[-1]
    today = datetime.date.today().isoformat()
    n = torch.get_num_threads()
    machine = f"{cpu_name()}, {n} thread{'s' if n != 1 else ''}, no GPU"
    lines = [
        f"Produced {today} on {machine} by `{cmd}`",
        f"(checkpoint `{ckpt_path}`: {ck['model_name']}, hidden {ck['model_config']['hidden']}, "
        f"{ck['model_config'].get('layers', 3)} layers, output {ck['model_config'].get('output', 'force')}"
        f"{structure(ck['model_config'])}, "
        f"{integration(ck)}, {epochs} epochs "
        f"of batch {tc.get('batch_size')}, {tc.get('segment')}-frame segments (stride {tc.get('segment_stride', 1)}), "
        f"augmentation {tc.get('augment') or 'none'}, {loss_name(tc)}, "
        f"trained in {meta.get('wall_s', float('nan')) / 60:.1f} min on {meta.get('n_train', '?')} trajectories).",
        "",
        "**Table 1, N-body (ours vs the paper's NFF)** — mean ± SEM over trajectories, positions only:",
        "",
        "| metric | within [0,T] | paper | within [0,3T] | paper | cross [0,3T] | paper |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for k in ("rmse", "fpe", "pce", "r"):
        row = [k.upper()]
        for i, s in enumerate(("within_T", "within_3T", "cross_3T")):
            row += [fmt(ev[s], k), f"{PAPER_T1[k][i]:.3f}"]
        lines.append("| " + " | ".join(row) + " |")
    lines.append("| RMSE median | " + " | ".join(f"{ev[s]['rmse_median']:.3f} | —" for s in ("within_T", "within_3T", "cross_3T")) + " |")
    lines += ["", "**Table 3 / A3, initial-state recovery from the state after 50 steps** (MSE over positions and "
              "velocities of every body; wall time for all scenarios in one batch on this CPU):", "",
              "| planner | scenarios (within / cross) | within MSE | paper | within s | paper s (GPU) | cross MSE | paper | cross s |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for method, res in plans.items():
        w, c = res["within"], res["cross"]
        backward = method.startswith("backward")  # the paper's planner, at any integrator
        pw = f"{PAPER_PLAN['within']:.3f}" if backward else "—"
        pc = f"{PAPER_PLAN['cross']:.3f}" if backward else "—"
        ps = f"{PAPER_PLAN_S['within']:.2f}" if backward else "—"
        lines.append(f"| NFF {method} | {w['n']} / {c['n']} | {fmt(w, 'mse')} | {pw} | {w['wall_s']:.2f} | {ps} | "
                     f"{fmt(c, 'mse')} | {pc} | {c['wall_s']:.2f} |")
    if official:
        w, c = official["within"], official["cross"]
        lines += ["", f"Backward, the official planning script's way (from the state at frame 49, each scenario's squared "
                  f"error averaged over every body slot of the file, padding included): within {w['mse_padded']:.3f}, "
                  f"cross {c['mse_padded']:.3f} (paper {PAPER_PLAN['within']:.3f} / {PAPER_PLAN['cross']:.3f}). Median over "
                  f"scenarios in the table's own terms: within {plans['backward']['within']['mse_median']:.4f}, "
                  f"cross {plans['backward']['cross']['mse_median']:.3f}."]
    inside = sorted(e for d, e in zip(field["distance"], field["relative_error"]) if 1 <= d <= 3)
    outside = sorted(e for d, e in zip(field["distance"], field["relative_error"]) if d > 3)
    lines += ["", f"**Learned force vs Newton** (test mass {field['test_mass']} around central mass "
              f"{field['central_mass']}; `out/results/nbody/field.png`): median relative error "
              f"{inside[len(inside) // 2]:.3f} for r in [1, 3] (training radii), "
              f"{outside[len(outside) // 2]:.3f} for r in (3, 6] (extrapolation)."]
    return "\n".join(lines)


def model_card(ckpt_path: Path, ev: dict, plans: dict, cmd: str, train_cmd: str, rss: float | None,
               where: str = "2 CPU cores") -> str:
    ck = read_checkpoint(ckpt_path)
    meta, tc, mc = ck.get("meta", {}), ck.get("train_config", {}), ck["model_config"]
    hist = ck.get("history", {})
    rows = "\n".join(f"| {s} | {fmt(ev[s], 'rmse')} | {fmt(ev[s], 'fpe')} | {fmt(ev[s], 'r')} |"
                      for s in ("within_T", "within_3T", "cross_3T"))
    return f"""# Model card: N-body Neural Force Field (`models/nbody/nff.pt`)

- **What it is**: `nbody_nff` — pairwise DeepONet force (branch: source mass; trunk: receiver mass and
  relative position{structure(mc)}; hidden {mc['hidden']}, {mc['layers']} layers each) {output_name(mc)}.
  Integration: {integration(ck)} (frames are 0.1 apart).
- **Data**: the paper's N-body training split, generated here with REBOUND (ias15, G = 1):
  {meta.get('n_train', '?')} trajectories of 50 frames (50 each of 2-/3-body planetary/cometary), cut into
  {tc.get('segment')}-frame segments starting every {tc.get('segment_stride', 1)} frames; validation split of its own seed. `nff nbody generate --out data/nbody`.
- **Training**: `{train_cmd}` — {hist.get('epoch', [0])[-1]} epochs, batch {tc.get('batch_size')} segments,
  Adam lr {tc.get('lr')} cosine to {tc.get('lr_min')}, weight decay {tc.get('weight_decay')},
  grad clip {tc.get('grad_clip')}, bf16 matmuls {tc.get('autocast_bf16')}, augmentation
  {tc.get('augment') or 'none'}, {loss_name(tc)}, seed {tc.get('seed')};
  {meta.get('wall_s', float('nan')) / 60:.1f} min on {where}{'' if rss is None else f', peak memory {rss:.2f} GiB'}.
- **Metrics** (`{cmd}`; positions, mean ± SEM over 200 trajectories; see docs/RESULTS.md for the paper's):

| setting | RMSE | FPE | R |
| --- | --- | --- | --- |
{rows}

- Backward planning MSE (200 scenarios): {plan_lines(plans, ck)}.
- **Against the paper's NFF** (Table 1): {versus(ev)}.
- **Limits**: trained on radii 1–3 and 1–2 orbiting bodies; close encounters between orbiting bodies are
  chaotic and dominate the mean errors on 150-frame rollouts (the true force integrated by a fixed-step
  solver has the same problem); see docs/RESULTS.md ("Reading the N-body numbers").{cost_line(ck, ev)}
"""


def cost_line(ck: dict, ev: dict) -> str:
    """For a checkpoint with a test-time integrator: what it costs against the training one, measured."""
    if not ck.get("test_integrator"):
        return ""
    c = ev["cross_3T"]
    return (f"\n  Its test-time integrator takes {c['nfe_per_frame']:.0f} force evaluations per cross frame on average "
            f"({c['rollout_s']:.0f} s for the {c['n']} cross rollouts here; it trained with "
            f"{ck['model_config']['integrator']['method']} at step {ck['model_config']['integrator']['step_size']:g}). "
            "At fixed steps its short-range pull makes close encounters go wrong (docs/RESULTS.md, test-time integrators).")


def plan_lines(plans: dict, ck: dict) -> str:
    """Every backward planner's within and cross MSE, for the card."""
    own = "its test-time integrator" if ck.get("test_integrator") else "its integrator"
    parts = []
    for method, res in plans.items():
        if method.startswith("backward"):
            how = method.partition(", ")[2] or own
            parts.append(f"{how}: within {fmt(res['within'], 'mse')}, cross {fmt(res['cross'], 'mse')}")
    return "; ".join(parts)


def versus(ev: dict) -> str:
    """Which Table 1 settings this checkpoint beats the paper's NFF on, per metric (lower is better, R higher)."""
    names = ("within [0,T]", "within [0,3T]", "cross [0,3T]")
    parts = []
    for k in ("rmse", "fpe", "r"):
        ours = [ev[s][k] for s in ("within_T", "within_3T", "cross_3T")]
        better = [n for n, o, p in zip(names, ours, PAPER_T1[k]) if (o > p if k == "r" else o < p)]
        parts.append(f"{k.upper()} better on {len(better)} of 3" + (f" ({', '.join(better)})" if better else ""))
    return "; ".join(parts)


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default="models/nbody/nff.pt")
    ap.add_argument("--data", default="data/nbody")
    ap.add_argument("--gradient", action="store_true", help="also run the gradient-optimisation planner")
    ap.add_argument("--gradient-cross-n", type=int, default=40, help="cross scenarios for the gradient planner")
    ap.add_argument("--out", default="out/results/nbody")
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"))
    ap.add_argument("--card", default=None, help="also write this model card (e.g. models/nbody/README.md)")
    ap.add_argument("--train-log", default=None, help="/usr/bin/time -v log of the training run (peak memory)")
    ap.add_argument("--train-cmd", default="nff nbody train --config models/nbody/config.json --out runs/nbody")
    ap.add_argument("--train-where", default="2 CPU cores", help="what the training ran on, for the card")
    ap.add_argument("--reuse", action="store_true",
                    help="re-render from the JSON of an earlier run in --out instead of measuring again")
    a = ap.parse_args()
    out = Path(a.out)
    if a.reuse:  # re-render from the JSON an earlier run of the same checkpoint left in --out
        ev, plans = json.loads((out / "evaluate.json").read_text()), json.loads((out / "plan.json").read_text())
        official, field = plans.pop("backward_official"), json.loads((out / "field.json").read_text())
        return publish_all(a, ev, plans, official, field)
    ev = api.evaluate(a.ckpt, a.data)
    write_json(out / "evaluate.json", ev)
    plans = {"backward": api.plan(a.ckpt, a.data, method="backward")}
    ck = read_checkpoint(a.ckpt)
    trained = IntegratorConfig(**ck["model_config"]["integrator"]) if ck.get("test_integrator") else None
    if trained:  # a checkpoint tested at another integrator than it trained with: that one too, for comparison
        plans[f"backward, {trained.method} {trained.step_size:g} (as trained)"] = api.plan(a.ckpt, a.data, integrator=trained)
    if a.gradient:  # Adam on the initial state, 100 iterations: far costlier, so cross uses fewer scenarios
        # its 100 differentiated forward rollouts use the training integrator (an adaptive one is ~100x dearer)
        name = "gradient" + (f", {trained.method} {trained.step_size:g}" if trained else "")
        plans[name] = {**api.plan(a.ckpt, a.data, method="gradient", splits=("within",), integrator=trained),
                       **api.plan(a.ckpt, a.data, method="gradient", n=a.gradient_cross_n, splits=("cross",),
                                  integrator=trained)}
    official = api.plan(a.ckpt, a.data, target_frame=49)  # the official script starts from frame 49
    write_json(out / "plan.json", {**plans, "backward_official": official})
    field = api.newton_field(a.ckpt)
    write_json(out / "field.json", field)
    plot_field(field, out / "field.png")
    publish_all(a, ev, plans, official, field)


def publish_all(a: argparse.Namespace, ev: dict, plans: dict, official: dict, field: dict) -> None:
    """Writes the RESULTS section (and the card, with ``--card``) from the measured dicts."""
    cmd = f"python scripts/results/nbody_results.py --ckpt {a.ckpt} --data {a.data}" + (
        f" --gradient --gradient-cross-n {a.gradient_cross_n}" if a.gradient else "")
    block = render(Path(a.ckpt), ev, plans, field, cmd, official)
    print(block)
    replace_section(a.results, "nbody", block)
    print(f"updated {a.results}")
    if a.card:
        with atomic_path(a.card) as tmp:
            tmp.write_text(model_card(Path(a.ckpt), ev, plans, cmd, a.train_cmd, peak_rss_gib(a.train_log), a.train_where))
        print(f"wrote {a.card}")


if __name__ == "__main__":
    main()
