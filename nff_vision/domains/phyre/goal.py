"""The analytic scorer: PHYRE's goal relation read from (predicted) object masks, with no learning.

Every ball-tier task has one goal: the green object must touch the blue or purple one (phyre's
``TOUCHING`` relation; ``scripts/studies/phyre_goal_rule.py`` checks this for all 2,500 ball-tier tasks), and a
rollout is solved when they keep touching for 3 s. Given rigid motions of the frame-0 masks, the gap between the two moved masks is
the smallest signed distance from one mask's outline pixels to the other's surface (each mask's signed
distance field moves with it), taken both ways. A candidate's score is the negated worst gap over its
best window of ``window`` consecutive frames: it is ``>= -tolerance`` exactly when the objects are seen
touching in all frames of some window, and otherwise says how close they came.

Planning ranks by ``goal_priority``, not by that margin: beyond touching, a deeper overlap of two predicted
masks says nothing about success (in a prediction it mostly means one mask sinking into the other), so
every candidate that reaches the goal ranks alike by depth and is ordered by how many frames the objects
touch; the others follow, by how close they come. ``scripts/studies/phyre_rank_study.py`` measures both orders.
"""
from __future__ import annotations

import numpy as np
import torch
from scipy import ndimage

from . import contact
from .states import CANVAS, SCENE, MaskBank

GREEN, BLUE, PURPLE = 2, 3, 4
# Chosen on real rollouts of the training tasks (one shard in seven of cross fold 1, 1,740 rollouts) by
# scripts/studies/phyre_goal_rule.py: with these, the rule reproduces phyre's solved label on 99.4 % of them.
TOLERANCE_PX = 2.5  # touching: gap at most this (mask pixels are 1 px; the SDF grid has 4-px cells)
WINDOW = 4  # frames 1 s apart: touching in 4 consecutive frames spans the 3 s phyre asks for


def goal_objects(colors: np.ndarray) -> tuple[int, int]:
    """Indices of the green object and of the blue or purple goal object among colour codes ``[N]``."""
    colors = np.asarray(colors)
    green = np.flatnonzero(colors == GREEN)
    target = np.flatnonzero((colors == BLUE) | (colors == PURPLE))
    if len(green) != 1 or len(target) != 1:
        raise ValueError(f"a ball-tier scene has one green and one blue-or-purple object; colour codes {colors.tolist()} "
                         f"have {len(green)} and {len(target)}")
    return int(green[0]), int(target[0])


def outline(bank: MaskBank, mask_id: int) -> tuple[torch.Tensor, float]:
    """Body-frame outline pixel centres ``[P, 2]`` (scene units) of a bank mask and a pad: a disc is its centre
    padded by its radius."""
    radius = float(bank.radius[mask_id])
    if radius > 0:
        return torch.zeros(1, 2), radius
    rc = bank.coords[bank.coords[:, 0] == mask_id][:, 1:].numpy()
    canvas = np.zeros((CANVAS, CANVAS), bool)
    canvas[rc[:, 0], rc[:, 1]] = True
    r, c = np.nonzero(canvas & ~ndimage.binary_erosion(canvas))
    pts = np.stack([c + 0.5 - CANVAS / 2, r + 0.5 - CANVAS / 2], 1) / SCENE
    return torch.from_numpy(pts).float(), 0.0


def _one_way(bank: MaskBank, a: int, b: int, pos_a, rot_a, pos_b, rot_b) -> torch.Tensor:
    """Smallest signed distance (scene units) from mask ``a``'s outline to mask ``b``'s surface, per pose
    (positions ``[M, 2]``, rotations since frame 0 ``[M]``)."""
    pts, pad = outline(bank, a)
    world = pos_a[:, None] + contact.rotate(pts[None], rot_a.cos()[:, None], rot_a.sin()[:, None])  # [M, P, 2]
    local = contact.rotate(world - pos_b[:, None], rot_b.cos()[:, None], -rot_b.sin()[:, None])
    radius = float(bank.radius[b])
    if radius > 0:
        dist = local.norm(dim=-1) - radius
    else:
        grid = bank.grid_id[b].expand(local.shape[:2])
        dist, _ = contact.grid_sdf(bank.sdf, grid, local)
    return dist.min(1).values - pad


