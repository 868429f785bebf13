"""Learning on real I-PHYRE plays: a short training beats the constant-velocity baseline on held-out plays
of the same game, refinement on an observed failure lowers the error on it, and the planner's loop runs."""
import dataclasses
import json

import numpy as np
import pytest
import torch

from nff_vision.config import from_dict
from nff_vision.core.registry import create_model
from nff_vision.domains.iphyre import plan as P
from nff_vision.domains.iphyre.api import ExperimentConfig, evaluate, rollout, train
from nff_vision.domains.iphyre.data import stack, to_trajectories
from nff_vision.domains.iphyre.simulate import play
from nff_vision.core.train import TrainConfig

from .plays import support_splits

SMALL = {"hidden": 64, "integrator": {"method": "euler", "step_size": 0.02, "tol": 1e-5}}


@pytest.fixture(scope="module")
def support_data(tmp_path_factory):
    """Real plays of ``support``: 12 to train on, 4 held out (both blocks removed at random times)."""
    return support_splits(tmp_path_factory.mktemp("iphyre_support"), seed=3, n_train=12, n_within=4)


@pytest.fixture(scope="module")
def trained(support_data, tmp_path_factory):
    exp = ExperimentConfig(model_config=SMALL, train=TrainConfig(
        epochs=120, segment=6, segment_stride=5, batch_size=64, lr=3e-3, lr_min=1e-4, weight_decay=0.0,
        autocast_bf16=False, grad_clip=1.0, checkpoint_every=120, seed=0))
    return train(support_data, tmp_path_factory.mktemp("iphyre_run"), exp, progress=False)


def test_short_training_beats_constant_velocity_on_held_out_plays(trained, support_data):
    res = evaluate(trained, support_data, splits=("within",))
    assert res["within"]["rmse"] < 0.5 * res["within_static"]["rmse"], res
    assert res["within"]["fpe"] < res["within_static"]["fpe"]
    games = res["within"]["per_game"]  # where the mean comes from: per game, shares summing to one
    assert sum(g["n"] for g in games.values()) == res["within"]["n"] == len(res["within"]["rmse_per_play"])
    assert sum(g["share"] for g in games.values()) == pytest.approx(1.0)
    assert sum(g["rmse"] * g["n"] for g in games.values()) == pytest.approx(res["within"]["rmse"] * res["within"]["n"], rel=1e-6)


def test_refining_on_an_observed_failure_lowers_its_error(trained):
    from nff_vision.core.checkpoint import load_model

    from nff_vision.core.data import segments
    from nff_vision.core.train import evaluate_loss
    from nff_vision.domains.iphyre.api import dynamic_loss

    # Refinement lowers what it optimises: the model's error along the observed play (6-frame rollouts from
    # every 5th true frame). A 15 s open-loop rollout of this play can move either way (see PlanConfig).
    model = load_model(trained)
    ep = play("hinder", [0.0, 0.0, 2.0])  # another game: the model has never seen it
    traj = to_trajectories(stack([ep]))
    segs, tc = segments(traj, 6, 5), TrainConfig(segment=6, batch_size=150)
    before = evaluate_loss(model, segs, tc, dynamic_loss)
    tuned = P.refine(model, [ep], P.PlanConfig(refine_epochs=40, refine_lr=1e-3), seed=0)
    after = evaluate_loss(tuned, segs, tc, dynamic_loss)
    assert after < before, (before, after)
    assert torch.isfinite(rollout(tuned, traj)).all()  # and the whole play still rolls out


def test_refinement_runs_in_bf16_only_when_asked(trained, monkeypatch):
    import warnings

    from nff_vision.core import train as T
    from nff_vision.core.checkpoint import load_model

    monkeypatch.setattr(T, "native_bf16_cpu", lambda: False)  # the warning tells which precision ran
    model, ep = load_model(trained), play("hinder", [0.0, 0.0, 2.0])
    with pytest.warns(RuntimeWarning, match="bf16"):
        P.refine(model, [ep], P.PlanConfig(refine_epochs=1), seed=0)  # the recorded runs' default
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        P.refine(model, [ep], P.PlanConfig(refine_epochs=1, refine_bf16=False), seed=0)
    old = {k: v for k, v in dataclasses.asdict(P.PlanConfig()).items() if k != "refine_bf16"}
    assert from_dict(P.PlanConfig, old) == P.PlanConfig()  # records from before the field resume unchanged


def test_plan_records_resume_and_refuse_another_config(trained, tmp_path):
    cfg = P.PlanConfig(candidates=16, rounds=2, trials=2, games="support", refine_epochs=2)
    res = P.run(trained, tmp_path, cfg, progress=False)
    rec = json.loads((tmp_path / "support.json").read_text())
    assert np.array(rec["success_refined"]).shape == (2, 2)
    assert res["games"] == 1 and 0.0 <= res["refined"]["round2"] <= 1.0
    # every executed sequence was judged by the real simulator
    for a, ok in zip(rec["actions"]["fixed"], np.array(rec["success_fixed"]).reshape(-1)):
        assert play("support", a).success == ok
    stamp = (tmp_path / "support.json").stat().st_mtime_ns
    assert P.run(trained, tmp_path, cfg, progress=False) == res  # resumed: nothing replanned
    assert (tmp_path / "support.json").stat().st_mtime_ns == stamp
    with pytest.raises(ValueError, match=r"another config \(candidates: 16 -> 8; refine_epochs: 2 -> 30\)"):
        P.run(trained, tmp_path, P.PlanConfig(candidates=8, rounds=2, trials=2, games="support"), progress=False)


