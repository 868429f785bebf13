"""Does a scorer learned from the NFF's predicted goal-gap series rank PHYRE candidates better than the
touching rule? Reads finished rank studies (``scripts/phyre_rank_study.py``: every candidate's predicted
gap ``[V, T]``, classifier score and real status).

    .venv/bin/python scripts/phyre_learned_rank.py --study runs/g/rank10 runs/g/rank_next10 [--listwise] [--no-clf]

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
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from phyre_rank_study import auccess, percentile  # noqa: E402

from nff_vision.domains.phyre import plan  # noqa: E402
from nff_vision.domains.phyre.goal import TOLERANCE_PX, goal_priority  # noqa: E402
from nff_vision.planning.protocol import attempts_in_order, is_solved  # noqa: E402


def load(dirs):
    out = []
    for d in dirs:
        for f in sorted(Path(d).glob("*.npz")):
            out.append((f.stem.replace("-", ":"), dict(np.load(f))))  # a task with no valid candidate too
    return out


def feats(z, use_clf=True, use_action=False):
    gap, fin = z["gap"], z["finite"]
    g = np.nan_to_num(gap, nan=50, posinf=50, neginf=50)
    g = np.clip(g, 0, 50) / 50
    touch = (gap <= TOLERANCE_PX) & fin[:, None]
    run = np.zeros(len(gap)); cur = np.zeros(len(gap))
    for t in range(touch.shape[1]):
        cur = np.where(touch[:, t], cur + 1, 0)
        run = np.maximum(run, cur)
    first = np.where(touch.any(1), touch.argmax(1), touch.shape[1]) / touch.shape[1]
    prio = np.where(fin, goal_priority(gap), -1e9)
    cols = [g, touch.sum(1)[:, None] / 17, run[:, None] / 17, first[:, None], touch[:, -1:].astype(float),
            g.min(1, keepdims=True), percentile(prio)[:, None], fin[:, None].astype(float)]
    if use_clf:
        c = np.where(np.isfinite(z["score_classifier"]), z["score_classifier"], 0.0)
        cols += [c[:, None], percentile(c)[:, None]]
    if use_action:
        cols.append(z["actions"][:, 2:3])
    return np.concatenate(cols, 1).astype(np.float32)


def fit(X, y, hidden, epochs=400, seed=0):
    torch.manual_seed(seed)
    X, y = torch.from_numpy(X), torch.from_numpy(y.astype(np.float32))
    mu, sd = X.mean(0), X.std(0) + 1e-6
    net = (torch.nn.Linear(X.shape[1], 1) if not hidden else
           torch.nn.Sequential(torch.nn.Linear(X.shape[1], hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, 1)))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2, weight_decay=1e-4)
    pw = ((1 - y.mean()) / y.mean().clamp(min=1e-3)).detach()
    for _ in range(epochs):
        opt.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(net((X - mu) / sd).squeeze(1), y, pos_weight=pw)
        loss.backward()
        opt.step()
    return lambda Z: net((torch.from_numpy(Z) - mu) / sd).squeeze(1).detach().numpy()


def score_orders(items, pred):
    res = {}
    for name in ("touching", "touching, spread 1", "learned", "learned, spread 1"):
        logs = []
        for (task, z), p in zip(items, pred):
            prio = np.where(z["finite"], goal_priority(z["gap"]), -np.inf)
            s = prio if name.startswith("touching") else p
            order = plan.spread_order(s, plan.outcome_summary(z["gap"]), 1.0) if "spread" in name else plan.best_first(s)
            logs.append(attempts_in_order(z["status"][order].tolist()))
        res[name] = auccess([t for t, _ in items], logs)[0]
    return res


def fit_listwise(Xs, ys, hidden, epochs=300, seed=0):
    torch.manual_seed(seed)
    Xall = torch.from_numpy(np.concatenate(Xs))
    mu, sd = Xall.mean(0), Xall.std(0) + 1e-6
    net = (torch.nn.Linear(Xall.shape[1], 1) if not hidden else
           torch.nn.Sequential(torch.nn.Linear(Xall.shape[1], hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, 1)))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2, weight_decay=1e-4)
    data = [((torch.from_numpy(x) - mu) / sd, torch.from_numpy(y)) for x, y in zip(Xs, ys) if y.any()]
    for _ in range(epochs):
        opt.zero_grad()
        loss = 0
        for x, y in data:
            lp = torch.log_softmax(net(x).squeeze(1), 0)
            loss = loss - torch.logsumexp(lp[y], 0)
        (loss / len(data)).backward()
        opt.step()
    return lambda Z: net((torch.from_numpy(Z) - mu) / sd).squeeze(1).detach().numpy()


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
        f = (fit_listwise([F[i] for i in tr], [Y[i] for i in tr], a.hidden) if a.listwise else
             fit(np.concatenate([F[i] for i in tr]), np.concatenate([Y[i] for i in tr]), a.hidden))
        for i in np.flatnonzero(tmpl == tp):
            pred[i] = f(F[i])
    print(len(items), "tasks (leave-one-template-out):", {k: round(v, 2) for k, v in score_orders(items, pred).items()})


if __name__ == "__main__":
    main()