def goal_gap(bank: MaskBank, obj_id: np.ndarray, colors: np.ndarray, com: np.ndarray, rotation: np.ndarray,
             batch: int = 4096) -> np.ndarray:
    """Gap (px, negative when overlapping) between the green and the goal object's moved masks, ``[K, T]``.

    Args:
        bank: the mask bank the ids refer to (frame-0 masks); obj_id: ``[K, N]`` (the two goal objects are
            scene objects, so their ids are the same in every row); colors: ``[N]`` colour codes.
        com: ``[K, T, N, 2]`` centres of mass (px); rotation: ``[K, T, N]`` rad since frame 0.
    """
    i, j = goal_objects(colors)
    a, b = np.unique(obj_id[:, i]), np.unique(obj_id[:, j])
    if len(a) != 1 or len(b) != 1:
        raise ValueError("the goal objects must be the same scene objects in every rollout")
    K, T = rotation.shape[:2]
    pos = torch.from_numpy(np.asarray(com, np.float64) / SCENE).float().reshape(K * T, -1, 2)
    rot = torch.from_numpy(np.asarray(rotation, np.float64)).float().reshape(K * T, -1)
    out = []
    for lo in range(0, K * T, batch):
        s = slice(lo, lo + batch)
        args = pos[s, i], rot[s, i], pos[s, j], rot[s, j]
        g1 = _one_way(bank, int(a[0]), int(b[0]), *args)
        g2 = _one_way(bank, int(b[0]), int(a[0]), args[2], args[3], args[0], args[1])
        out.append(torch.minimum(g1, g2))
    return (torch.cat(out) * SCENE).double().numpy().reshape(K, T)


def goal_score(gap: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """``[K]`` minus the largest gap (px) within the best ``window`` consecutive frames of ``gap`` ``[K, T]``."""
    gap = np.asarray(gap, np.float64)
    w = min(window, gap.shape[1])
    worst = np.stack([gap[:, t:t + w].max(1) for t in range(gap.shape[1] - w + 1)], 1)
    return -worst.min(1)


def goal_reached(gap: np.ndarray, window: int = WINDOW, tolerance: float = TOLERANCE_PX) -> np.ndarray:
    """``[K]`` bool: the goal objects touch in every frame of some ``window`` consecutive frames."""
    return goal_score(gap, window) >= -tolerance


def goal_priority(gap: np.ndarray, window: int = WINDOW, tolerance: float = TOLERANCE_PX) -> np.ndarray:
    """``[K]`` planning order of ``gap`` ``[K, T]`` (higher first): every candidate that ``goal_reached``
    scores in [0, 1), more frames touching first; every other one below 0, by the px its best window stays
    above touching (ties broken by frames touching)."""
    gap = np.asarray(gap, np.float64)
    touching = (gap <= tolerance).sum(1) / (gap.shape[1] + 1)
    excess = np.maximum(-goal_score(gap, window) - tolerance, 0.0)
    return np.where(excess > 0, -1.0 - excess, 0.0) + touching


def ensemble_priority(gaps: np.ndarray, window: int = WINDOW, tolerance: float = TOLERANCE_PX) -> np.ndarray:
    """``[K]`` planning order (higher first) of M models' predicted gap series ``gaps`` ``[M, K, T]``: the
    number of members whose rollout reaches the goal (``goal_reached``), ties broken by the members' mean
    ``goal_priority`` (squashed into [0, 1) so that it never outweighs one vote). A non-finite member
    counts as not reached."""
    gaps = np.asarray(gaps, np.float64)
    with np.errstate(invalid="ignore"):
        votes = sum(goal_reached(g, window, tolerance) for g in gaps)
        mean = np.mean([goal_priority(g, window, tolerance) for g in gaps], 0)
    return votes + np.arctan(np.nan_to_num(mean, nan=-np.inf)) / np.pi + 0.5


def reached_then_classifier(analytic: np.ndarray, probability: np.ndarray) -> np.ndarray:
    """``[K]`` planning order (higher first) from two scores of the same rollouts: the candidates that
    ``goal_priority`` says reach the goal (``analytic >= 0``) first, then every other one; within each group,
    by the classifier's ``probability`` in [0, 1]. A non-finite analytic score (a diverged rollout) stays last."""
    analytic, probability = np.asarray(analytic, np.float64), np.asarray(probability, np.float64)
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(analytic), (analytic >= 0) + probability, analytic)


# PlanConfig.analytic: each maps (gap [K, T], window, tolerance) to [K] scores, higher first
ANALYTIC_ORDERS = {"touching": goal_priority, "margin": lambda gap, window, tolerance: goal_score(gap, window)}
