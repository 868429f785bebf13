"""The NFF's contact forces at the real states, pair by pair: does a load reach the body it rests on?

    .venv/bin/python scripts/studies/phyre_pair_forces.py --run dense=models/phyre_dense/nff.pt \
        --run 'training noise=models/phyre_noise/model.pt' --tasks-per-template 10 --section phyre-pair-forces

A rollout mixes two errors: wrong forces and states that have drifted. This probe removes the second. For the
first solving candidate of benchmark tasks, the real simulator's states are recorded every 0.1 s (phyre's own
velocities), and at every real frame of the first ``SECONDS`` s the model's contact terms are evaluated there
(``PhyreForce.pair_terms``: what each source gives each query). Per model, over the frames:

- third law: for every pair of movable objects within ``TOUCH_PX`` of each other (both directions are
  evaluated), the imbalance ``|m_q a_q + m_s a_s| / (|m_q a_q| + |m_s a_s|)`` of their contact forces (0 when
  action equals reaction, 1 when only one side is pushed), its median and the share above 0.5; and, of those
  pairs, the share where the lighter object gets less force than the heavier (a load that does not reach the
  light body it rests on, or strikes);
- turning: for every movable body that is not a ball, at the frames where its real angular acceleration
  (centred difference of phyre's angular velocities) exceeds ``ALPHA_MIN``, the share whose predicted angular
  acceleration has the same sign, and the median ratio of magnitudes, predicted / real;
- rest: for every movable object that is really at rest (slower than ``REST_PX_S`` at the frame and both
  neighbours) and touches something, the median of the predicted net acceleration (contacts plus gravity;
  0 in reality), px/s².

The JSON is kept under out/results/<section>.json.
"""
from __future__ import annotations

import numpy as np

STRIDE = 6  # simulator steps between recorded frames: 0.1 s
SECONDS = 5.0
TOUCH_PX = 2.0
ALPHA_MIN = 1.0  # rad / s²
REST_PX_S = 2.0


def frame_terms(model, shard) -> dict[str, np.ndarray]:
    """The model's pair terms at every real frame of the first ``SECONDS`` s of a one-rollout shard, and the
    real motion there (arrays over frames, objects and pairs; scene units, rad)."""
    import torch

    from nff_vision.domains.phyre.api import states_context
    from nff_vision.domains.phyre.states import BankBuilder, shard_states

    bank = BankBuilder()
    st = shard_states(shard, bank)
    T = min(int(st["length"][0]), int(round(SECONDS / shard.frame_dt)) + 1)
    q = torch.from_numpy(st["q"][0, :T]).float()  # [T, N, 3], each frame a batch row
    qd = torch.from_numpy(st["qd"][0, :T]).float()
    model.attach(bank.build())
    ctx = states_context({k: np.repeat(st[k][:1], T, 0) for k in ("obj_id", "color", "theta0")})
    with torch.no_grad():
        ctx = model.prepare(ctx, q)
        pr = model.force.pair_terms(q, qd, ctx)
    return {"b": pr["b"].numpy(), "q": pr["q"].numpy(), "s": pr["s"].numpy(), "gap": pr["gap"].numpy(),
            "acc": pr["acc"].double().numpy(), "area": ctx["area"][0].double().numpy(),
            "movable": ctx["movable"][0].numpy() > 0, "disc": ctx["radius"][0].numpy() > 0,
            "rho": ctx["extent"][0].double().numpy(), "gravity": float(model.force.gravity.detach()),
            "qd": st["qd"][0, :T].astype(np.float64), "dt": shard.frame_dt}


