"""The planners (``nff_vision.planning.planners``) on toy tasks of no domain: candidates are integers whose
real outcome is known, so every attempt the planners make can be checked."""
import math

import numpy as np
import pytest

from nff_vision.planning.planners import (cumulative, interactive_trial, paired, pooled, ranked_attempts,
                                          refined_attempts, summarize)
from nff_vision.planning.protocol import MAX_TEST_ATTEMPTS

SOLVED, FAILED = 1, -1


def submitter(status, log):
    """A real simulator of candidates with outcomes ``status``: submits an order until solved or 100 attempts."""
    def submit(order):
        log.append([int(c) for c in order])
        out = []
        for c in order:
            out.append(int(status[c]))
            if out[-1] == SOLVED or len(out) == MAX_TEST_ATTEMPTS:
                break
        return out
    return submit


def test_ranked_attempts_submit_random_first_then_each_scorer_best_first():
    status = np.array([FAILED, FAILED, SOLVED, FAILED])
    log = []
    scores = {"good": np.array([0.1, 0.2, 0.9, 0.3]), "bad": np.array([0.9, 0.8, 0.0, 0.7])}
    out = ranked_attempts(scores, np.eye(4), submitter(status, log), np.array([3, 1, 0, 2]), spread=0.0)
    assert list(out) == ["random", "good", "bad"]
    assert out == {"random": [FAILED, FAILED, FAILED, SOLVED], "good": [SOLVED],
                   "bad": [FAILED, FAILED, FAILED, SOLVED]}
    assert log == [[3, 1, 0, 2], [2, 3, 1, 0], [0, 1, 3, 2]]


def test_ranked_attempts_hand_a_ranking_to_the_refining_planner_only_where_there_are_candidates():
    handed = []

    def refining(name, first):
        handed.append((name, first.tolist()))
        return [SOLVED]

    out = ranked_attempts({"s": np.array([0.0, 1.0])}, np.eye(2), submitter(np.array([1, 1]), []), np.array([0, 1]),
                          0.0, refining)
    assert handed == [("s", [1, 0])] and out["s"] == [SOLVED]
    empty = ranked_attempts({"s": np.zeros(0)}, np.zeros((0, 2)), submitter(np.zeros(0), []), np.zeros(0, int), 0.0,
                            refining)
    assert empty == {"random": [], "s": []} and len(handed) == 1


def test_refined_attempts_re_rank_after_each_failure_then_submit_the_rest():
    status = np.array([FAILED, FAILED, FAILED, SOLVED, FAILED])
    tried, log = [], []

    def attempt(c):
        tried.append(c)
        return int(status[c]), f"rollout of {c}"

    def rescore(observed, r):  # refined, the model prefers candidate 4; the others tie (cache order)
        return np.array([0, 0, 0, 0, 1.0]), np.eye(5)

    out = refined_attempts([0, 1, 2, 3, 4], attempt, rescore, submitter(status, log), refinements=1, spread=0.0)
    # 0 fails -> refined: 4 first among the untried; submitted in one go: 4 fails, then 1, 2 fail, 3 solves
    assert tried == [0] and log == [[4, 1, 2, 3]]
    assert out == [FAILED, FAILED, FAILED, FAILED, SOLVED]
    # solved at the first attempt: nothing else is submitted
    log.clear()
    assert refined_attempts([3, 0], attempt, rescore, submitter(status, log), 2, 0.0) == [SOLVED] and log == []


def test_summarize_counts_auccess_as_the_protocol_weights_attempts():
    logs = {"a": [[SOLVED], [FAILED] * 100], "b": [[FAILED, SOLVED], [SOLVED]]}
    res = summarize(["t0", "t1"], logs)
    assert res["a"]["auccess"] == 50.0 and res["a"]["solved_at_1"] == 50.0 and res["a"]["solved_at_100"] == 50.0
    assert res["a"]["attempts_per_task"] == 50.5
    # b: half solved at 1, all from 2 on: 100 * (1 - 0.5 * w_1 / sum w), w_1 = ln 2, sum w = ln 101
    assert math.isclose(res["b"]["auccess"], 100 * (1 - 0.5 * math.log(2) / math.log(101)))
    # each task's own AUCCESS: 100 solved at 1, 0 never solved; their mean is the AUCCESS
    assert res["a"]["per_task_auccess"] == [100.0, 0.0]
    assert math.isclose(float(np.mean(res["b"]["per_task_auccess"])), res["b"]["auccess"])
    d = paired(res["b"]["per_task_auccess"], res["a"]["per_task_auccess"])  # b - a: behind on t0, ahead on t1
    assert (d["ahead"], d["behind"]) == (1, 1) and math.isclose(d["mean"], res["b"]["auccess"] - res["a"]["auccess"])


def test_pooled_differences_weight_each_by_its_inverse_variance_by_hand():
    p = pooled([{"mean": 4.0, "se": 1.0}, {"mean": 1.0, "se": 2.0}])  # weights 1 and 1/4
    assert p["mean"] == pytest.approx((4.0 + 0.25) / 1.25) and p["se"] == pytest.approx(1.25 ** -0.5)
    assert p["chi2"] == pytest.approx(3.0 ** 2 / (1.0 + 4.0)) and p["dof"] == 1  # (a - b)^2 / (se_a^2 + se_b^2)
    one = pooled([{"mean": -2.0, "se": 0.5}])
    assert (one["mean"], one["se"], one["chi2"]) == (-2.0, 0.5, 0.0)
    with pytest.raises(ValueError, match="finite standard error > 0"):
        pooled([{"mean": 1.0, "se": float("nan")}])


def test_interactive_trial_refines_only_the_refined_variant_after_its_failures():
    # candidates 0..9 each round; only 7 solves. The model prefers 2; refined on a failure it prefers 7.
    rng = np.random.default_rng(0)
    refined_on = []

    def score(model, cands):
        return -np.abs(cands - model)

    def refine(observed, r):
        refined_on.append((r, list(observed)))
        return 7

    out = interactive_trial(2, 3, lambda: np.arange(10), score, lambda k: int(rng.integers(k)),
                            lambda a: (a == 7, f"play {a}"), refine)
    assert [a for _, a in out["fixed"]] == [2, 2, 2] and not any(s for s, _ in out["fixed"])
    assert [(s, a) for s, a in out["refined"]] == [(False, 2), (True, 7), (True, 7)]
    assert refined_on == [(0, ["play 2"])]  # refined once, on its one failure, from the base model
    again = np.random.default_rng(0)
    assert [a for _, a in out["random"]] == [int(again.integers(10)) for _ in range(3)]


def test_cumulative_success_is_one_minus_product_of_failures():
    s = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1]], bool)  # 4 trials, 3 rounds
    np.testing.assert_allclose(cumulative(s), [0.25, 1 - 0.75 * 0.75, 1 - 0.75 ** 3])
