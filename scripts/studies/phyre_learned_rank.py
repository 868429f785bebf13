"""Does a scorer learned from the NFF's predicted goal-gap series rank PHYRE candidates better than the
touching rule? Reads finished rank studies (``scripts/studies/phyre_rank_study.py``: every candidate's predicted
gap ``[V, T]``, classifier score and real status).

    .venv/bin/python scripts/studies/phyre_learned_rank.py --study runs/g/rank10 runs/g/rank_next10 [--listwise] [--no-clf]

Per candidate: the capped gap series, frames touching, longest touching run, first touching frame,
touching at the end, the smallest gap, the touching rule's within-task percentile, whether the rollout
stayed finite, and (unless ``--no-clf``) the classifier's probability and percentile. A logistic model
(``--hidden H``: an MLP) is fitted leave-one-template-out over the studies' templates, so every task is
scored by a model that never saw its template; ``--listwise`` fits a softmax over each task's candidates
(the log-probability of its solving ones) instead of a class-weighted per-candidate loss. Prints the
AUCCESS of the touching rule and of the learned scores, best-first and spread (``plan.spread_order``, 1.0).
Not in the paper.
"""
import argparse
from pathlib import Path

import numpy as np
import torch

from nff_vision.domains.phyre import plan
from nff_vision.domains.phyre.goal import TOLERANCE_PX, goal_priority
from nff_vision.planning.protocol import attempts_in_order, auccess_of, is_solved
from nff_vision.planning.rankers import percentile


def load(dirs: list[str]) -> list[tuple[str, dict]]:
    """(task, study record) of every task of the study directories, those without a valid candidate too."""
    out = []
    for d in dirs:
        files = sorted(Path(d).glob("*.npz"))
        if not files:
            raise SystemExit(f"{d} holds no study files (*.npz); run scripts/studies/phyre_rank_study.py --out {d} first")
        for f in files:
            try:
                out.append((f.stem.replace("-", ":"), dict(np.load(f))))
            except (OSError, ValueError) as e:
                raise SystemExit(f"study file {f} is corrupt ({type(e).__name__}: {e}); delete it and rerun "
                                 "the study to redo that task") from None
    return out


def feats(z: dict, use_clf: bool = True) -> np.ndarray:
    """``[V, F]`` features of a study task's candidates (see the module docstring)."""
    gap, fin = z["gap"], z["finite"]
    T = gap.shape[1]
    g = np.clip(np.nan_to_num(gap, nan=50, posinf=50, neginf=50), 0, 50) / 50
    touch = (gap <= TOLERANCE_PX) & fin[:, None]
    run, cur = np.zeros(len(gap)), np.zeros(len(gap))
    for t in range(T):  # longest run of touching frames
        cur = np.where(touch[:, t], cur + 1, 0)
        run = np.maximum(run, cur)
    first = np.where(touch.any(1), touch.argmax(1), T) / T
    prio = np.where(fin, goal_priority(gap), -1e9)
    cols = [g, touch.sum(1)[:, None] / T, run[:, None] / T, first[:, None], touch[:, -1:].astype(float),
            g.min(1, keepdims=True), percentile(prio)[:, None], fin[:, None].astype(float)]
    if use_clf:
        c = np.where(np.isfinite(z["score_classifier"]), z["score_classifier"], 0.0)
        cols += [c[:, None], percentile(c)[:, None]]
    return np.concatenate(cols, 1).astype(np.float32)


def fit(Xs: list[np.ndarray], ys: list[np.ndarray], hidden: int, listwise: bool, seed: int = 0):
    """A scorer fitted on tasks' features ``Xs`` and labels ``ys``: class-weighted BCE per candidate, or with
    ``listwise`` the log-probability of each task's solving candidates under a softmax over its candidates."""
    torch.manual_seed(seed)
    X = torch.from_numpy(np.concatenate(Xs))
    mu, sd = X.mean(0), X.std(0) + 1e-6
    net = (torch.nn.Linear(X.shape[1], 1) if not hidden else
           torch.nn.Sequential(torch.nn.Linear(X.shape[1], hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, 1)))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2, weight_decay=1e-4)
    score = lambda Z: net((Z - mu) / sd).squeeze(1)  # noqa: E731
    if listwise:
        tasks = [(torch.from_numpy(x), torch.from_numpy(y)) for x, y in zip(Xs, ys) if y.any()]
        def loss_fn():
            return -sum(torch.logsumexp(torch.log_softmax(score(x), 0)[y], 0) for x, y in tasks) / len(tasks)
        epochs = 300
    else:
        y = torch.from_numpy(np.concatenate(ys).astype(np.float32))
        pw = ((1 - y.mean()) / y.mean().clamp(min=1e-3)).detach()
        def loss_fn():
            return torch.nn.functional.binary_cross_entropy_with_logits(score(X), y, pos_weight=pw)
        epochs = 400
    for _ in range(epochs):
        opt.zero_grad()
        loss_fn().backward()
        opt.step()
    return lambda Z: score(torch.from_numpy(Z)).detach().numpy()


def score_orders(items: list, pred: list[np.ndarray]) -> dict[str, float]:
    """AUCCESS of the touching rule and of the learned scores ``pred``, best-first and spread 1.0."""
    res = {}
    for name in ("touching", "touching, spread 1", "learned", "learned, spread 1"):
        logs = []
        for (task, z), p in zip(items, pred):
            s = np.where(z["finite"], goal_priority(z["gap"]), -np.inf) if name.startswith("touching") else p
            order = (plan.spread_order(s, plan.outcome_summary(z["gap"]), 1.0) if "spread" in name
                     else plan.best_first(s))
            logs.append(attempts_in_order(z["status"][order].tolist()))
        res[name] = auccess_of([t for t, _ in items], logs)[0]
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--study", nargs="+", required=True)
    ap.add_argument("--hidden", type=int, default=0)
    ap.add_argument("--no-clf", action="store_true")
    ap.add_argument("--listwise", action="store_true")
    a = ap.parse_args()
    items = load(a.study)
    F = [feats(z, not a.no_clf) for _, z in items]
    Y = [np.array([is_solved(s) for s in z["status"]]) for _, z in items]
    tmpl = np.array([t.split(":")[0] for t, _ in items])
    pred = [None] * len(items)
    for tp in sorted(set(tmpl)):
        tr = [i for i in range(len(items)) if tmpl[i] != tp]
        f = fit([F[i] for i in tr], [Y[i] for i in tr], a.hidden, a.listwise)
        for i in np.flatnonzero(tmpl == tp):
            pred[i] = f(F[i])
    print(len(items), "tasks (leave-one-template-out):", {k: round(v, 2) for k, v in score_orders(items, pred).items()})


if __name__ == "__main__":
    main()