def measure(t: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-case samples of the three measures (module docstring) from ``frame_terms``."""
    from nff_vision.domains.phyre.states import SCENE

    T, N = t["qd"].shape[:2]
    b, qi, si, acc = t["b"], t["q"], t["s"], t["acc"]
    touch = t["gap"] < TOUCH_PX / SCENE
    # third law: both directions of a touching pair of movable objects
    key = {(int(b[p]), int(qi[p]), int(si[p])): p for p in np.flatnonzero(touch & (si < N))}
    imbalance, light_less = [], []
    for (f, i, j), p in key.items():
        r = key.get((f, j, i))
        if i > j or r is None or not (t["movable"][i] and t["movable"][j]):
            continue
        fi, fj = t["area"][i] * acc[p, :2], t["area"][j] * acc[r, :2]
        total = np.linalg.norm(fi) + np.linalg.norm(fj)
        if total <= 0:
            continue
        imbalance.append(np.linalg.norm(fi + fj) / total)
        light, heavy = (fi, fj) if t["area"][i] < t["area"][j] else (fj, fi)
        light_less.append(np.linalg.norm(light) < np.linalg.norm(heavy))
    # turning: real angular acceleration from phyre's angular velocities (centred differences)
    omega = t["qd"][..., 2] / t["rho"]  # [T, N]
    alpha_pred = np.zeros((T, N))
    np.add.at(alpha_pred, (b, qi), acc[:, 2])
    real, pred = [], []
    if T >= 3:
        alpha_real = (omega[2:] - omega[:-2]) / (2 * t["dt"])  # frames 1..T-2
        turning = (np.abs(alpha_real) > ALPHA_MIN) & (t["movable"] & ~t["disc"])[None]
        real, pred = alpha_real[turning], alpha_pred[1:-1][turning]
    # rest: net predicted acceleration of objects really at rest and touching something
    lin = np.zeros((T, N, 2))
    np.add.at(lin, (b, qi), acc[:, :2])
    lin[..., 1] += t["gravity"]
    touching = np.zeros((T, N), bool)
    touching[b[touch], qi[touch]] = True
    speed = np.linalg.norm(t["qd"][..., :2], axis=-1) * SCENE
    still = speed < REST_PX_S
    rest = np.zeros((T, N), bool)
    if T >= 3:
        rest[1:-1] = still[1:-1] & still[:-2] & still[2:] & touching[1:-1] & t["movable"][None]
    return {"imbalance": np.array(imbalance), "light_less": np.array(light_less, bool), "alpha_real": np.asarray(real),
            "alpha_pred": np.asarray(pred), "rest_acc": np.linalg.norm(lin[rest], axis=-1) * SCENE}


def summarize(rows: list[dict]) -> dict[str, float]:
    cat = {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}
    med = lambda x: float(np.median(x)) if len(x) else float("nan")  # noqa: E731
    mean = lambda x: float(np.mean(x)) if len(x) else float("nan")  # noqa: E731
    ar, ap = cat["alpha_real"], cat["alpha_pred"]
    return {"pairs": int(len(cat["imbalance"])), "imbalance": med(cat["imbalance"]),
            "one_sided": mean(cat["imbalance"] > 0.5), "light_less": mean(cat["light_less"]),
            "turning": int(len(ar)), "right_sign": mean(np.sign(ap) == np.sign(ar)),
            "alpha_ratio": med(np.abs(ap) / np.abs(ar)), "resting": int(len(cat["rest_acc"])),
            "rest_acc_px": med(cat["rest_acc"])}


def main() -> None:
    from nff_vision.domains.phyre import devbench

    a = devbench.probe_parser(__doc__, "phyre-pair-forces").parse_args()


    runs, models = devbench.probe_models(a.run, a.set)
    rows: dict[str, list[dict]] = {name: [] for name, _ in runs}
    cases = []
    for task, shard in devbench.probe_cases(a.bench, a.tasks_per_template, "pair forces", stride=STRIDE):
        cases.append(task)
        for name, model in models.items():
            rows[name].append({"task": task, **measure(frame_terms(model, shard))})
    strip = lambda rs: [{k: v for k, v in r.items() if k != "task"} for r in rs]  # noqa: E731
    intro = (f"the first solving candidate of {len(cases)} benchmark tasks ({a.tasks_per_template} per template), "
             f"the model's contact terms at the real states every {STRIDE / 60:g} s over the first {SECONDS:g} s. "
             f"Pairs: movable objects within {TOUCH_PX:g} px, each frame; turning: non-ball movable bodies at "
             f"frames where the real angular acceleration exceeds {ALPHA_MIN:g} rad/s²; resting: movable objects "
             f"slower than {REST_PX_S:g} px/s at a frame and both neighbours, touching something.")
    columns = ["pairs", "third-law imbalance, median", "one-sided (> 0.5)", "lighter pushed less", "turning",
               "angular acceleration: right sign / predicted ÷ real, median", "resting",
               "predicted acceleration at rest, px/s², median"]
    devbench.probe_publish(
        "scripts/studies/phyre_pair_forces.py", a.section, a.results, runs, rows, lambda rs: summarize(strip(rs)),
        intro, columns, lambda s: [f"{s['pairs']}", f"{s['imbalance']:.2f}", f"{s['one_sided']:.2f}",
                                   f"{s['light_less']:.2f}", f"{s['turning']}",
                                   f"{s['right_sign']:.2f} / {s['alpha_ratio']:.2f}", f"{s['resting']}",
                                   f"{s['rest_acc_px']:.1f}"])

if __name__ == "__main__":
    main()
