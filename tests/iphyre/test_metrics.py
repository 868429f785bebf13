"""Table 1 counted the official code's way (``api.official_metrics``) against our count (``api.metrics``), on
real plays of the pymunk games."""
import math

import pytest
import torch

from nff_vision.domains.iphyre.api import metrics, official_metrics
from nff_vision.domains.iphyre.data import stack, to_trajectories
from nff_vision.domains.iphyre.simulate import play


@pytest.fixture(scope="module")
def plays():
    """``support`` (a ball on two removable blocks) and ``seesaw`` (a ball on a bar that tips both ways)."""
    return to_trajectories(stack([play("support", [1.0, 2.0]), play("seesaw", [0.5, 0.5]), play("support", [0.0, 0.0])]))


def counted(traj) -> torch.Tensor:
    """``[S, T, N]`` the entries both counts take: moving objects over each play's recorded frames."""
    frames = torch.arange(traj.n_frames)[None, :, None] < traj.length[:, None, None]
    return frames & ((traj.ctx["dynamic"] > 0) & traj.valid)[:, None]


def test_a_perfect_rollout_scores_zero_error_and_r_one(plays):
    res = official_metrics(plays.q.clone(), plays)
    assert res["n"] == 3 and res["nan"] == 0
    assert res["rmse"] == 0.0 and res["pce"] == 0.0
    assert res["r"] == pytest.approx(1.0, abs=1e-6)


def test_every_entry_counts_three_channels_where_ours_counts_two(plays):
    pred = plays.q.clone()
    pred[..., 0] += 0.01  # every centre 6 px right; no moving one is within 6 px of the canvas's sides
    x = plays.q[..., 0][counted(plays)]
    assert ((x > 0.02) & (x < 0.98)).all()
    assert official_metrics(pred, plays)["rmse"] == pytest.approx(0.01 / math.sqrt(3), rel=1e-6)
    assert metrics(pred, plays)["rmse"] == pytest.approx(0.01 / math.sqrt(2), rel=1e-5)


def test_a_runaway_rollout_costs_at_most_one_canvas(plays):
    pred = plays.q.clone()
    pred[..., 1] += 10.0  # every object ten canvases below: clipped to the canvas's bottom edge
    t = plays.q[..., 1].double().clamp(0, 1)
    m = counted(plays).double()
    expect = (((1 - t) ** 2 * m).sum((1, 2)) / (3 * m.sum((1, 2)))).sqrt().mean()
    res = official_metrics(pred, plays)
    assert res["rmse"] == pytest.approx(float(expect), rel=1e-6)
    assert res["rmse"] < 1.0 < metrics(pred, plays)["rmse"]


def test_balls_angles_do_not_count_and_bars_negative_angles_count_as_zero(plays):
    ball = plays.ctx["ball"] > 0.5
    bar = (plays.ctx["dynamic"] > 0) & ~ball & plays.valid
    assert bar[1].any() and not bar[0].any(), "seesaw has a moving bar, support none"
    spun = plays.q.clone()
    spun[..., 2] += torch.where(ball, 0.05, 0.0)[:, None]
    assert official_metrics(spun, plays)["rmse"] == 0.0
    tilted = plays.q.clone()
    tilted[..., 2] += torch.where(bar, 0.01, 0.0)[:, None]  # 0.1 rad more: θ/10 moves by 0.01
    t = plays.q[1, : plays.length[1], :, 2].double()[:, bar[1]]
    assert (t < -0.01).any() and (t > 0).any(), "the seesaw tips both ways"
    sq = ((t + 0.01).clamp(0, 1) - t.clamp(0, 1)) ** 2  # where it stays below -0.01 nothing counts
    n = counted(plays)[1].sum()
    res = official_metrics(tilted, plays)
    assert res["rmse"] == pytest.approx(float((sq.sum() / (3 * n)).sqrt()) / 3, rel=1e-5)  # one play in three
    assert float(sq.sum()) < 0.01 ** 2 * t.numel()


def test_nan_plays_are_counted_and_left_out(plays):
    pred = plays.q.clone()
    pred[0, 5, 0, 0] = float("nan")
    res = official_metrics(pred, plays)
    assert res["nan"] == 1 and res["n"] == 2 and res["rmse"] == 0.0
