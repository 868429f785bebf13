import json
import math
import subprocess
import sys

import pytest
import torch

from nff_vision.cli.main import main
from nff_vision.core.checkpoint import fingerprint, load_model, read_checkpoint, save_checkpoint
from nff_vision.core.metrics import trajectory_metrics
from nff_vision.core.registry import create_model
from nff_vision.core.data import segments
from nff_vision.core.budget import parallel_seconds_per_step
from nff_vision.core.parallel import launch
from nff_vision.core.train import TrainConfig, fit, segment_loss
from nff_vision.domains.nbody.api import ExperimentConfig, backward_plan, evaluate, gradient_plan, newton_field, train
from nff_vision.domains.nbody.data import load_npz, load_trajectories, save_npz

from .conftest import SMALL_MODEL


def test_short_training_beats_constant_velocity_on_held_out(trained, nbody_data):
    model = load_model(trained)
    within = load_trajectories(nbody_data / "within.npz").truncate(50)
    with torch.no_grad():
        pred = model.simulate(within)[0]
    nff = trajectory_metrics(pred, within.q, within.valid, within.length)["rmse"].mean()
    cv = trajectory_metrics(within.constant_velocity(), within.q, within.valid, within.length)["rmse"].mean()
    assert nff < 0.5 * cv, (float(nff), float(cv))


def test_learned_force_points_toward_the_central_mass(trained):
    res = newton_field(trained, central=5.0, test_mass=0.075, distances=torch.linspace(1.0, 3.0, 9))
    assert min(res["learned_radial"]) > 0  # attractive everywhere on the training radii
    assert all(rad > tan for rad, tan in zip(res["learned_radial"], res["learned_tangential"]))
    assert res["learned_radial"][0] > res["learned_radial"][-1]  # weaker farther out


def test_backward_planning_recovers_initial_states(trained, nbody_data):
    model = load_model(trained)
    within = load_trajectories(nbody_data / "within.npz").truncate(50)
    with torch.no_grad():
        q, qd = model.simulate(within)  # the model's own forward rollout...
    own = type(within)(q, qd, within.length, within.valid, within.dt, within.ctx)
    q0, qd0 = backward_plan(model, own, 49)  # ...walked back returns to its start
    assert torch.allclose(q0, within.q[:, 0], atol=1e-3) and torch.allclose(qd0, within.qd[:, 0], atol=1e-3)


def test_gradient_planner_moves_the_rollout_onto_the_target(trained, nbody_data):
    model = load_model(trained).requires_grad_(False)
    within = load_trajectories(nbody_data / "within.npz").select(slice(0, 6)).truncate(20)

    def final_error(q0, qd0):
        with torch.no_grad():
            q, qd = model.rollout(q0, qd0, within.ctx, within.times(20))
        return float(((q[:, -1] - within.q[:, 19]) ** 2).sum() + ((qd[:, -1] - within.qd[:, 19]) ** 2).sum())

    start = final_error(within.q[:, 19], within.qd[:, 19])  # the planner's initial guess
    q0, qd0 = gradient_plan(model, within, 19, iters=30, lr=0.05, chunk=4)
    assert q0.shape == within.q[:, 0].shape
    assert final_error(q0, qd0) < 0.5 * start


