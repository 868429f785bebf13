"""``nff nbody <verb>``: a thin layer over ``nff_vision.domains.nbody``."""
from __future__ import annotations

import argparse
from pathlib import Path

from .bench import add_domain_verb as add_bench_verb
from .common import (add_device_option, add_generate_parser, add_integrator_option, add_train_parser, device_option,
                     integrator_option, report, run_train, shipped)


NAME, HELP = "nbody", "N-body gravitational systems (REBOUND)"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(NAME, help=HELP)
    v = p.add_subparsers(dest="verb", required=True)

    g = add_generate_parser(v, "simulate the train/val/within/cross splits with REBOUND", "data/nbody", "simulate",
                            _generate)
    g.add_argument("--scale", type=float, default=1.0, help="multiply every case's count (1.0 = paper)")
    g.add_argument("--workers", type=int, default=2, help="simulation processes (default 2)")

    im = v.add_parser("import", help="convert a plain .npz of positions into the N-body trajectory format")
    im.add_argument("--npz", required=True,
                    help="plain file: pos [T, N, D] or [S, T, N, D] (D = 2 or 3) and dt; optional vel, mass, "
                         "n_bodies, length, case (data/README.md)")
    im.add_argument("--out", required=True, help="the trajectory file to write (.npz)")
    im.set_defaults(func=_import)

    add_train_parser(v, "train a registered N-body model", "data/nbody", "runs/nbody", "models/nbody/config.json",
                     "train.epochs=10 model.hidden=64", _train,
                     data_help="dataset directory (train.npz, val.npz), or one trajectory file (no validation)")

    e = v.add_parser("evaluate", help="Table 1 metrics: within [0,T], within [0,3T], cross")
    e.add_argument("--ckpt", default=shipped("models/nbody/nff.pt"), help="the model checkpoint (default models/nbody/nff.pt)")
    e.add_argument("--data", default="data/nbody",
                   help="dataset directory with within.npz and cross.npz (default data/nbody)")
    e.add_argument("--horizon", type=int, default=50,
                   help="T in frames: within [0,T] and [0,3T] (default 50, the paper's)")
    add_integrator_option(e, "the rollouts")
    add_device_option(e)
    e.add_argument("--n", type=int, default=None, help="first n trajectories of each split (default: all)")
    e.add_argument("--json", default=None, help="also write the results here")
    e.set_defaults(func=_evaluate)

    pl = v.add_parser("plan", help="recover the initial state from the state after 50 steps (Table 3)")
    pl.add_argument("--ckpt", default=shipped("models/nbody/nff.pt"), help="the model checkpoint (default models/nbody/nff.pt)")
    pl.add_argument("--data", default="data/nbody",
                    help="dataset directory with within.npz and cross.npz (default data/nbody)")
    pl.add_argument("--method", choices=["backward", "gradient"], default="backward",
                    help="integrate the field backward in time (default), or fit the initial state by gradient descent")
    pl.add_argument("--target-frame", type=int, default=50, help="frame of the target state (50 = after 50 steps)")
    add_integrator_option(pl, "the backward integration and the gradient planner's rollouts")
    add_device_option(pl, "planning")
    pl.add_argument("--n", type=int, default=200, help="scenarios per split (default 200)")
    pl.add_argument("--iters", type=int, default=100, help="gradient planner: optimisation steps (default 100)")
    pl.add_argument("--lr", type=float, default=0.1, help="gradient planner: learning rate (default 0.1)")
    pl.add_argument("--json", default=None, help="also write the results here")
    pl.set_defaults(func=_plan)

    r = v.add_parser("rollout", help="picture: true vs predicted orbits of one trajectory per system type")
    r.add_argument("--ckpt", default=shipped("models/nbody/nff.pt"), help="the model checkpoint (default models/nbody/nff.pt)")
    r.add_argument("--data", default="data/nbody", help="dataset directory, or one trajectory file (default data/nbody)")
    r.add_argument("--split", default="within", help="which split file of a directory to draw from (default within)")
    r.add_argument("--frames", type=int, default=None, help="default: every frame of the split")
    r.add_argument("--out", default="out/nbody_rollouts.png", help="picture to write (default out/nbody_rollouts.png)")
    add_device_option(r)
    r.set_defaults(func=_rollout)

    f = v.add_parser("field", help="learned force around a central mass vs Newton's 1/r^2")
    f.add_argument("--ckpt", default=shipped("models/nbody/nff.pt"), help="the model checkpoint (default models/nbody/nff.pt)")
    f.add_argument("--out", default="out/nbody_field.png", help="picture to write (default out/nbody_field.png)")
    f.add_argument("--json", default=None, help="where to write the field (default: --out with .json)")
    f.add_argument("--central", type=float, default=5.0, help="mass of the central body (default 5.0)")
    f.add_argument("--test-mass", type=float, default=0.075, help="mass of the test body (default 0.075)")
    f.set_defaults(func=_field)
    add_bench_verb(v, "nbody")


