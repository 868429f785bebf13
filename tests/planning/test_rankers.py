"""The shared rankers (``nff_vision.planning.rankers``), on scores and outcome summaries of no domain."""
import numpy as np

from nff_vision.planning.rankers import best_first, later_order, refined_orders, spread_order


def test_best_first_orders_by_score_and_keeps_ties_in_candidate_order():
    assert best_first(np.array([0.1, 0.5, 0.5, -np.inf, 0.9])).tolist() == [4, 1, 2, 0, 3]


def test_spread_order_passes_over_candidates_near_an_earlier_pick():
    score = np.array([1.0, 0.9, 0.8])
    summary = np.array([[0.0], [0.05], [1.0]])  # 1 predicts nearly what 0 does
    assert spread_order(score, summary, 0.1).tolist() == [0, 2, 1]
    assert spread_order(score, summary, 0.0).tolist() == [0, 1, 2]


def test_later_order_keeps_the_tried_in_front_and_spreads_the_rest_around_them():
    score = np.array([0.2, 1.0, 0.9, 0.8])
    summary = np.array([[0.0], [0.0], [0.05], [1.0]])
    # 0 was tried and failed: 1 and 2 predict what it predicted, so 3 goes first among the rest
    assert later_order(score, summary, [0], 0.1) == [0, 3, 1, 2]


def test_refined_orders_keep_tried_candidates_in_front_and_stop_at_a_solution():
    solved, calls = {3}, []

    def attempt(c):
        return None if c in solved else f"rollout of {c}"

    def rescore(observed, r):  # the refined model believes in the candidates after the last failure
        calls.append(list(observed))
        last = int(observed[-1].split()[-1])
        return -np.abs(np.arange(5) - last - 1.5), np.eye(5)

    orders = list(refined_orders([0, 1, 2, 4, 3], attempt, rescore, refinements=5, spread=0.5))
    # 0 fails -> refined on it, 1 and 2 rank first; 1 fails -> 2 and 3 first; 2 fails -> 3 and 4; 3 solves,
    # so no fourth refinement
    assert orders == [[0, 1, 2, 4, 3], [0, 1, 2, 3, 4], [0, 1, 2, 3, 4], [0, 1, 2, 3, 4]]
    assert calls == [["rollout of 0"], ["rollout of 0", "rollout of 1"],
                     ["rollout of 0", "rollout of 1", "rollout of 2"]]
    assert list(refined_orders([3, 0], attempt, rescore, 3, 0.5)) == [[3, 0]]  # solved at once: no refinement


def test_percentile_ranks_within_the_task_best_one():
    from nff_vision.planning.rankers import percentile

    np.testing.assert_allclose(percentile(np.array([0.2, 0.9, -np.inf, 0.5])), [1 / 3, 1.0, 0.0, 2 / 3])
    assert percentile(np.array([3.0])).tolist() == [1.0]