def test_more_trials_extend_a_record_as_one_longer_run_would(trained, tmp_path):
    one = P.PlanConfig(candidates=16, rounds=2, trials=1, games="support", refine_epochs=2)
    P.run(trained, tmp_path / "extended", one, progress=False)
    first = json.loads((tmp_path / "extended" / "support.json").read_text())
    three = dataclasses.replace(one, trials=3)
    P.run(trained, tmp_path / "extended", three, progress=False)
    P.run(trained, tmp_path / "whole", three, progress=False)
    ext, whole = (json.loads((tmp_path / d / "support.json").read_text()) for d in ("extended", "whole"))
    assert ext == whole  # trials 2 and 3 planned later are those of a 3-trial run
    assert np.array(ext["success_refined"]).shape == (3, 2) and ext["success_fixed"][:1] == first["success_fixed"]
    with pytest.raises(ValueError, match=r"trials: 3 -> 1\) \(a record is only extended"):  # fewer than recorded
        P.run(trained, tmp_path / "extended", one, progress=False)
    # a directory caught mid-extension: the summary says which game holds how many trials
    (tmp_path / "extended" / "hinder.json").write_text(json.dumps({**first, "game": "hinder"}))
    mixed = P.summary(tmp_path / "extended", dataclasses.replace(three, games="support,hinder"))
    assert mixed["trials"] == [1, 3] and mixed["trials_by_game"] == {"support": 3, "hinder": 1}
    assert P.summary(tmp_path / "whole", three)["trials"] == 3 and "trials_by_game" not in P.summary(tmp_path / "whole", three)


def test_a_record_is_only_extended_with_the_checkpoint_that_planned_it(trained, tmp_path):
    from nff_vision.core.checkpoint import fingerprint

    one = P.PlanConfig(candidates=16, rounds=2, trials=1, games="support", refine_epochs=2)
    P.run(trained, tmp_path, one, progress=False)
    rec = json.loads((tmp_path / "support.json").read_text())
    assert rec["ckpt_sha256"] == fingerprint(trained) == P.summary(tmp_path, one)["ckpt_sha256"]
    other = tmp_path / "other.pt"
    ck = torch.load(trained, weights_only=False)
    next(iter(ck["state_dict"].values())).add_(1e-3)  # another model of the same shape
    torch.save(ck, other)
    two = dataclasses.replace(one, trials=2)
    with pytest.raises(ValueError, match=r"support.json was planned with another checkpoint"):
        P.run(other, tmp_path, two, progress=False)
    del rec["ckpt_sha256"]  # a record from before records named their checkpoint
    (tmp_path / "support.json").write_text(json.dumps(rec))
    with pytest.raises(ValueError, match=r"support.json does not name the checkpoint"):
        P.run(trained, tmp_path, two, progress=False)
    assert len(json.loads((tmp_path / "support.json").read_text())["success_refined"]) == 1  # nothing was added


def test_scoring_ranks_by_predicted_ball_depth():
    torch.manual_seed(0)
    m = create_model("iphyre_nff", SMALL)
    scene = P.initial_scene("support")
    acts = np.array([[0.0, 0.0], [0.1, 0.1]])  # nothing removed vs both blocks removed at once
    s = P.score(m, scene, "support", acts, chunk=10)
    assert s.shape == (2,) and s[1] > 1.0  # with no support the ball falls out of the canvas


def test_snapshot_selection_chooses_the_trained_epoch_and_caches_its_numbers(trained, support_data, tmp_path):
    import shutil

    from nff_vision.core.checkpoint import save_checkpoint
    from nff_vision.domains.iphyre.snapshots import choose

    snaps = tmp_path / "run" / "snapshots"
    snaps.mkdir(parents=True)
    torch.manual_seed(1)
    save_checkpoint(snaps / "epoch_00001.pt", create_model("iphyre_nff", SMALL))  # untrained weights
    shutil.copyfile(trained, snaps / "epoch_00002.pt")
    best, table = choose(tmp_path / "run", support_data, ["within"], "within")
    assert best.name == "epoch_00002.pt"
    assert "| 2 **chosen** |" in table and "| 1 |" in table
    assert json.loads((snaps / "epoch_00001.eval.json").read_text())["within"]["rmse"] > \
        json.loads((snaps / "epoch_00002.eval.json").read_text())["within"]["rmse"]
    with pytest.raises(ValueError, match="--select val must be one of --splits"):
        choose(tmp_path / "run", support_data, ["within"], "val")
    with pytest.raises(FileNotFoundError, match="has no epoch_"):
        choose(tmp_path, support_data, ["within"], "within")
