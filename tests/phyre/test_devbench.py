"""The fixed development benchmark: its offline count equals what planning submits to the real simulator."""
import json

import numpy as np
import pytest
import torch

from nff_vision.core.checkpoint import load_model
from nff_vision.domains.phyre import devbench, plan
from nff_vision.io import DataFileError
from nff_vision.planning.protocol import attempts_in_order

from ..paths import MODELS

CANDIDATES = 150


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A benchmark of the first test task of each cross-template test template, scored by the shipped NFF and
    classifier, and the same tasks planned by ``nff phyre plan``'s code with the real simulator."""
    root = tmp_path_factory.mktemp("devbench")
    bench = devbench.build(root / "bench.npz", devbench.BenchConfig(candidates=CANDIDATES, skip_per_template=0,
                                                                     tasks_per_template=1), progress=False)
    nff = load_model(str(MODELS / "phyre" / "nff.pt"))
    clf = load_model(str(MODELS / "phyre" / "classifier.pt")).eval()
    devbench.score(bench, nff, clf, root / "run", meta={"nff": "shipped"}, progress=False)
    plan.run(root / "plan", nff, clf, plan.PlanConfig(candidates=CANDIDATES, tasks_per_template=1), progress=False)
    return root, bench


def test_the_offline_count_submits_what_the_planner_submits_to_the_real_simulator(built):
    root, bench = built
    assert devbench.load(root / "bench.npz").tasks == bench.tasks and len(bench.tasks) == 5
    runs = devbench.read_run(bench, root / "run")
    merged = plan.merge(root / "plan")
    for scorer in ("analytic", "classifier"):
        per_task = devbench.per_task(bench, runs, scorer)
        solved = 0
        for s, (task, p) in enumerate(zip(bench.tasks, runs)):
            record = json.loads(plan.records(root / "plan").path(task).read_text())
            index, status = bench.task(s)
            np.testing.assert_array_equal(p["index"], index)
            order = devbench.planned_order(p, scorer, 1.0)
            offline = attempts_in_order(status[order])
            assert offline == record["attempts"][scorer]
            assert per_task[s] == pytest.approx(devbench.task_auccess(status, order))
            solved += offline[-1] == 1
        assert solved >= 1  # the check covers solved tasks, not only failures
        assert float(per_task.mean()) == pytest.approx(merged[scorer]["auccess"])
    by_classifier = devbench.compare(bench, [("shipped", root / "run")], "classifier")["runs"]["shipped"]
    assert by_classifier["per_task_auccess"] == pytest.approx(devbench.per_task(bench, runs, "classifier").tolist())


def test_runs_ranked_by_different_scorers_are_paired(built):
    root, bench = built
    named = [("analytic", root / "run"), ("classifier", root / "run")]
    res = devbench.compare(bench, named, {"classifier": "classifier"})  # the first by the default, analytic
    a, c = res["runs"]["analytic"], res["runs"]["classifier"]
    assert (a["scorer"], c["scorer"], res["bench"]["scorer"]) == ("analytic", "classifier", "per run")
    runs = devbench.read_run(bench, root / "run")
    assert a["per_task_auccess"] == pytest.approx(devbench.per_task(bench, runs, "analytic").tolist())
    diff = devbench.per_task(bench, runs, "classifier") - devbench.per_task(bench, runs, "analytic")
    assert c["paired_vs_first"]["mean"] == pytest.approx(float(diff.mean()))
    assert "| classifier | classifier |" in devbench.format_report(res)
    with pytest.raises(ValueError, match=r"scorer given for runs \['other'\]"):
        devbench.compare(bench, named, {"other": "classifier"})


def test_report_per_template_and_paired_differences_by_hand(built):
    root, bench = built
    res = devbench.compare(bench, [("shipped", root / "run")])
    a = res["runs"]["shipped"]
    assert set(a["templates"]) == {t.split(":")[0] for t in bench.tasks}
    assert a["auccess"] == pytest.approx(np.mean([r["auccess"] for r in a["templates"].values()]))  # 1 task each
    assert 0 <= a["overlap_px_median"] <= a["overlap_px_p95"] < 50
    assert "| 00010 |" in devbench.format_report(res)
    runs = devbench.read_run(bench, root / "run")
    oracle = [{**p, "score_analytic": bench.task(s)[1].astype(float)} for s, p in enumerate(runs)]  # real status
    assert devbench.report(bench, oracle)["roc_auc"] == 1.0  # pooled over every candidate of every task
    for s, (task, row) in enumerate(zip(bench.tasks, devbench.report(bench, oracle)["templates"].values())):
        solving = int((bench.task(s)[1] > 0).sum())  # one task per template: the real solutions tie at the top
        assert (row["top_tied_median"], row["solving_among_top"]) == ((solving, 1.0) if solving else
                                                                      (len(bench.task(s)[1]), 0.0))
    assert "| shipped | 00010 |" in devbench.ties_table(res)
    worst = [{**p, "score_analytic": -bench.task(s)[1].astype(float)} for s, p in enumerate(runs)]
    assert devbench.report(bench, worst)["roc_auc"] == 0.0
    assert 0.0 < a["roc_auc"] < 1.0
    # right within every task, but the task offsets mix solving candidates of one task below failing ones of
    # another: only the pooled ROC AUC minds
    offset = [{**p, "score_analytic": bench.task(s)[1] - 10.0 * s} for s, p in enumerate(runs)]
    r = devbench.report(bench, offset)
    assert r["roc_auc_tasks"] >= 2 and r["roc_auc_task_mean"] == 1.0 and r["roc_auc"] < 1.0
    assert r["auccess"] == devbench.report(bench, oracle)["auccess"]
    d = devbench.paired(np.array([1.0, 2.0, 3.0]), np.array([0.0, 2.0, 5.0]))  # planning.planners.paired
    assert d["mean"] == pytest.approx(-1 / 3) and (d["ahead"], d["behind"]) == (1, 1)
    assert d["se"] == pytest.approx(np.std([1.0, 0.0, -2.0], ddof=1) / np.sqrt(3))


