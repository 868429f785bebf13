"""The pipeline against known physics: the exact 1/r^2 law, integrated by our solvers, reproduces REBOUND."""
import numpy as np
import torch

from nff_vision.core.dynamics import LearnedSimulator
from nff_vision.core.integrate import IntegratorConfig
from nff_vision.core.metrics import trajectory_metrics
from nff_vision.domains.nbody.data import load_trajectories
from nff_vision.domains.nbody.model import NewtonForce


def test_exact_force_integrated_by_rk4_reproduces_rebound(nbody_data):
    raw = np.load(nbody_data / "train.npz")
    traj = load_trajectories(nbody_data / "train.npz", dtype=torch.float64)
    two_body = torch.as_tensor(raw["n_bodies"] == 2)  # no close encounters possible
    traj = traj.select(two_body.nonzero()[:, 0])
    sim = LearnedSimulator(NewtonForce(), 3, IntegratorConfig("rk4", 0.01))
    with torch.no_grad():
        q, qd = sim.simulate(traj)
    rmse = trajectory_metrics(q, traj.q, traj.valid, traj.length)["rmse"]
    assert rmse.max() < 1e-5
    assert torch.allclose(qd[traj.valid[:, None].expand(-1, 50, -1)], traj.qd[traj.valid[:, None].expand(-1, 50, -1)], atol=1e-5)


def test_newton_force_is_inverse_square_and_obeys_the_third_law():
    r = torch.tensor([0.5, 1.0, 2.0, 4.0], dtype=torch.float64)
    q = torch.zeros(4, 2, 3, dtype=torch.float64)
    q[:, 1, 0] = r
    ctx = {"mass": torch.tensor([[5.0, 0.1]] * 4, dtype=torch.float64), "movable": torch.ones(4, 2)}
    f = NewtonForce()(q, torch.zeros_like(q), ctx)
    assert torch.allclose(-f[:, 1, 0], 5.0 * 0.1 / r ** 2)
    assert torch.allclose(f[:, 0], -f[:, 1])
