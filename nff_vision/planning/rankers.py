"""Rankers shared by the planners: orders of candidate actions from their predicted scores, and the order a
planner that refines its model on failed attempts submits.

A domain supplies the scores (higher is better) and, for ``spread_order``, a summary of each candidate's
predicted outcome ``[V, D]`` (e.g. PHYRE's goal-gap series); the submission of the orders to a real simulator
and the counting of attempts (``protocol``) are the domain's and the protocol's.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

import numpy as np

from .protocol import MAX_TEST_ATTEMPTS


def best_first(score: np.ndarray) -> np.ndarray:
    """Positions of ``score`` ``[V]`` from highest to lowest; ties keep cache order."""
    return np.argsort(-np.asarray(score), kind="stable")


def percentile(score: np.ndarray) -> np.ndarray:
    """Each score's rank among ``score`` ``[V]`` in [0, 1] (1 = best, ties in candidate order); -inf lowest."""
    r = np.empty(len(score))
    r[best_first(score)] = np.linspace(1, 0, len(score)) if len(score) > 1 else 1.0
    return r


def spread_order(score: np.ndarray, summary: np.ndarray, radius: float,
                 picks: int = MAX_TEST_ATTEMPTS, seen: np.ndarray | None = None) -> np.ndarray:
    """Best first, but every candidate within ``radius`` (Euclidean, in ``summary`` ``[V, D]``) of an
    earlier pick is passed over while another is left: the first ``picks`` positions go to the candidates
    with the fewest earlier picks near them, best ``score`` ``[V]`` first among those; the rest follow
    best-first. An attempt is only made after every earlier one failed, so this fixed order is what
    skipping near-copies of failed attempts would submit (soft non-maximum suppression). ``seen`` ``[S, D]``:
    summaries of attempts already made, which count as earlier picks."""
    score = np.asarray(score, np.float64)
    order = best_first(score)
    if radius <= 0 or len(score) < 2:
        return order
    summary = np.asarray(summary, np.float64).reshape(len(score), -1)
    near = np.zeros(len(score), np.int64)
    for s in np.asarray(seen if seen is not None else [], np.float64).reshape(-1, summary.shape[1]):
        near += ((summary - s) ** 2).sum(1) <= radius ** 2
    rank = np.empty(len(score), np.int64)
    rank[order] = np.arange(len(score))  # best-first position of each candidate
    free = np.ones(len(score), bool)
    chosen = []
    for _ in range(min(picks, len(score))):
        left = np.flatnonzero(free)
        i = left[np.lexsort((rank[left], near[left]))[0]]  # fewest near picks, then best
        chosen.append(i)
        free[i] = False
        near += ((summary - summary[i]) ** 2).sum(1) <= radius ** 2
    rest = order[free[order]]
    return np.concatenate([np.array(chosen, np.int64), rest])


# ``rescore(observed, r)``: the candidates' score ``[V]`` and outcome summary ``[V, D]`` (``outcome_summary``)
# from a model refined on the ``observed`` rollouts (refinement ``r``, 0-based)
Rescore = Callable[[list, int], tuple[np.ndarray, np.ndarray]]


def later_order(score: np.ndarray, summary: np.ndarray, tried: Sequence[int], radius: float) -> list[int]:
    """``tried`` in order, then the other candidates ``spread_order``-ed with ``tried`` as earlier picks."""
    tried = list(tried)
    rest = np.setdiff1d(np.arange(len(score)), tried)
    seen = np.asarray(summary)[tried] if tried else None
    return tried + rest[spread_order(np.asarray(score)[rest], np.asarray(summary)[rest], radius, seen=seen)].tolist()


def refined_orders(first: Sequence[int], attempt: Callable[[int], object | None], rescore: Rescore,
                   refinements: int, spread: float) -> Iterator[list[int]]:
    """The submission order of a task's V candidates after 0, 1, ..., ``refinements`` refinements.

    ``first`` is the unrefined order. ``attempt(c)`` submits candidate ``c`` to the real simulator and returns
    its observed rollout if it failed, None if it solved. After each failure the candidates are re-scored by
    ``rescore`` from a model refined on every failed rollout so far; the candidates tried stay in front, in the
    order they were tried, so each order yielded is exactly what a planner refining at most that many times
    submits. Stops early once an attempt solves (or the attempts run out): the last order yielded then
    holds for every later refinement count too."""
    order, tried, observed = list(first), [], []
    yield order
    for r in range(refinements):
        if len(tried) == len(order):
            return
        c = next(x for x in order if x not in tried)
        tried.append(c)
        seen = attempt(c)
        if seen is None or len(tried) >= MAX_TEST_ATTEMPTS:
            return
        observed.append(seen)
        score, summary = rescore(observed, r)
        order = later_order(score, summary, tried, spread)
        yield order


