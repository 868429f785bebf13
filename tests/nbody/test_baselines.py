"""Baselines and ablations on real REBOUND data, through the same trainer, metrics and planners as the NFF."""
import json

import pytest
import torch

from nff_vision.cli.main import main
from nff_vision.core.train import TrainConfig, fit
from nff_vision.core.registry import create_model
from nff_vision.domains.nbody import compare
from nff_vision.domains.nbody.api import ExperimentConfig, evaluate, plan
from nff_vision.domains.nbody.data import load_trajectories

SMALL = {"hidden": 32, "layers": 2}


@pytest.mark.parametrize("name,config", [(n, SMALL) for n in ("interaction_network", "gcn", "egnn", "slotformer",
                                                              "segno", "graph_ode")]
                         + [("nbody_nff", {**SMALL, "operator": "mlp", "integrator": {"method": "verlet", "step_size": 0.1}})])
def test_every_comparison_model_learns_through_the_one_trainer(name, config, nbody_data, tmp_path):
    torch.manual_seed(0)
    model = create_model(name, config)
    train = load_trajectories(nbody_data / "train.npz").select(slice(0, 16))
    cfg = TrainConfig(epochs=12, batch_size=128, lr=2e-3, lr_min=1e-4, grad_clip=1.0, checkpoint_every=12)
    hist = fit(model, train, cfg, tmp_path, progress=False)
    assert hist["loss"][-1] < 0.5 * hist["loss"][0], hist["loss"]


@pytest.fixture(scope="module")
def bench_base():
    return ExperimentConfig(model_config={**SMALL, "integrator": {"method": "verlet", "step_size": 0.1}},
                            train=TrainConfig(epochs=1, batch_size=256, lr=2e-3, lr_min=1e-4, grad_clip=1.0))


def test_comparison_entry_trains_on_a_budget_resumes_and_renders(nbody_data, tmp_path, bench_base):
    runs, res = tmp_path / "runs", tmp_path / "res"
    a = compare.run_entry("interaction_network", nbody_data, runs, res, bench_base, minutes=0.05, plan=True,
                          plan_n=4, plan_cross_n=2, progress=False)
    assert a["epochs_run"] == a["train_config"]["epochs"] >= 1
    assert a["plan"]["within"]["method"] == "gradient" and a["plan"]["within"]["n"] == 4
    assert a["eval"]["within_T"]["rmse"] == evaluate(runs / "interaction_network" / "model.pt", nbody_data)["within_T"]["rmse"]
    again = compare.run_entry("interaction_network", nbody_data, runs, res, bench_base, 0.05, plan=True)
    assert again == json.loads(json.dumps(a))  # done: read back, not recomputed
    cv = compare.constant_velocity(nbody_data, res)
    assert cv["eval"]["within_3T"]["rmse"] > cv["eval"]["within_T"]["rmse"] > 0  # orbits curve away from straight lines
    md = compare.render(res, None, "cmd", "machine", "today")
    assert "| constant velocity (no model) |" in md
    assert "| IN (learned transition, one per frame) |" in md and "| 0.200 |" in md and "gradient" in md


def test_discrete_model_cannot_plan_backward(nbody_data, tmp_path, bench_base):
    r = compare.run_entry("gcn", nbody_data, tmp_path / "runs", tmp_path / "res", bench_base, 0.02, progress=False)
    with pytest.raises(ValueError, match="gradient optimisation"):
        plan(tmp_path / "runs" / "gcn" / "model.pt", nbody_data, n=2, method="backward")
    assert r["model"] == "gcn"


def test_integrator_sweep_counts_evaluations(trained, nbody_data, tmp_path):
    out = compare.integrator_sweep(trained, nbody_data, tmp_path / "sweep.json", n_within=3, n_cross=2,
                                   methods=(("euler", 0.05), ("rk4", 0.1), ("adaptive", 1e-3)))
    assert out["euler 0.05"]["within_T"]["nfe_per_frame"] == pytest.approx(2.0)
    assert out["rk4 0.1"]["within_T"]["nfe_per_frame"] == pytest.approx(4.0)
    assert out["adaptive 0.001"]["cross_3T"]["nfe_per_frame"] > 0
    again = compare.integrator_sweep(trained, nbody_data, tmp_path / "sweep.json", 3, 2, methods=(("euler", 0.05),))
    assert again == out  # resumable: nothing recomputed


def test_bench_cli_names_bad_entries_and_methods(capsys, tmp_path):
    assert main(["bench", "table", "--task", "iphyre", "--only", "gcn", "--results", str(tmp_path / "r")]) == 2
    assert "unknown I-PHYRE entries ['gcn']" in capsys.readouterr().err
    assert main(["bench", "table", "--task", "iphyre", "--plan", "--nff-plan", str(tmp_path / "none")]) == 2
    assert "no NFF planning records" in capsys.readouterr().err
    assert main(["bench", "table", "--task", "nbody", "--only", "nff", "--integrators", "--methods", "rk4",
                 "--results", str(tmp_path / "r"), "--runs", str(tmp_path / "runs"), "--data", str(tmp_path)]) == 2
    assert "--methods item 'rk4' is not method:number" in capsys.readouterr().err