def test_a_scoring_run_resumes_only_with_the_same_models_and_settings(built):
    root, bench = built
    with pytest.raises(ValueError, match="other models, settings"):
        devbench.score(bench, None, None, root / "run", meta={"nff": "another"}, progress=False)


def test_an_ensemble_of_a_run_with_itself_plans_as_the_run(built):
    root, bench = built
    res = devbench.compare(bench, [("one", root / "run"), ("twice", [root / "run", root / "run"])])
    assert res["runs"]["twice"]["per_task_auccess"] == res["runs"]["one"]["per_task_auccess"]
    assert res["runs"]["twice"]["settings"]["ensemble"][0] == res["runs"]["one"]["settings"]
    assert "| twice − one | +0.00 ± 0.00 | 0 / 0 |" in devbench.paired_table(res, [("twice", "one")])
    with pytest.raises(KeyError, match="no run named 'three'"):
        devbench.paired_table(res, [("three", "one")])
    with pytest.raises(ValueError, match="run twice: no classifier scores"):  # a vote ranks by the analytic rule
        devbench.compare(bench, [("one", root / "run"), ("twice", [root / "run", root / "run"])], "classifier")


def test_a_scored_run_serves_every_benchmark_of_its_tasks(built):
    """Growing a benchmark keeps its scored tasks: a task's file does not depend on the others, and a
    run.json written before 2026-12-19 (with the task list in it) is still the same run."""
    root, bench = built
    early = bench.select(bench.tasks[:2])
    rest = bench.without(early)
    assert rest.tasks == bench.tasks[2:]
    np.testing.assert_array_equal(rest.task(0)[1], bench.task(2)[1])
    run = json.loads((root / "run" / "run.json").read_text())
    (root / "run" / "run.json").write_text(json.dumps({**run, "bench": {**run["bench"], "tasks": early.tasks}}))
    devbench.score(rest, None, None, root / "run", meta={"nff": "shipped"}, progress=False)  # nothing left to score
    a, b = devbench.compare(rest, [("r", root / "run")]), devbench.compare(bench, [("r", root / "run")])
    assert a["runs"]["r"]["per_task_auccess"] == b["runs"]["r"]["per_task_auccess"][2:]
    with pytest.raises(ValueError, match="not in the benchmark"):
        bench.select(["00010:999"])


def test_a_corrupt_benchmark_file_is_named_with_its_field(built, tmp_path):
    root, _ = built
    d = dict(np.load(root / "bench.npz", allow_pickle=False))
    d["status"] = np.zeros_like(d["status"])
    np.savez(tmp_path / "bad.npz", **d)
    with pytest.raises(DataFileError, match="bad.npz: field 'status'"):
        devbench.load(tmp_path / "bad.npz")
    d.pop("offsets")
    np.savez(tmp_path / "short.npz", **d)
    with pytest.raises(DataFileError, match="offsets"):
        devbench.load(tmp_path / "short.npz")


def test_test_time_overrides_go_through_the_strict_config_path():
    nff = load_model(str(MODELS / "phyre" / "nff_sparse.pt"))  # soft contacts, so the projection may be switched on
    devbench.with_overrides(nff, ["model.project_contacts=true", "model.gravity=-0.234"])
    assert nff.force.cfg.project_contacts and float(nff.force.gravity) == pytest.approx(-0.234)
    with pytest.raises(KeyError, match="project_contact"):
        devbench.with_overrides(nff, ["model.project_contact=true"])
    with pytest.raises(ValueError, match="only the NFF's model config"):
        devbench.with_overrides(nff, ["train.epochs=3"])
    with pytest.raises(ValueError, match="learn_impulse"):
        devbench.with_overrides(nff, ["model.project_contacts=false", "model.contact_solver=impulse",
                                      "model.learn_impulse=true"])
    assert nff.force.cfg.project_contacts  # a refused change leaves the model as it was


def test_a_test_time_contact_constant_replaces_the_learned_one_it_names_only():
    from nff_vision.core.registry import create_model

    nff = create_model("phyre_nff", {"contact_solver": "impulse", "learn_impulse": True})
    with torch.no_grad():
        nff.force.impulse_constants.copy_(torch.tensor([0.05, 0.42]))  # as if learned
    devbench.with_overrides(nff, ["model.impulse_restitution=0.2"])
    assert [round(float(c), 6) for c in nff.force.contact_constants()] == [0.2, 0.42]


def test_a_probe_applies_test_time_changes_to_the_run_they_name_only():
    ckpt = str(MODELS / "phyre" / "nff_sparse.pt")  # trained with soft contacts only
    runs, models = devbench.probe_models([f"plain={ckpt}", f"hard={ckpt}"], ["hard=model.contact_solver=impulse"])
    assert [name for name, _ in runs] == ["plain", "hard"]
    assert models["plain"].force.cfg.contact_solver == "off" and models["hard"].force.cfg.contact_solver == "impulse"
    assert not models["hard"].training
    with pytest.raises(SystemExit, match="NAME one of \\['hard', 'plain'\\]"):
        devbench.probe_models([f"plain={ckpt}", f"hard={ckpt}"], ["soft=model.contact_solver=impulse"])
