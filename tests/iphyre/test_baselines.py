"""The Interaction Network and SlotFormer on real I-PHYRE plays: actions reach them through elimination times
only, they learn through the one trainer, and the comparison trains on a budget, plans with the NFF's
protocol and renders."""
import json

import numpy as np
import pytest
import torch

from nff_vision.core.registry import create_model
from nff_vision.core.train import TrainConfig
from nff_vision.domains.iphyre import compare
from nff_vision.domains.iphyre import plan as P
from nff_vision.domains.iphyre.api import ExperimentConfig, evaluate, train
from nff_vision.domains.iphyre.data import load_trajectories

from .plays import support_splits

SMALL = {"hidden": 32, "layers": 2}
NAMES = tuple(compare.BASELINES)


def baseline(name):
    torch.manual_seed(0)
    model_name, cfg, _ = compare.BASELINES[name]
    return create_model(model_name, {**cfg, **SMALL, **({"d_model": 32} if name == "slotformer" else {})})


@pytest.fixture(scope="module")
def support_data(tmp_path_factory):
    """Real plays of ``support``: 8 to train on, 4 held out (both blocks removed at random times)."""
    return support_splits(tmp_path_factory.mktemp("iphyre_support_baselines"), seed=5, n_train=8, n_within=4)


@pytest.mark.parametrize("name", NAMES)
def test_an_eliminated_block_stops_acting_from_its_time(name, support_data):
    model = baseline(name).eval()
    traj = load_trajectories(support_data / "train.npz").select(slice(0, 1))
    eli = torch.nonzero(torch.isfinite(traj.ctx["elim_time"][0]))[:, 0]
    kept = dict(traj.ctx, elim_time=traj.ctx["elim_time"].clone())
    kept["elim_time"][0, eli] = float("inf")  # the same play with no action
    removed = dict(traj.ctx, elim_time=traj.ctx["elim_time"].clone())
    removed["elim_time"][0, eli] = float("inf")
    removed["elim_time"][0, eli[0]] = 1.05  # one block removed between frames 10 and 11
    times = traj.times(20)
    with torch.no_grad():
        a = model.rollout(traj.q[:, 0], traj.qd[:, 0], kept, times)[0]
        b = model.rollout(traj.q[:, 0], traj.qd[:, 0], removed, times)[0]
    dyn = traj.ctx["dynamic"][0] > 0
    assert torch.equal(a[:, :12], b[:, :12])  # the states stepped at t <= 1.0 saw the block
    assert not torch.allclose(a[:, 12:, dyn], b[:, 12:, dyn])  # the step from t = 1.1 did not
    assert torch.equal(a[:, :, ~dyn], traj.q[:, :1, ~dyn].expand_as(a[:, :, ~dyn]))  # static objects never move


@pytest.mark.parametrize("name", NAMES)
def test_baseline_learns_iphyre_through_the_one_trainer(name, support_data, tmp_path):
    model_name, cfg, _ = compare.BASELINES[name]
    exp = ExperimentConfig(model=model_name, model_config={**cfg, **SMALL}, train=TrainConfig(
        epochs=40, segment=6, segment_stride=5, batch_size=64, lr=3e-3, lr_min=1e-4, weight_decay=0.0,
        autocast_bf16=False, grad_clip=1.0, checkpoint_every=40, seed=0))
    ckpt = train(support_data, tmp_path, exp, progress=False)
    hist = torch.load(ckpt, weights_only=False)["history"]
    assert hist["loss"][-1] < 0.5 * hist["loss"][0], hist["loss"]
    res = evaluate(ckpt, support_data, splits=("within",))
    assert res["within"]["n"] == 4 and np.isfinite(res["within"]["rmse"])


def test_comparison_trains_on_a_budget_plans_like_the_nff_and_renders(support_data, tmp_path):
    nff = train(support_data, tmp_path / "nff", ExperimentConfig(
        model_config={"hidden": 32, "integrator": {"method": "euler", "step_size": 0.05, "tol": 1e-5}},
        train=TrainConfig(epochs=2, segment=6, segment_stride=5, batch_size=64, checkpoint_every=2)), progress=False)
    protocol = P.PlanConfig(candidates=8, rounds=2, trials=1, games="support", refine_epochs=2, step_size=0.05)
    P.run(nff, tmp_path / "nff_plan", protocol, progress=False)
    base = ExperimentConfig(train=TrainConfig(epochs=1, segment=6, segment_stride=5, batch_size=64, seed=0))
    runs, res = tmp_path / "runs", tmp_path / "res"
    a = compare.run_baseline("interaction_network", support_data, runs, res, base, minutes=0.02, progress=False)
    assert 1 <= a["epochs_run"] == a["train_config"]["epochs"] <= compare.PAPER_EPOCHS
    assert compare.run_baseline("interaction_network", support_data, runs, res, base, 0.02) == json.loads(json.dumps(a))
    with pytest.raises(ValueError, match="0.02-minute budget, not 0.5"):
        compare.run_baseline("interaction_network", support_data, runs, res, base, 0.5)
    s = compare.plan_baseline("interaction_network", runs, tmp_path / "nff_plan", progress=False)
    rec = json.loads((runs / "interaction_network" / "plan" / "support.json").read_text())
    nff_rec = json.loads((tmp_path / "nff_plan" / "support.json").read_text())
    assert rec["config"] == {**nff_rec["config"], "step_size": 0.0}  # the NFF's protocol, its own step
    assert rec["success_random"] == nff_rec["success_random"]  # the same candidates for both
    assert s["games"] == 1
    compare.run_nff(nff, support_data, res, threads=1)
    md = compare.render(res, compare.plan_summaries(runs, tmp_path / "nff_plan"), "cmd", "machine", "today")
    for row in ("| within | constant velocity (4 plays)", "| within | IN (learned transition) (4 plays",
                "| within | NFF (shipped checkpoint) (4 plays", "| IN (learned transition) | + refinement |",
                "| random | — |", "0.124 / 0.129 / 0.004 / 0.993"):
        assert row in md, row
    rec_path = runs / "interaction_network" / "plan" / "support.json"
    rec["actions"]["random"][0] = [9.9] * len(rec["actions"]["random"][0])
    rec_path.write_text(json.dumps(rec))
    with pytest.raises(ValueError, match="executed other random sequences"):
        compare.plan_summaries(runs, tmp_path / "nff_plan")


def test_planner_refuses_an_integration_step_for_a_discrete_model(support_data, tmp_path):
    from nff_vision.core.checkpoint import save_checkpoint

    model = baseline("interaction_network")
    save_checkpoint(tmp_path / "in.pt", model)
    with pytest.raises(ValueError, match="no integration step to set"):
        P.run(tmp_path / "in.pt", tmp_path / "plan", P.PlanConfig(candidates=4, rounds=1, trials=1, games="support",
                                                                  step_size=0.02), progress=False)


def test_bench_table_passes_its_overrides_to_the_shared_training_settings(tmp_path, capsys):
    from nff_vision.cli.main import main

    args = ["bench", "table", "--task", "iphyre", "--only", "slotformer", "--runs", str(tmp_path / "runs"),
            "--results", str(tmp_path / "results"), "--doc", str(tmp_path / "RESULTS.md")]
    assert main([*args, "--set", "train.epoch=3"]) == 2  # a misspelt key fails by name before any training
    err = capsys.readouterr().err
    assert "unknown key 'epoch'" in err and "'epochs'" in err
    assert not (tmp_path / "runs").exists()