def test_resumed_training_equals_uninterrupted(nbody_data, tmp_path):
    tr = load_trajectories(nbody_data / "train.npz")
    val = load_trajectories(nbody_data / "val.npz")
    # with rotated segments (a resumed run must draw the same rotations) and a warmup longer than an epoch
    cfg = TrainConfig(epochs=4, batch_size=512, lr=1e-3, checkpoint_every=1, augment="rotate", snapshot_every=2,
                      warmup_steps=5)

    def model():
        torch.manual_seed(0)
        return create_model("nbody_nff", {**SMALL_MODEL, "hidden": 16})

    full = model()
    fit(full, tr, cfg, tmp_path / "full", val=val, progress=False)
    snaps = sorted(p.name for p in (tmp_path / "full" / "snapshots").iterdir())
    assert snaps == ["epoch_00002.pt", "epoch_00004.pt"]  # every snapshot_every epochs, loadable models
    last = load_model(tmp_path / "full" / "snapshots" / "epoch_00004.pt")
    for (k, a), b in zip(full.state_dict().items(), last.state_dict().values()):
        assert torch.equal(a, b), k
    part = model()
    fit(part, tr, cfg, tmp_path / "part", val=val, progress=False, until=2)  # "killed" after epoch 2
    assert read_checkpoint(tmp_path / "part" / "last.pt")["epoch"] == 2
    torch.manual_seed(123)  # a resumed run must not depend on the global RNG
    resumed = model()
    hist = fit(resumed, tr, cfg, tmp_path / "part", val=val, progress=False)
    assert hist["epoch"] == [1, 2, 3, 4]
    for (k, a), b in zip(full.state_dict().items(), resumed.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), k
    curves = lambda run: [r.split(",")[:4] for r in (tmp_path / run / "metrics.csv").read_text().splitlines()]
    assert curves("part") == curves("full") and len(curves("full")) == 5  # a header and one row per epoch
    assert curves("full")[0] == ["epoch", "train_loss", "val_loss", "lr"]
    assert float(curves("full")[4][2]) == pytest.approx(hist["val_loss"][-1][1], rel=1e-5)
    # stopped in the middle of epoch 3 (as max_minutes does), then resumed: the same weights again
    steps = math.ceil(len(segments(tr, cfg.segment)) / cfg.batch_size)
    assert steps > 1
    mid = model()
    hist = fit(mid, tr, cfg, tmp_path / "mid", val=val, progress=False, until_step=2 * steps + 1)
    assert hist["resume_at"] == [2, 1] and hist["epoch"] == [1, 2]
    assert read_checkpoint(tmp_path / "mid" / "last.pt")["step"] == 1
    resumed = model()
    hist = fit(resumed, tr, cfg, tmp_path / "mid", val=val, progress=False)
    assert hist["epoch"] == [1, 2, 3, 4] and "resume_at" not in hist
    for (k, a), b in zip(full.state_dict().items(), resumed.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), k
    with pytest.raises(ValueError, match="another training config"):
        fit(model(), tr, TrainConfig(epochs=8, batch_size=512), tmp_path / "part", progress=False)


def test_a_run_does_not_resume_on_data_with_another_digest(nbody_data, tmp_path):
    tr = load_trajectories(nbody_data / "train.npz").select(slice(0, 8))
    cfg = TrainConfig(epochs=2, batch_size=512, checkpoint_every=1)

    def model():
        torch.manual_seed(0)
        return create_model("nbody_nff", {**SMALL_MODEL, "hidden": 16})

    fit(model(), tr, cfg, tmp_path / "run", progress=False, until=1, meta={"data_digest": "aaa"})
    with pytest.raises(ValueError, match="digest aaa, this data's is bbb"):
        fit(model(), tr, cfg, tmp_path / "run", progress=False, meta={"data_digest": "bbb"})
    hist = fit(model(), tr, cfg, tmp_path / "run", progress=False, meta={"data_digest": "aaa"})
    assert hist["epoch"] == [1, 2]  # the same data resumes
    assert read_checkpoint(tmp_path / "run" / "last.pt")["meta"]["data_digest"] == "aaa"


def test_training_can_start_from_another_checkpoints_weights(nbody_data, tmp_path):
    tr = load_trajectories(nbody_data / "train.npz").select(slice(0, 8))

    def model(hidden=16, seed=0):
        torch.manual_seed(seed)
        return create_model("nbody_nff", {**SMALL_MODEL, "hidden": hidden})

    src = model(seed=1)
    save_checkpoint(tmp_path / "src.pt", src)
    tuned = model(seed=2)
    # lr 0: the run changes nothing, so the weights it ends with are the ones it started from
    fit(tuned, tr, TrainConfig(epochs=1, batch_size=512, lr=0.0, lr_min=0.0, init=str(tmp_path / "src.pt")),
        tmp_path / "tuned", progress=False)
    for (k, a), b in zip(src.state_dict().items(), tuned.state_dict().values()):
        assert torch.equal(a, b), k
    tuned_ck = read_checkpoint(tmp_path / "tuned" / "last.pt")
    assert tuned_ck["train_config"]["init"] == str(tmp_path / "src.pt")
    assert tuned_ck["meta"]["init_sha256"] == fingerprint(tmp_path / "src.pt")  # which weights, not only where
    with pytest.raises(ValueError, match=r"train.init=.*src.pt.*do not fit this model"):
        fit(model(hidden=8), tr, TrainConfig(epochs=1, batch_size=512, init=str(tmp_path / "src.pt")),
            tmp_path / "other", progress=False)


