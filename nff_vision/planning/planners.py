"""The planners: how a model's scores of candidate actions become attempts in a domain's real simulator.

Two protocols, both domain-free; a domain supplies the candidates, the model's scores of them, the execution
of an action in its simulator and (optionally) the refinement of its model on what it observed:

- ``ranked_attempts``, PHYRE's (AUCCESS): every scorer's ranking of a task's candidates (``spread_order``;
  refined after failures with ``refined_attempts``) and a random order of the same candidates, each
  submitted in order until the task is solved or ``MAX_TEST_ATTEMPTS`` valid attempts are used; ``summarize``
  counts AUCCESS per ranking over tasks as ``phyre.Evaluator`` does.
- ``interactive_trial``, I-PHYRE's (Table A5): rounds of fresh candidates, in each of which three variants
  execute one action: the model's best (*fixed*), the best of the model refined on every failure of the trial
  so far (*refined*) and one at random (*random*); ``cumulative`` is the paper's success after round n.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .protocol import MAX_TEST_ATTEMPTS, is_solved, logged
from .rankers import Rescore, refined_orders, spread_order

# ``submit(order)``: submits candidates in ``order`` ``[K]`` to the real simulator until one solves or the
# attempts run out (``protocol.attempts_in_order``); returns the statuses of the valid attempts
Submit = Callable[[np.ndarray], list[int]]
# ``attempt(c)``: submits candidate ``c`` alone; returns its status and what was observed (for refining)
Attempt = Callable[[int], tuple[int, Any]]


def refined_attempts(first: Sequence[int], attempt: Attempt, rescore: Rescore, submit: Submit,
                     refinements: int, spread: float) -> list[int]:
    """The statuses of a ranking submitted with refinement: ``first`` is the unrefined order; after each of
    the first ``refinements`` failures the untried candidates are re-ranked by ``rescore`` (``refined_orders``),
    and the rest of the last order is then submitted by ``submit``."""
    statuses: list[int] = []

    def tried(c: int):
        status, seen = attempt(c)
        statuses.append(int(status))
        return None if is_solved(status) else seen

    *_, order = refined_orders(first, tried, rescore, refinements, spread)
    if statuses and is_solved(statuses[-1]):
        return statuses
    return (statuses + submit(np.asarray(order[len(statuses):], np.int64)))[:MAX_TEST_ATTEMPTS]


def ranked_attempts(scores: dict[str, np.ndarray], summary: np.ndarray, submit: Submit, random_order: np.ndarray,
                    spread: float, refining: Callable[[str, np.ndarray], list[int]] | None = None
                    ) -> dict[str, list[int]]:
    """One task's attempts under each ranking: ``random`` (the candidates in ``random_order``), then each
    scorer's ``scores[name]`` ``[V]`` (higher is better) in its ``spread_order`` by the outcome ``summary``
    ``[V, D]``. With ``refining(name, first)``, a scorer's ranking is submitted by it instead (e.g. a
    ``refined_attempts`` of the domain's model)."""
    attempts = {"random": submit(np.asarray(random_order))}
    for name, s in scores.items():
        first = spread_order(s, summary, spread)
        attempts[name] = refining(name, first) if refining is not None and len(s) else submit(first)
    return attempts


def summarize(tasks: Sequence[str], logs: dict[str, Sequence[Sequence[int]]]) -> dict[str, dict]:
    """Per ranking, from each task's valid attempts (``logs[name][k]`` the statuses of ``tasks[k]``, in
    order): AUCCESS, the share solved within 100 and at the first attempt (percent), attempts per task, and
    each task's own AUCCESS (``per_task_auccess``, whose mean is the AUCCESS: what ``paired`` compares)."""
    out = {}
    for name, per_task in logs.items():
        ev = logged(tasks, per_task)
        out[name] = {"auccess": 100 * ev.get_auccess(), "solved_at_100": 100 * ev.solved_within(MAX_TEST_ATTEMPTS),
                     "solved_at_1": 100 * ev.solved_within(1), "attempts_per_task": ev.attempts_per_task(),
                     "per_task_auccess": [100 * logged([t], [log]).get_auccess() for t, log in zip(tasks, per_task)]}
    return out


def paired(a: Sequence[float], b: Sequence[float]) -> dict[str, float]:
    """``a - b`` over the same tasks (each one's AUCCESS under two rankings): mean, standard error, tasks
    ahead and behind."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    return {"mean": float(d.mean()), "se": float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else float("nan"),
            "ahead": int((d > 0).sum()), "behind": int((d < 0).sum())}


def pooled(diffs: Sequence[dict[str, float]]) -> dict[str, float]:
    """``paired`` differences of the same question on disjoint task sets, weighted by their inverse variances:
    mean and standard error of the pooled estimate, and ``chi2`` (with ``dof`` = len - 1), the weighted spread of
    the estimates around it (for two, the square of how many SE of their difference they lie apart)."""
    mean, se = (np.array([d[k] for d in diffs], np.float64) for k in ("mean", "se"))
    if len(diffs) < 1 or not (np.isfinite(se).all() and (se > 0).all()):
        raise ValueError(f"pooling needs differences with a finite standard error > 0, got {list(zip(mean, se))}")
    w = 1.0 / se ** 2
    m = float((w * mean).sum() / w.sum())
    return {"mean": m, "se": float(w.sum() ** -0.5), "chi2": float((w * (mean - m) ** 2).sum()), "dof": len(diffs) - 1}


VARIANTS = ("refined", "fixed", "random")


def interactive_trial(model: Any, rounds: int, draw: Callable[[], np.ndarray],
                      score: Callable[[Any, np.ndarray], np.ndarray], pick_random: Callable[[int], int],
                      execute: Callable[[np.ndarray], tuple[bool, Any]],
                      refine: Callable[[list, int], Any]) -> dict[str, list[tuple[bool, np.ndarray]]]:
    """One trial of the interactive protocol: ``rounds`` rounds, each drawing candidates ``[K, ...]`` by
    ``draw()``; *fixed* executes the one ``model`` scores highest (``score(model, candidates)`` ``[K]``),
    *random* the one at ``pick_random(K)``, *refined* the one the refined model scores highest (the model
    itself until the first failure). After each failure of *refined*, ``refine(observed, round)`` returns the
    model refined on every observation of its failures so far (``execute(action)`` returns the success and
    the observation). Returns each variant's ``(success, action)`` per round. The calls happen in a fixed
    order (draw, score, pick, then fixed, random, refined executed), so a seeded ``draw`` and ``pick_random``
    sharing one generator give the same trial every time."""
    out: dict[str, list[tuple[bool, np.ndarray]]] = {v: [] for v in VARIANTS}
    tuned, observed = model, []
    for r in range(rounds):
        cands = draw()
        picks = {"fixed": cands[int(np.argmax(score(model, cands)))], "random": cands[pick_random(len(cands))]}
        picks["refined"] = picks["fixed"] if tuned is model else cands[int(np.argmax(score(tuned, cands)))]
        for v, a in picks.items():
            success, seen = execute(a)
            out[v].append((bool(success), a))
            if v == "refined" and not success:
                observed.append(seen)
                tuned = refine(observed, r)
    return out


def cumulative(success: np.ndarray) -> list[float]:
    """``1 - prod_{i<=n} (1 - p_i)`` per round from ``[..., trials, rounds]`` successes (``p_i`` over trials)."""
    p = np.asarray(success).mean(-2)
    return (1 - np.cumprod(1 - p, axis=-1)).tolist()
