"""The bridge against the real phyre simulator in its Python 3.9 environment."""
import os
import signal

import numpy as np
import pytest

from nff_vision.domains.phyre.bridge import PhyrePool, PhyreUnavailable, PhyreWorker
from nff_vision.planning.protocol import Evaluator


@pytest.fixture(scope="module")
def worker():
    with PhyreWorker() as w:
        yield w


@pytest.fixture(scope="module")
def fold(worker):
    return worker.get_fold("ball_cross_template", 1)


def test_round_trip_matches_phyre(worker, fold):
    assert worker.ping()["python"].startswith("3.9")
    assert (len(fold["train"]), len(fold["dev"]), len(fold["test"])) == (1600, 400, 500)
    assert fold["tier"] == "ball"
    assert {t.split(":")[0] for t in fold["test"]} == {"00008", "00010", "00013", "00015", "00023"}
    assert worker.relationships(fold["test"][:3]) == [[6]] * 3  # phyre's TOUCHING goal relation
    handle, scenes, feats = worker.init(fold["test"][:3])
    assert scenes.shape == (3, 256, 256) and scenes.dtype == np.uint8
    assert all(f.shape[1] == 14 for f in feats)
    roll = worker.simulate(handle, 0, np.array([[0.5, 0.5, 0.3], [0.1, 0.9, 0.2]]), need_featurized_objects=True)
    assert roll.statuses.shape == (2,) and set(roll.statuses.tolist()) <= {-1, 0, 1}
    imgs, objs = roll.split("images"), roll.split("features")
    for k, s in enumerate(roll.statuses):
        if s == 0:
            assert roll.lengths[k] == 0
        else:
            assert imgs[k].shape[1:] == (256, 256) and len(objs[k]) == len(imgs[k]) == roll.lengths[k]
            assert objs[k].shape[1] == feats[0].shape[0] + 1  # the placed red ball is appended
    again = worker.simulate(handle, 0, np.array([[0.5, 0.5, 0.3], [0.1, 0.9, 0.2]]))
    assert np.array_equal(again.images, roll.images)  # deterministic


def test_phyre_errors_are_reported_and_the_worker_survives(worker):
    from nff_vision.domains.phyre.bridge import PhyreError

    with pytest.raises(PhyreError, match="get_fold"):
        worker.get_fold("no_such_setup", 1)
    assert worker.ping()["python"].startswith("3.9")


def test_a_task_id_phyre_does_not_have_is_named_not_phyres_file(worker):
    from nff_vision.domains.phyre.bridge import PhyreError

    with pytest.raises(PhyreError, match=r"unknown task id\(s\) \['99999:001'\]: phyre 0.2.2 has no template") as e:
        worker.init(["00000:001", "99999:001"])
    assert "bin.lzma" not in str(e.value)
    with pytest.raises(PhyreError, match=r"task ids must read TTTTT:VVV .*\['0:1'\]"):
        worker.relationships(["0:1"])


def test_killed_worker_is_restarted_and_the_job_retried():
    with PhyreWorker() as w:
        handle, _, _ = w.init(["00000:000"])
        os.kill(w.pid, signal.SIGKILL)
        roll = w.simulate(handle, 0, np.array([[0.5, 0.5, 0.3]]))  # replayed init keeps the handle valid
        assert roll.statuses.shape == (1,)


def test_evaluator_matches_phyre(worker):
    rng = np.random.default_rng(0)
    tasks = [f"00000:{i:03d}" for i in range(7)]
    idx, status = [], []
    for t in range(len(tasks)):
        n = int(rng.integers(1, 130))
        for k in range(n):
            idx.append(t)
            status.append(int(rng.choice([-1, -1, -1, 0, 1], p=[0.3, 0.3, 0.3, 0.05, 0.05])))
    ours = Evaluator(tasks)
    for i, s in zip(idx, status):
        if ours.attempts[i] < 100:
            ours.maybe_log_attempt(i, s)
    assert ours.get_auccess() == pytest.approx(worker.evaluator_auccess(tasks, np.array(idx), np.array(status)), abs=1e-12)
    with pytest.raises(ValueError, match="100 valid attempts"):
        full = Evaluator(["a"])
        for _ in range(101):
            full.maybe_log_attempt(0, -1)


def test_pool_runs_jobs_in_parallel_and_in_order():
    with PhyrePool(2) as pool:
        pids = list(pool.map(lambda w, x: (x, w.pid), range(6)))
    assert [x for x, _ in pids] == list(range(6))


def test_missing_environment_says_how_to_create_it(monkeypatch, tmp_path):
    monkeypatch.setenv("NFF_PHYRE_PYTHON", str(tmp_path / "nope" / "python"))
    with pytest.raises(PhyreUnavailable, match="make setup"):
        PhyreWorker()


def test_solved_tasks_use_fewer_attempts_without_phyre_alarm(capfd):
    tasks = ["00000:000", "00000:001"]
    idx = [0, 1, 1, 1]  # task 0 solved at once, task 1 at its third attempt
    status = [1, -1, -1, 1]
    ours = Evaluator(tasks)
    for i, s in zip(idx, status):
        ours.maybe_log_attempt(i, s)
    assert ours.attempts_per_task() == 2.0
    with PhyreWorker() as fresh:  # started here, so its stderr is the captured one
        assert fresh.evaluator_auccess(tasks, np.array(idx), np.array(status)) == pytest.approx(ours.get_auccess())
    assert "probably indicate" not in capfd.readouterr().err
