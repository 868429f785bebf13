"""The trajectory container's own physics: the constant-velocity baseline every domain reports."""
import torch

from nff_vision.core.data import Trajectories


def test_constant_velocity_carries_each_body_on_at_its_first_velocity():
    q = torch.tensor([[[[0.0, 1.0]], [[9.0, 9.0]], [[9.0, 9.0]]]])  # [S=1, T=3, N=1, D=2]; later frames ignored
    qd = torch.tensor([[[[2.0, -0.5]], [[0.0, 0.0]], [[0.0, 0.0]]]])
    traj = Trajectories(q, qd, torch.tensor([3]), torch.ones(1, 1, dtype=torch.bool), 0.25)
    pred = traj.constant_velocity()
    assert pred.shape == q.shape
    # x = x0 + v t at t = 0, 0.25, 0.5
    assert torch.allclose(pred[0, :, 0], torch.tensor([[0.0, 1.0], [0.5, 0.875], [1.0, 0.75]]))
