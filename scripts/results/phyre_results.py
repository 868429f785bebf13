"""Regenerates the PHYRE prediction section of docs/RESULTS.md from a checkpoint: nothing is typed in by hand.

    .venv/bin/python scripts/results/phyre_results.py --ckpt models/phyre/nff.pt \
        --data data/generated/phyre/ball_cross_template_fold1 \
        --test-data data/generated/phyre/ball_cross_template_fold1_test --card models/phyre/README.md

Evaluates the vision NFF from the initial scenes only against the real simulator — on the tasks its
training held out (new tasks of the training templates: within-template) and on the cross-template test
set (templates never seen) — draws the learned force field beside the simulator's (Fig. 3(a)) and one
true-vs-predicted rollout, keeps the JSON under out/results/<section>/, and rewrites the text between the
``<!-- <section>:begin -->`` and ``<!-- <section>:end -->`` markers of docs/RESULTS.md. ``--section
phyre-within`` with a within-template dataset: the within-template NFF (held-out training tasks, test tasks).
"""
from __future__ import annotations

import argparse
import datetime
from pathlib import Path

import numpy as np

from nff_vision.core.checkpoint import load_model, read_checkpoint
from nff_vision.domains.phyre import api, field, viz
from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.domains.phyre.dataset import STEPS_PER_S, PhyreDataset
from nff_vision.domains.phyre.masks import to_rgb
from nff_vision.io import atomic_path, write_json
from nff_vision.report import cached_json, epochs_run, machine, peak_rss_gib, replace_section
from nff_vision.runtime import configure

ROOT = Path(__file__).resolve().parents[2]
# the two held-out sets per setup of the training data: its held-out tasks, and --test-data
EVAL_SETS = {"ball_cross_template": ("within-template (held-out tasks)", "cross-template (unseen templates)"),
             "ball_within_template": ("within-template (held-out training tasks)", "within-template (test tasks)")}
FRAMES = (1, 2, 4, 8, 16)  # seconds after the ball is placed (frames are 1 s apart)


