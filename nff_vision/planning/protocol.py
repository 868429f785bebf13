"""PHYRE's evaluation protocol in the main interpreter: attempts per task and AUCCESS.

Equal to ``phyre.Evaluator`` (checked against it through the bridge in the tests): invalid actions use no
attempt, at most ``MAX_TEST_ATTEMPTS`` valid attempts per task, and

    AUCCESS = sum_k w_k s_k / sum_k w_k,  w_k = ln(k + 1) - ln(k),  k = 1..100,

with s_k the fraction of tasks solved within their first k valid attempts.
"""
from __future__ import annotations

import math
from typing import Iterable, Sequence

MAX_TEST_ATTEMPTS = 100
SOLVED, INVALID, NOT_SOLVED = 1, 0, -1


def is_solved(status: int) -> bool:
    return int(status) > 0  # SOLVED, STABLY_SOLVED and UNSTABLY_SOLVED are positive


def is_invalid(status: int) -> bool:
    return int(status) == INVALID


def attempts_in_order(statuses: Iterable[int]) -> list[int]:
    """The valid attempts of a ranking submitted in order, as an agent may make them: invalid actions use no
    attempt, and submission stops at the first solved one or after ``MAX_TEST_ATTEMPTS`` valid ones.
    ``statuses`` (of the ranked actions) is read lazily, so a generator that simulates them on demand stops
    being simulated there."""
    out: list[int] = []
    for s in statuses:
        if is_invalid(s):
            continue
        out.append(int(s))
        if is_solved(s) or len(out) == MAX_TEST_ATTEMPTS:
            break
    return out


class Evaluator:
    """Logs attempts on ``task_ids`` and computes AUCCESS."""

    def __init__(self, task_ids: Sequence[str]):
        self.task_ids = tuple(task_ids)
        self.attempts = [0] * len(self.task_ids)
        self.solved_at: list[int | None] = [None] * len(self.task_ids)

    def maybe_log_attempt(self, task_index: int, status: int) -> bool:
        """Logs a valid attempt; returns False for an invalid one. Raises past 100 valid attempts."""
        if is_invalid(status):
            return False
        if self.attempts[task_index] >= MAX_TEST_ATTEMPTS:
            raise ValueError(f"task {self.task_ids[task_index]} (index {task_index}) already has "
                             f"{MAX_TEST_ATTEMPTS} valid attempts")
        self.attempts[task_index] += 1
        if self.solved_at[task_index] is None and is_solved(status):
            self.solved_at[task_index] = self.attempts[task_index]
        return True

    def done(self, task_index: int) -> bool:
        """Solved, or out of attempts: nothing more to submit for this task."""
        return self.solved_at[task_index] is not None or self.attempts[task_index] >= MAX_TEST_ATTEMPTS

    def attempts_per_task(self) -> float:
        """Mean valid attempts logged per task: below ``MAX_TEST_ATTEMPTS`` whenever a task was solved, since
        a solved task takes no further attempts (phyre's own Evaluator warns about that; it is the protocol)."""
        return sum(self.attempts) / max(len(self.task_ids), 1)

    def solved_within(self, k: int) -> float:
        return sum(s is not None and s <= k for s in self.solved_at) / max(len(self.task_ids), 1)

    def get_auccess(self, attempts: int = MAX_TEST_ATTEMPTS) -> float:
        num = den = 0.0
        for k in range(1, attempts + 1):
            w = math.log(k + 1) - math.log(k)
            num += w * self.solved_within(k)
            den += w
        return num / den


def logged(task_ids: Sequence[str], logs: Sequence[Sequence[int]]) -> Evaluator:
    """An ``Evaluator`` of ``task_ids`` with each task's valid attempts ``logs[k]`` (statuses, in order) logged."""
    ev = Evaluator(task_ids)
    for k, log in enumerate(logs):
        for s in log:
            ev.maybe_log_attempt(k, s)
    return ev


def auccess_of(task_ids: Sequence[str], logs: Sequence[Sequence[int]]) -> tuple[float, float, float]:
    """AUCCESS, the share solved at the first attempt and the share solved within ``MAX_TEST_ATTEMPTS``, all in
    percent, of the attempt ``logs`` of ``task_ids`` (``logged``)."""
    ev = logged(task_ids, logs)
    return 100 * ev.get_auccess(), 100 * ev.solved_within(1), 100 * ev.solved_within(MAX_TEST_ATTEMPTS)
