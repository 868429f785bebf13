"""``nff phyre benchmark``: every stage of a fold from one command, resumable per stage, at a tiny size."""
import json
import shutil

import pytest

from nff_vision.cli.main import main
from nff_vision.domains.phyre.benchmark import STAGES, checked, data_digest, fold_hours, parse_folds, run_together

TINY = ["--folds", "1", "--templates", "2", "--tasks-per-template", "2", "--actions-per-task", "4",
        "--max-scan", "600", "--workers", "1", "--nff-set", "train.epochs=1", "--classifier-set", "train.epochs=1",
        "--candidates", "20", "--plan-tasks-per-template", "1", "--jobs", "2"]


@pytest.mark.slow
def test_a_fold_runs_every_stage_records_its_cost_and_resumes_without_redoing_any(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main(["phyre", "benchmark", "--out", str(out), *TINY, "--json", str(tmp_path / "b.json")]) == 0
    printed = capsys.readouterr().out
    stages = json.loads((out / "fold1" / "stages.json").read_text())
    assert set(stages) == set(STAGES)
    assert all(s["wall_s"] > 0 and s["peak_gib"] > 0.05 for s in stages.values())
    assert stages["plan"]["command"].startswith("nff phyre plan --setup ball_cross_template --fold 1 --candidates 20")
    # --jobs 2: the two trainings ran side by side, the plan in two task shards merged into one plan.json
    assert stages["train"]["started"] < stages["train-classifier"]["ended"]
    assert stages["train-classifier"]["started"] < stages["train"]["ended"]
    assert stages["plan"]["shards"] == 2 and all((out / "fold1" / f"plan_{i}.log").stat().st_size for i in (0, 1))
    walls = sum(s["wall_s"] for s in stages.values()) / 3600
    assert fold_hours(stages) < walls - 0.5 * min(stages["train"]["wall_s"], stages["train-classifier"]["wall_s"]) / 3600
    res = json.loads((tmp_path / "b.json").read_text())
    fold = res["folds"]["1"]
    assert fold["tasks"] == 5 and 0 <= fold["rankings"]["analytic"]["auccess"] <= 100  # one task per test template
    assert fold["rankings"]["analytic"]["auccess"] == pytest.approx(fold["rankings"]["analytic"]["auccess_phyre"], abs=0.01)
    row = next(line for line in printed.splitlines() if line.startswith("| cross | 1 |"))
    assert "| 36.58 | 30.96 |" in row  # RPIN's and DQN's fold-1 numbers beside ours
    logs = {s: (out / "fold1" / f"{s}.log").read_text() for s in STAGES}
    assert main(["phyre", "benchmark", "--out", str(out), *TINY]) == 0  # resumed: nothing is run again
    assert capsys.readouterr().out.count("done before") == len(STAGES)
    assert logs == {s: (out / "fold1" / f"{s}.log").read_text() for s in STAGES}
    assert main(["phyre", "benchmark", "--out", str(out), *TINY[:-2], "--plan-tasks-per-template", "2"]) == 2
    assert "belongs to a benchmark with another config" in capsys.readouterr().err

    # a fresh checkout of a committed run: no data (ignored by the fold's .gitignore), a stage still to do
    assert (out / "fold1" / ".gitignore").read_text() == "data/\n"
    digest = stages["generate"]["digest"]
    assert len(digest) == 64
    shutil.rmtree(out / "fold1" / "data")
    del stages["train-classifier"]
    (out / "fold1" / "stages.json").write_text(json.dumps(stages))
    assert main(["phyre", "benchmark", "--out", str(out), *TINY]) == 0
    assert "the fold's data is missing, generating it again" in capsys.readouterr().out
    again = json.loads((out / "fold1" / "stages.json").read_text())
    assert set(again) == {*STAGES, "regenerated"} and again["generate"]["digest"] == digest
    assert data_digest(out / "fold1" / "data") == digest  # the same data, byte for byte

    # regenerated data that differs from the recorded digest is refused, naming both digests
    shutil.rmtree(out / "fold1" / "data")
    del again["train-classifier"]
    again["generate"]["digest"] = "0" * 64
    (out / "fold1" / "stages.json").write_text(json.dumps(again))
    assert main(["phyre", "benchmark", "--out", str(out), *TINY]) == 2
    err = capsys.readouterr().err
    assert f"regenerated data has digest {digest}" in err and "recorded " + "0" * 64 in err


def test_folds_are_read_as_ranges_or_lists_and_a_bad_one_is_named(capsys):
    assert parse_folds("0-9") == tuple(range(10)) and parse_folds("0,2,5-6") == (0, 2, 5, 6)
    assert main(["phyre", "benchmark", "--out", "x", "--folds", "0-a"]) == 2
    assert "--folds '0-a': expected e.g. 0-9 or 0,1,2" in capsys.readouterr().err
    assert main(["phyre", "benchmark", "--out", "x", "--folds", "10"]) == 2
    assert "phyre has folds 0-9, got [10]" in capsys.readouterr().err


def test_the_generate_stage_records_frames_at_the_recipes_stride(tmp_path):
    from nff_vision.domains.phyre.benchmark import BenchmarkConfig, commands

    gen = commands(BenchmarkConfig(stride=60), 1, tmp_path)["generate"]
    assert gen[gen.index("--stride") + 1] == "60"
    gen = commands(BenchmarkConfig(), 1, tmp_path)["generate"]
    assert gen[gen.index("--stride") + 1] == "6"  # the shipped recipe's frames, 0.1 s apart


def test_a_folds_hours_count_stages_that_ran_side_by_side_once():
    stages = {"generate": {"wall_s": 600.0, "started": 0.0, "ended": 600.0},
              "train": {"wall_s": 3000.0, "started": 600.0, "ended": 3600.0},
              "train-classifier": {"wall_s": 1800.0, "started": 600.0, "ended": 2400.0},  # beside the training
              "plan": {"wall_s": 1800.0},  # an older record: its wall time only
              "regenerated": [{"wall_s": 600.0, "started": 9000.0, "ended": 9600.0}]}
    assert fold_hours(stages) == pytest.approx((600 + 3000 + 1800 + 600) / 3600)


def test_stages_side_by_side_all_finish_and_a_failed_one_is_named_with_its_log(tmp_path):
    res = run_together([(["show", "--help"], tmp_path / "ok.log"), (["show"], tmp_path / "bad.log")], threads=1)
    assert [r["exit"] for r in res] == [0, 2] and "--out" in (tmp_path / "ok.log").read_text()
    with pytest.raises(RuntimeError, match="stage `nff phyre show` failed .exit 2.; the end of .*bad.log"):
        checked(res)
    assert checked(res[:1])[0].keys() == {"command", "wall_s", "peak_gib", "started", "ended"}