def table(res: dict[str, dict]) -> str:
    lines = ["| test set | quantity | " + " | ".join(f"t = {t} s" for t in FRAMES) + " |",
             "| --- " * (2 + len(FRAMES)) + "|"]
    rows = (("center_err_median", "center_err_static_median", "centre error, median (px)", 0),
            ("iou", "iou_static", "mask IoU, mean", 2),
            ("diverged", None, "rollouts diverged (> 256 px)", 3))
    for name, r in res.items():
        for key, base, label, dec in rows:
            cells = [f"{r[key][t]:.{dec}f}" + (f" ({r[base][t]:.{dec}f})" if base else "") for t in FRAMES]
            lines.append(f"| {name}, {r['rollouts']} rollouts | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def contact_words(mc: dict) -> str:
    """How the checkpoint reads a pair's DeepONet term: the friction law and the bound on repulsion."""
    words = ("friction bounded by Coulomb's law, at most " f"{mc.get('friction_max', 1.0):g} times the repulsion"
             if mc.get("friction", "free") == "coulomb" else "friction unbounded")
    if mc.get("accel_max"):
        words += f", repulsion and free torque saturating at {mc['accel_max']:g} scene units / s²"
    return words


def per_task(ck: dict) -> str:
    meta = ck.get("meta", {})
    n, tasks = meta.get("n_train"), meta.get("train_tasks")
    return f"{n / tasks:.0f}" if n and tasks else "?"


def training_line(ck: dict, rss: float | None) -> str:
    meta, tc = ck.get("meta", {}), ck.get("train_config", {})
    loss = f"robust loss scale {tc['robust_scale']:g}" if tc.get("robust_scale") else "MSE"
    start = (f"fine-tuned from `{tc['init']}`" + (f" (sha256 {meta['init_sha256'][:12]}…)" if "init_sha256" in meta
                                                  else "") + ": ") if tc.get("init") else ""
    return (f"{start}{meta.get('n_train', '?')} training rollouts of {meta.get('train_tasks', '?')} tasks "
            f"({meta.get('val_tasks', '?')} tasks held out), {epochs_run(ck)} epochs of {tc.get('segment', 2)}-frame segments"
            + (f" (weights of epoch {meta['selected_epoch']}, the lowest validation loss)" if "selected_epoch" in meta else "")
            + " in batches of "
            f"{tc.get('batch_size')} grouped by task, {loss}, Adam {tc.get('lr')} cosine to {tc.get('lr_min')}; "
            f"{meta.get('wall_s', float('nan')) / 60:.0f} min wall on this 2-core machine"
            + ("" if rss is None else f", peak memory {rss:.2f} GiB"))


def render(ckpt: Path, res: dict, fields: dict, cmd: str, rss: float | None, figures: dict) -> str:
    ck = read_checkpoint(ckpt)
    mc = ck["model_config"]
    agree = "; ".join(f"{t} ({a['valid_points']} valid placements): cosine {a['cosine']:.2f}, relative error "
                      f"{a['relative_error']:.2f}" for t, a in fields.items())
    return f"""Produced {datetime.date.today().isoformat()} on {machine()} by `{cmd}`
(checkpoint `{ckpt}`: phyre_nff, hidden {mc['hidden']}, {mc['integrator']['method']} step
{mc['integrator']['step_size']} s, {contact_words(mc)}; {training_line(ck, rss)}).

Prediction from what an agent sees (the initial scene with the placed ball, everything at rest), against the
real simulator; per rollout the mean over its dynamic objects, then the median (centre error) or mean (IoU)
over rollouts; in brackets the "nothing moves" baseline. A diverged rollout (objects integrated far off
the scene) makes means meaningless, so their share is given instead. The paper shows PHYRE rollouts only as pictures (Fig. 5), so there is no number to stand beside
these; its quantitative PHYRE result is AUCCESS (issue 5).

{table(res)}

Force field on a red ball placed on a 64 × 64 grid (Fig. 3(a); second differences over 0.1 s of the real
simulator and of the model, the same estimator): {agree}. Picture: `{figures['field']}`; one rollout, real
simulator left, NFF right: `{figures['gif']}`."""


def model_card(ckpt: Path, res: dict, cmd: str, train_cmd: str, rss: float | None) -> str:
    ck = read_checkpoint(ckpt)
    mc = ck["model_config"]
    setup = PhyreDataset(ck["meta"]["data"]).config if Path(ck["meta"]["data"]).exists() else None
    where = f"{setup.setup} fold {setup.fold}" if setup else f"`{ck['meta']['data']}`"
    stride = setup.stride if setup else 60  # a card written without the data: the default recording
    recorded = f"stride {stride} (frames {stride / STEPS_PER_S:g} s apart)"
    return f"""# Model card: PHYRE vision Neural Force Field (`{ckpt}`)

- **What it is**: `phyre_nff` — every object a rigid body; its 256×256 mask enters as a sparse-conv
  embedding (channels {tuple(mc['channels'])}) and as contact geometry (a signed distance field and
  outline samples). A DeepONet (branch: source object; trunk: the touching pair's gap, normal, contact
  point and relative velocity plus the query's own features; hidden {mc['hidden']}, {mc['layers']} layers)
  gives each touching pair's force, read as repulsion along the normal and friction along the tangent at
  the contact point ({contact_words(mc)}), plus a free torque; gravity is learned.
  {mc['integrator']['method'].capitalize()} at {mc['integrator']['step_size']} s.
- **Data**: the real phyre simulator, {where} (train + dev tasks), {per_task(ck)} rollouts
  per task at {recorded}, half solved where possible. `nff phyre generate`.
- **Training**: `{train_cmd}` — {training_line(ck, rss)}.
- **Metrics** (`{cmd}`; centre error in px and mask IoU at t seconds, "nothing moves" in brackets):

{table(res)}

- **Limits**: {epochs_run(ck)} epochs on a 2-core CPU (the paper: 500 on a GPU); "nothing moves" beside every
  number in the table. Errors grow with the horizon (contacts are soft, so objects can sink into thin
  bars), and whether the green ball touches its goal often turns on a few pixels, which limits planning.
  See docs/RESULTS.md.
"""


def main() -> None:
    configure()  # nff_vision.runtime: flush denormals
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default="models/phyre/nff.pt")
    ap.add_argument("--data", default="data/generated/phyre/ball_cross_template_fold1")
    ap.add_argument("--test-data", default="data/generated/phyre/ball_cross_template_fold1_test")
    ap.add_argument("--field-tasks", default="00000:001,00002:197,00008:277")
    ap.add_argument("--grid", type=int, default=64)
    ap.add_argument("--rollout", default="00008:277@0.646,0.557,0.586", help="task@x,y,r for the GIF (default: a solving action of an unseen template)")
    ap.add_argument("--section", default="phyre",
                    help="the RESULTS section, also the figures' prefix (phyre-within: the within-template NFF)")
    ap.add_argument("--out", default=None, help="default out/results/<section>")
    ap.add_argument("--results", default=str(ROOT / "docs/RESULTS.md"))
    ap.add_argument("--figures", default="docs/img")
    ap.add_argument("--card", default=None, help="also write this model card (e.g. models/phyre/README.md)")
    ap.add_argument("--train-log", default=None, help="/usr/bin/time -v log of the training run (peak memory)")
    ap.add_argument("--reuse", action="store_true", help="reuse out/evaluate.json if newer than the checkpoint")
    ap.add_argument("--train-cmd", default="nff phyre train --config models/phyre/config.json --out runs/phyre")
    a = ap.parse_args()
    out, figs = Path(a.out or f"out/results/{a.section.replace('-', '_')}"), Path(a.figures)
    held, test = EVAL_SETS[PhyreDataset(a.data).config.setup]
    out.mkdir(parents=True, exist_ok=True)
    res = cached_json(out / "evaluate.json", a.reuse, a.ckpt,
                      lambda: {held: api.evaluate(a.ckpt, a.data, held_out=True), test: api.evaluate(a.ckpt, a.test_data)})
    res = {k: res[k] for k in (held, test)}  # in this order (the file's keys are sorted)
    model = load_model(a.ckpt).eval()
    actions = field.grid_actions(a.grid, 0.2)
    panels, fields = [], {}
    task, act = a.rollout.split("@")
    with PhyreWorker() as w:
        for t in a.field_tasks.split(","):
            true, valid = field.true_field(w, t, actions)
            learned = field.learned_field(model, w, t, actions, valid)
            panels.append({"task": t, "image": w.init([t])[1][0], "true": true, "learned": learned})
            fields[t] = {**field.agreement(true[valid], learned[valid]), "valid_points": int(valid.sum())}
        true_frames, pred_frames, _ = api.rollout_frames(model, w, task, viz.parse_action(act))
    write_json(out / "field.json", fields)
    prefix = a.section.replace("-", "_")
    figures = {"field": str(figs / f"{prefix}_field.png"), "gif": str(figs / f"{prefix}_rollout.gif")}
    field.plot_fields(figures["field"], panels, a.grid)
    viz.save_frames(viz.side_by_side(to_rgb(true_frames), to_rgb(pred_frames)), figures["gif"])
    cmd = (f"python scripts/results/phyre_results.py --ckpt {a.ckpt} --data {a.data} --test-data {a.test_data}"
           + ("" if a.section == "phyre" else f" --section {a.section} --rollout {a.rollout}"))
    rss = peak_rss_gib(a.train_log)
    block = render(Path(a.ckpt), res, fields, cmd, rss, figures)
    print(block)
    replace_section(a.results, a.section, block)
    print(f"updated {a.results}")
    if a.card:
        with atomic_path(a.card) as tmp:
            tmp.write_text(model_card(Path(a.ckpt), res, cmd, a.train_cmd, rss))
        print(f"wrote {a.card}")


if __name__ == "__main__":
    np.seterr(invalid="ignore")
    main()
