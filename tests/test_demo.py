"""The main jobs end to end (real phyre and REBOUND, real training), at a size CI affords."""
import json
import runpy
import sys
from pathlib import Path

import pytest

from nff_vision.domains.nbody.generate import SPLITS

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_phyre_demo_runs_end_to_end(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["demo.py", "--out", str(tmp_path), "--templates", "2", "--tasks-per-template", "2",
                                      "--actions-per-task", "4", "--nff-minutes", "0.2", "--classifier-epochs", "1",
                                      "--plan-tasks-per-template", "1", "--candidates", "20"])
    runpy.run_path(str(ROOT / "scripts/demo.py"), run_name="__main__")
    for name in ("plan.json", "plan_default.json"):
        res = json.loads((tmp_path / name).read_text())
        assert res["tasks"] == 5  # one held-out task of each test template of cross fold 1
        for scorer in ("random", "analytic", "classifier"):
            assert 0 <= res[scorer]["auccess"] <= 100
            assert res[scorer]["auccess"] == pytest.approx(res[scorer]["auccess_phyre"], abs=1e-9)
    assert (tmp_path / "rollout.gif").read_bytes()[:6] == b"GIF89a"
    assert "Outputs in" in capsys.readouterr().out


@pytest.mark.slow
def test_nbody_demo_runs_end_to_end(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["demo_nbody.py", "--scale", "0.05", "--epochs", "4", "--out", str(tmp_path)])
    runpy.run_path(str(ROOT / "scripts/demo_nbody.py"), run_name="__main__")
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert {"within_T", "within_3T", "cross_3T"} <= set(metrics)
    expected = sum(max(1, round(c.count * 0.05)) for c in SPLITS["within"])
    assert metrics["within_T"]["n"] == expected and metrics["within_T"]["rmse"] > 0
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["within"]["method"] == "backward" and plan["within"]["mse"] >= 0
    for png in ("field.png", "rollouts.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Outputs in" in capsys.readouterr().out
