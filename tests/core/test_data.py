"""The trajectory container: the constant-velocity baseline every domain reports, and training windows."""
import pytest
import torch

from nff_vision.core.data import Trajectories, Windows, segments


def test_constant_velocity_carries_each_body_on_at_its_first_velocity():
    q = torch.tensor([[[[0.0, 1.0]], [[9.0, 9.0]], [[9.0, 9.0]]]])  # [S=1, T=3, N=1, D=2]; later frames ignored
    qd = torch.tensor([[[[2.0, -0.5]], [[0.0, 0.0]], [[0.0, 0.0]]]])
    traj = Trajectories(q, qd, torch.tensor([3]), torch.ones(1, 1, dtype=torch.bool), 0.25)
    pred = traj.constant_velocity()
    assert pred.shape == q.shape
    # x = x0 + v t at t = 0, 0.25, 0.5
    assert torch.allclose(pred[0, :, 0], torch.tensor([[0.0, 1.0], [0.5, 0.875], [1.0, 0.75]]))


def ramp(S: int = 3, T: int = 9, N: int = 2) -> Trajectories:
    """Trajectories whose q is (trajectory, frame, object) in readable numbers, lengths 9, 6 and 4."""
    q = (torch.arange(S)[:, None, None] * 100 + torch.arange(T)[None, :, None] * 10
         + torch.arange(N)[None, None, :]).float()[..., None]
    ctx = {"t0": torch.tensor([0.0, 1.0, 2.0]), "id": torch.tensor([7, 8, 9])}
    return Trajectories(q, -q, torch.tensor([9, 6, 4]), torch.ones(S, N, dtype=torch.bool), 0.5, ctx)


def test_windows_are_the_valid_frames_of_each_trajectory_cut_on_demand():
    w = Windows(ramp(), frames=3, stride=2)
    # starts 0, 2, 4, 6 fit length 9; 0, 2 fit 6; 0 fits 4 (a window never runs into padding)
    assert w.source.tolist() == [0, 0, 0, 0, 1, 1, 2] and w.start.tolist() == [0, 2, 4, 6, 0, 2, 0]
    b = w.select(torch.tensor([5, 3]))
    assert b.q[:, :, 0, 0].tolist() == [[120, 130, 140], [60, 70, 80]]  # trajectory 1 from frame 2; 0 from 6
    assert torch.equal(b.qd, -b.q) and b.length.tolist() == [3, 3]
    assert b.ctx["id"].tolist() == [8, 7]
    assert b.ctx["t0"].tolist() == [1.0 + 2 * 0.5, 0.0 + 6 * 0.5]  # moved to each window's first frame
    assert w.ctx["id"].tolist() == [7, 7, 7, 7, 8, 8, 9] and sorted(w.ctx) == ["id", "t0"]


def test_segments_gather_every_window():
    traj = ramp()
    seg, w = segments(traj, 4), Windows(traj, 4)
    assert len(seg) == len(w) == (9 - 4 + 1) + (6 - 4 + 1) + (4 - 4 + 1)
    last = w.select(torch.tensor([len(w) - 1]))
    assert torch.equal(seg.q[-1:], last.q) and seg.q[-1, :, 1, 0].tolist() == [201, 211, 221, 231]


def test_windows_refuse_segments_longer_than_the_data():
    with pytest.raises(ValueError, match="fewer than the segment length 10"):
        Windows(ramp(), frames=10)
    with pytest.raises(ValueError, match="at least 2 frames"):
        Windows(ramp(), frames=1)


def test_every_kth_frame_keeps_the_frames_within_each_length():
    traj = ramp()  # lengths 9, 6, 4, dt 0.5
    thin = traj.every(3)  # frames 0, 3, 6
    assert thin.q[0, :, 0, 0].tolist() == [0, 30, 60] and torch.equal(thin.qd, -thin.q)
    assert thin.length.tolist() == [3, 2, 2] and thin.dt == 1.5  # frames 0-8: 0, 3, 6; 0-5: 0, 3; 0-3: 0, 3
    assert thin.ctx["id"].tolist() == [7, 8, 9] and traj.every(1) is traj
    empty = Trajectories(traj.q, traj.qd, torch.tensor([0, 1, 6]), traj.valid, 0.5)
    assert empty.every(3).length.tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="positive integer, got 0"):
        traj.every(0)