def test_an_experiments_test_time_integrator_reaches_its_checkpoint(nbody_data, tmp_path):
    from nff_vision.core.integrate import IntegratorConfig
    from nff_vision.domains.nbody.api import load_experiment

    cfg = tmp_path / "exp.json"
    cfg.write_text(json.dumps({"model": "nbody_nff", "model_config": SMALL_MODEL, "test_integrator": "adaptive:1e-6",
                               "train": {"epochs": 1, "batch_size": 512}}))
    ck = train(nbody_data, tmp_path / "run", load_experiment(cfg), progress=False)
    assert load_model(ck).integrator == IntegratorConfig("adaptive", tol=1e-6)
    assert read_checkpoint(ck)["model_config"]["integrator"]["step_size"] == 0.1  # trained as configured
    cfg.write_text(json.dumps({"model": "nbody_nff", "test_integrator": "adaptive:fine"}))
    with pytest.raises(ValueError, match="'adaptive:fine'"):
        load_experiment(cfg)


def test_cli_evaluate_writes_json(trained, nbody_data, tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["nbody", "evaluate", "--ckpt", str(trained), "--data", str(nbody_data), "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert set(res) == {"within_T", "within_3T", "cross_3T"}
    for k in ("rmse", "rmse_sem", "fpe", "pce", "r"):
        assert k in res["within_T"]
    assert "rmse" in capsys.readouterr().out
    assert res["within_T"]["rmse"] == evaluate(trained, nbody_data)["within_T"]["rmse"]


def test_cli_evaluates_at_a_test_time_integrator_given_or_kept_in_the_checkpoint(trained, nbody_data, tmp_path):
    fine, kept = tmp_path / "fine.json", tmp_path / "kept.json"
    args = ["nbody", "evaluate", "--data", str(nbody_data), "--n", "4"]
    assert main([*args, "--ckpt", str(trained), "--integrator", "verlet:0.02", "--json", str(fine)]) == 0
    assert json.loads(fine.read_text())["within_T"]["n"] == 4
    ck = tmp_path / "fine.pt"
    assert main(["checkpoint", "integrator", "--ckpt", str(trained), "--integrator", "verlet:0.02", "--out", str(ck)]) == 0
    assert main([*args, "--ckpt", str(ck), "--json", str(kept)]) == 0
    with_flag, from_file = json.loads(fine.read_text()), json.loads(kept.read_text())
    for s in ("within_T", "cross_3T"):  # the same rollouts as with the flag
        assert from_file[s]["rmse"] == with_flag[s]["rmse"] and round(from_file[s]["nfe_per_frame"]) == 5
    assert main([*args, "--ckpt", str(trained), "--json", str(kept)]) == 0  # the source file was left as trained
    assert json.loads(kept.read_text())["within_T"]["rmse"] != json.loads(fine.read_text())["within_T"]["rmse"]


def test_cli_reports_bad_input_clearly(tmp_path, capsys):
    bad = tmp_path / "data"
    bad.mkdir()
    (bad / "train.npz").write_bytes(b"garbage")
    assert main(["nbody", "train", "--data", str(bad), "--out", str(tmp_path / "r"), "--set", "train.epochs=1"]) == 2
    assert "train.npz" in capsys.readouterr().err
    assert main(["nbody", "train", "--data", str(bad), "--set", "train.epoch=1"]) == 2
    assert "epoch" in capsys.readouterr().err


def test_cli_plan_field_and_rollout_write_their_outputs(trained, nbody_data, tmp_path):
    plan_json = tmp_path / "plan.json"
    assert main(["nbody", "plan", "--ckpt", str(trained), "--data", str(nbody_data), "--n", "5",
                 "--json", str(plan_json)]) == 0
    plan = json.loads(plan_json.read_text())
    assert plan["within"]["n"] == 5 and plan["within"]["mse"] >= 0 and plan["cross"]["method"] == "backward"
    for split in ("within", "cross"):  # padding slots only ever enlarge the official script's denominator
        assert 0 <= plan[split]["mse_padded"] <= plan[split]["mse"] + 1e-12
    # a finer test-time step for the backward integration: a different, still finite, recovery
    assert main(["nbody", "plan", "--ckpt", str(trained), "--data", str(nbody_data), "--n", "5",
                 "--integrator", "verlet:0.02", "--json", str(plan_json)]) == 0
    fine = json.loads(plan_json.read_text())
    assert fine["within"]["mse"] != plan["within"]["mse"] and math.isfinite(fine["within"]["mse"])
    with pytest.raises(SystemExit, match="form METHOD"):
        main(["nbody", "plan", "--ckpt", str(trained), "--data", str(nbody_data), "--integrator", "verlet:fast"])
    png = tmp_path / "field.png"
    assert main(["nbody", "field", "--ckpt", str(trained), "--out", str(png)]) == 0
    field = json.loads((tmp_path / "field.json").read_text())
    assert len(field["distance"]) == len(field["relative_error"]) > 10
    roll = tmp_path / "roll.png"
    assert main(["nbody", "rollout", "--ckpt", str(trained), "--data", str(nbody_data), "--out", str(roll)]) == 0
    for p in (png, roll):
        assert p.read_bytes()[:4] == b"\x89PNG"


def _three_body_only(src, dst):
    """The split's 3-body trajectories: every segment has the same number of valid entries, so the mean of
    two ranks' batch means is the full batch's mean and data-parallel gradients equal one process's."""
    a = load_npz(src)
    keep = a["n_bodies"] == 3
    save_npz(dst, {k: (v if v.ndim == 0 else v[keep]) for k, v in a.items()})


def test_two_process_training_equals_one_process(nbody_data, tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for split in ("train", "val"):
        _three_body_only(nbody_data / f"{split}.npz", data / f"{split}.npz")
    exp = ExperimentConfig(model_config={**SMALL_MODEL, "hidden": 16},
                           train=TrainConfig(epochs=2, batch_size=64, lr=1e-3, checkpoint_every=1))
    launch(1, train, data, tmp_path / "one", exp, False)
    launch(2, train, data, tmp_path / "two", exp, False)
    one, two = read_checkpoint(tmp_path / "one" / "model.pt"), read_checkpoint(tmp_path / "two" / "model.pt")
    for k, a in one["state_dict"].items():
        assert torch.allclose(a, two["state_dict"][k], atol=1e-5), k
    assert one["history"]["epoch"] == two["history"]["epoch"] == [1, 2]
    assert math.isclose(one["history"]["loss"][-1], two["history"]["loss"][-1], rel_tol=1e-4)
    # the same two processes started by torch's own launcher (env:// rendezvous) through `python -m nff_vision`
    sets = [f"model.{k}={v}" for k, v in {"hidden": 16, "layers": 3, "integrator.method": "verlet",
                                           "integrator.step_size": 0.1}.items()]
    sets += ["train.epochs=2", "train.batch_size=64", "train.lr=1e-3", "train.checkpoint_every=1"]
    done = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
                           "-m", "nff_vision", "nbody", "train", "--data", str(data), "--out", str(tmp_path / "run"),
                           "--set", *sets], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.count("wrote ") == 1  # rank 0 alone writes and says so
    launched = read_checkpoint(tmp_path / "run" / "model.pt")
    for k, a in two["state_dict"].items():
        assert torch.allclose(a, launched["state_dict"][k], atol=1e-6), k
    # the budget / bench timer runs a step the way fit does in a group
    tr = load_trajectories(data / "train.npz")
    sec = parallel_seconds_per_step(2, create_model("nbody_nff", exp.model_config), tr, exp.train, steps=1)
    assert 0 < sec < math.inf
    with pytest.raises(ValueError, match="--procs must be >= 1"):
        launch(0, train, data, tmp_path / "zero", exp, False)


def test_weight_average_resumes_exactly_and_is_what_training_returns(nbody_data, tmp_path):
    tr = load_trajectories(nbody_data / "train.npz")
    cfg = TrainConfig(epochs=3, batch_size=512, lr=1e-3, checkpoint_every=1, ema=0.9, snapshot_every=3)

    def model():
        torch.manual_seed(0)
        return create_model("nbody_nff", {**SMALL_MODEL, "hidden": 16})

    full = model()
    fit(full, tr, cfg, tmp_path / "full", progress=False)
    raw = read_checkpoint(tmp_path / "full" / "last.pt")
    key = next(k for k, v in raw["state_dict"].items() if v.is_floating_point())
    assert not torch.equal(raw["state_dict"][key], full.state_dict()[key])  # trained weights ≠ their average
    assert torch.equal(raw["ema_state_dict"][key], full.state_dict()[key])  # the model returned is the average
    snap = read_checkpoint(tmp_path / "full" / "snapshots" / "epoch_00003.pt")["state_dict"]
    assert torch.equal(snap[key], full.state_dict()[key])
    part = model()
    fit(part, tr, cfg, tmp_path / "part", progress=False, until=1)
    resumed = model()
    fit(resumed, tr, cfg, tmp_path / "part", progress=False)
    for (k, a), b in zip(full.state_dict().items(), resumed.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), k
    with pytest.raises(ValueError, match="train.ema"):
        TrainConfig(ema=1.0)


def test_rollback_returns_a_diverged_run_to_its_best_epoch_at_half_the_rate_and_resumes(nbody_data, tmp_path):
    tr = load_trajectories(nbody_data / "train.npz")
    val = load_trajectories(nbody_data / "val.npz")
    steps = math.ceil(len(segments(tr, 5)) / 512)

    def sabotaged(model, batch, cfg):  # the weights blow up at the last step of epoch 3, as a diverging run's do
        if torch.is_grad_enabled():
            sabotaged.calls += 1
            if sabotaged.calls == 3 * steps:
                with torch.no_grad():
                    for p in model.parameters():
                        p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(1)))
        return segment_loss(model, batch, cfg)

    def run(out, rollback, **kw):
        sabotaged.calls = 0
        torch.manual_seed(0)
        model = create_model("nbody_nff", {**SMALL_MODEL, "hidden": 16})
        cfg = TrainConfig(epochs=5, batch_size=512, lr=1e-3, checkpoint_every=1, rollback=rollback, snapshot_every=1)
        return model, fit(model, tr, cfg, out and tmp_path / out, val=val, progress=False, loss_fn=sabotaged, **kw)

    _, plain = run("plain", 0.0)
    val_plain = dict(plain["val_loss"])
    assert val_plain[3] > 3 * min(val_plain[1], val_plain[2])  # the sabotage is a divergence the guard must see
    guarded, hist = run("guarded", 3.0)
    val_guarded = dict(hist["val_loss"])
    assert [r[0] for r in hist["rollbacks"]] == [3] and "rollbacks" not in plain
    assert val_guarded[3] == pytest.approx(val_plain[3])  # the same run up to the trigger
    snapshot = lambda e: read_checkpoint(tmp_path / "guarded" / "snapshots" / f"epoch_{e:05d}.pt")["state_dict"]
    best = snapshot(min((1, 2), key=val_guarded.get))
    for k, v in snapshot(3).items():  # after epoch 3 the weights are the best epoch's again
        assert torch.equal(best[k], v), k
    assert val_guarded[5] < 0.5 * val_plain[5]
    last = read_checkpoint(tmp_path / "guarded" / "last.pt")
    assert last["lr_scale"] == 0.5
    rows = [r.split(",") for r in (tmp_path / "guarded" / "metrics.csv").read_text().splitlines()[1:]]
    assert [r[-1] for r in rows] == ["0", "0", "1", "0", "0"]  # the curves say which epoch was rolled back
    cosine = TrainConfig().lr_min + (1e-3 - TrainConfig().lr_min) * (1 + math.cos(math.pi)) / 2
    assert last["optimizer"]["param_groups"][0]["lr"] == pytest.approx(0.5 * cosine)
    # killed after the rollback, then resumed: the same weights as the uninterrupted guarded run
    run("resumed", 3.0, until=4)
    resumed, _ = run("resumed", 3.0)
    for (k, a), b in zip(guarded.state_dict().items(), resumed.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), k
    # the same run writing nothing (a fine-tune in memory, core.train.fine_tune): the same rollback and weights
    written = sorted(tmp_path.rglob("*"))
    in_memory, hist_memory = run(None, 3.0)
    assert sorted(tmp_path.rglob("*")) == written
    assert hist_memory["rollbacks"] == hist["rollbacks"] and hist_memory["val_loss"] == hist["val_loss"]
    for (k, a), b in zip(guarded.state_dict().items(), in_memory.state_dict().values()):
        assert torch.equal(a, b), k
    with pytest.raises(ValueError, match="train.rollback"):
        TrainConfig(rollback=0.5)