def _generate(a: argparse.Namespace) -> None:
    from ..domains.nbody.generate import generate

    for split, path in generate(a.out, a.splits.split(","), workers=a.workers, scale=a.scale, overwrite=a.overwrite).items():
        print(f"{split}: {path}")


def _import(a: argparse.Namespace) -> None:
    from ..domains.nbody.data import import_plain, save_npz
    from ..io import read_npz

    plain = read_npz(a.npz)
    arrays = import_plain(plain, a.npz)
    save_npz(a.out, arrays)
    S, T, N, _ = arrays["pos"].shape
    print(f"wrote {a.out}: {S} trajectories, {T} frames {float(arrays['dt']):g} s apart, up to {N} bodies"
          f"{'' if 'vel' in plain else ' (velocities by central differences)'}")


def _train(a: argparse.Namespace) -> None:
    from ..domains.nbody.api import load_experiment, train

    run_train(a, train, a.data, a.out, load_experiment(a.config, a.set), device=a.device)


def _evaluate(a: argparse.Namespace) -> None:
    from ..domains.nbody.api import evaluate

    report(evaluate(a.ckpt, a.data, a.horizon, device_option(a), integrator=integrator_option(a), n=a.n), a.json,
           ("rmse", "fpe", "pce", "r"))


def _plan(a: argparse.Namespace) -> None:
    from ..domains.nbody.api import plan

    report(plan(a.ckpt, a.data, a.target_frame, a.n, a.method, a.iters, a.lr, device_option(a),
                integrator=integrator_option(a)), a.json,
           ("mse", "wall_s"))


def _rollout(a: argparse.Namespace) -> None:
    import numpy as np
    import torch

    from ..core.checkpoint import load_model
    from ..domains.nbody.data import load_trajectories
    from ..domains.nbody.plots import plot_rollouts

    path = Path(a.data) if Path(a.data).is_file() else Path(a.data) / f"{a.split}.npz"
    traj = load_trajectories(path)
    cases = np.load(path)["case"]
    first = [int(np.flatnonzero(cases == c)[0]) for c in dict.fromkeys(cases.tolist())]  # one per case, in order
    traj = traj.select(torch.tensor(first))
    if a.frames:
        traj = traj.truncate(a.frames)
    dev = device_option(a)
    with torch.no_grad():
        pred = load_model(a.ckpt, dev, domain="nbody").simulate(traj.to(dev))[0].cpu()
    plot_rollouts(traj.q, pred, traj.valid, a.out,
                  title=f"{path.stem}, {traj.n_frames} frames: truth (solid) vs NFF (dashed); {', '.join(dict.fromkeys(cases.tolist()))}")
    print(f"wrote {a.out}")


def _field(a: argparse.Namespace) -> None:
    from ..domains.nbody.api import newton_field
    from ..domains.nbody.plots import plot_field
    from ..io import write_json

    res = newton_field(a.ckpt, a.central, a.test_mass)
    plot_field(res, a.out)
    json_path = a.json or str(a.out).rsplit(".", 1)[0] + ".json"
    write_json(json_path, res)
    inside = [e for d, e in zip(res["distance"], res["relative_error"]) if 1.0 <= d <= 3.0]
    print(f"median relative error of the learned force for r in [1, 3]: {sorted(inside)[len(inside) // 2]:.3f}")
    print(f"wrote {a.out} and {json_path}")
