"""AUCCESS from attempt logs, as the protocol defines it (weights ln(k + 1) - ln(k) over k = 1..100)."""
import math

import pytest

from nff_vision.planning.protocol import auccess_of, logged


def test_auccess_of_attempt_logs_is_the_weighted_share_solved():
    assert auccess_of(["a"], [[1]]) == pytest.approx((100.0, 100.0, 100.0))
    assert auccess_of(["a", "b"], [[1], [-1] * 100]) == pytest.approx((50.0, 50.0, 50.0))
    # solved at the second attempt: every k but the first counts, 1 - w_1 / sum(w) = 1 - ln 2 / ln 101
    assert auccess_of(["a"], [[-1, 1]])[0] == pytest.approx(100 * (1 - math.log(2) / math.log(101)))
    ev = logged(["a", "b"], [[0, -1, 1], []])  # an invalid attempt uses none
    assert ev.attempts == [2, 0] and ev.solved_at == [2, None]
