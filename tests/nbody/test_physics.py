"""The pipeline against known physics: the exact 1/r^2 law, integrated by our solvers, reproduces REBOUND."""
import dataclasses

import numpy as np
import pytest
import torch

from nff_vision.core.augment import get_augment, random_rotations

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


def test_distance_pair_features_are_the_separation_and_its_direction():
    from nff_vision.core.registry import create_model
    from nff_vision.domains.nbody.model import pair_features

    rel = torch.tensor([[3.0, 0.0, 4.0], [0.0, -2.0, 0.0]])
    f = pair_features(rel, "distance")
    torch.testing.assert_close(f[:, :3], rel)
    torch.testing.assert_close(f[:, 3], torch.tensor([5.0, 2.0]))
    torch.testing.assert_close(f[:, 4:], torch.tensor([[0.6, 0.0, 0.8], [0.0, -1.0, 0.0]]))
    assert torch.equal(pair_features(rel, "relative"), rel)  # the paper's input, the default
    model = create_model("nbody_nff", {"hidden": 16, "pair_features": "distance"})
    assert model.force.field.trunk[0].in_features == 8  # receiver mass + 7


def test_inverse_pair_features_add_the_inverse_distance_and_the_inverse_square_direction():
    from nff_vision.core.registry import create_model
    from nff_vision.domains.nbody.model import INVERSE_MIN_R, pair_features

    rel = torch.tensor([[3.0, 0.0, 4.0], [0.0, -0.5, 0.0], [0.0, 0.0, 0.0]])
    f = pair_features(rel, "inverse")
    torch.testing.assert_close(f[:2, :7], pair_features(rel[:2], "distance"))
    torch.testing.assert_close(f[:2, 7], torch.tensor([0.2, 2.0]))
    # (x_q - x_s) / r^3: Newton's pull per unit G m_s, pointing from the source to the receiver
    torch.testing.assert_close(f[:2, 8:], torch.tensor([[3 / 125, 0.0, 4 / 125], [0.0, -4.0, 0.0]]))
    assert torch.isfinite(f).all() and f[2, 7] == 1 / INVERSE_MIN_R  # coincident bodies stay finite
    model = create_model("nbody_nff", {"hidden": 16, "pair_features": "inverse"})
    assert model.force.field.trunk[0].in_features == 12  # receiver mass + 11
    from nff_vision.domains.nbody.model import NBodyNFFConfig, not_in_paper  # how cards and tables name it

    assert not_in_paper(dataclasses.asdict(NBodyNFFConfig())) == []
    assert not_in_paper({"pair_features": "inverse", "source_scaled": True}) == [
        "inverse pair features", "branch scaled by the source mass"]


def test_source_scaled_field_feels_no_massless_source():
    from nff_vision.core.registry import create_model

    torch.manual_seed(0)
    model = create_model("nbody_nff", {"hidden": 16, "source_scaled": True, "output": "field"})
    q = torch.randn(2, 3, 3)
    ctx = {"mass": torch.tensor([[5.0, 0.1, 0.0]] * 2), "movable": torch.ones(2, 3)}
    alone = {"mass": ctx["mass"][:, :2], "movable": ctx["movable"][:, :2]}
    with torch.no_grad():
        f = model.force(q, torch.zeros_like(q), ctx)
        f2 = model.force(q[:, :2], torch.zeros_like(q[:, :2]), alone)
        prepared = model.force(q, torch.zeros_like(q), model.force.prepare(ctx))
    torch.testing.assert_close(f[:, :2], f2)  # the third body has no mass: it pulls nothing
    torch.testing.assert_close(prepared, f)  # the branch computed once per rollout gives the same force
    with pytest.raises(ValueError, match="source_scaled"):
        create_model("nbody_nff", {"operator": "mlp", "source_scaled": True})


def test_branch_computed_once_per_rollout_changes_no_force_or_gradient(nbody_data):
    from nff_vision.core.registry import create_model

    torch.manual_seed(0)
    model = create_model("nbody_nff", {"hidden": 32, "integrator": {"method": "verlet", "step_size": 0.1}})
    traj = load_trajectories(nbody_data / "train.npz").select(slice(0, 6))
    calls = []
    model.force.field.branch.register_forward_hook(lambda *_: calls.append(1))
    runs = []
    for cached in (True, False):
        model.zero_grad()
        if not cached:  # the plain path: the branch inside every force evaluation
            model.force.prepare = lambda ctx: ctx
        calls.clear()
        q, qd = model.simulate(traj, frames=5)
        (q.square().sum() + qd.square().sum()).backward()
        runs.append((q, [p.grad.clone() for p in model.parameters()], len(calls)))
    (q1, g1, n1), (q2, g2, n2) = runs
    assert (n1, n2) == (1, 5)  # verlet: one force evaluation per frame
    torch.testing.assert_close(q1, q2)
    for a, b in zip(g1, g2):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


def test_rotated_segments_are_still_rebound_trajectories(nbody_data):
    """The ``rotate`` augmentation keeps physics: the exact law integrated from a rotated start reproduces
    the rotated REBOUND trajectory, and the rotations differ per segment and per seed."""
    raw = np.load(nbody_data / "train.npz")
    traj = load_trajectories(nbody_data / "train.npz", dtype=torch.float64)
    traj = traj.select(torch.as_tensor(raw["n_bodies"] == 2).nonzero()[:, 0])
    turned = get_augment("rotate")(traj, torch.Generator().manual_seed(0))
    assert not torch.allclose(turned.q, traj.q)
    d = lambda x: (x[:, :, 0] - x[:, :, 1]).norm(dim=-1)  # noqa: E731 - separations are unchanged
    assert torch.allclose(d(turned.q), d(traj.q), atol=1e-5)
    sim = LearnedSimulator(NewtonForce(), 3, IntegratorConfig("rk4", 0.01))
    with torch.no_grad():
        q, _ = sim.simulate(turned)
    assert trajectory_metrics(q, turned.q, turned.valid, turned.length)["rmse"].max() < 1e-4
    again = get_augment("rotate")(traj, torch.Generator().manual_seed(0))
    other = get_augment("rotate")(traj, torch.Generator().manual_seed(1))
    assert torch.equal(again.q, turned.q) and not torch.allclose(other.q, turned.q)
    rot = random_rotations(500, 3, torch.Generator().manual_seed(2))
    assert torch.allclose(torch.linalg.det(rot), torch.ones(500), atol=1e-5)
    assert rot.mean(0).abs().max() < 0.1  # Haar: no preferred direction


def test_unknown_augmentation_is_named():
    with pytest.raises(KeyError, match="train.augment='shear' is not a registered augmentation; known: .*rotate"):
        get_augment("shear")


def test_field_output_is_force_per_unit_receiver_mass():
    from nff_vision.core.registry import create_model

    torch.manual_seed(0)
    force_model = create_model("nbody_nff", {"hidden": 16})
    field_model = create_model("nbody_nff", {"hidden": 16, "output": "field"})
    field_model.load_state_dict(force_model.state_dict())  # same weights, only the reading differs
    q = torch.randn(3, 4, 3)
    ctx = {"mass": torch.tensor([[5.0, 0.05, 0.1, 0.15]] * 3), "movable": torch.ones(3, 4)}
    f_force = force_model.force(q, torch.zeros_like(q), ctx)
    f_field = field_model.force(q, torch.zeros_like(q), ctx)
    torch.testing.assert_close(f_field, f_force * ctx["mass"][..., None])
    # so under dv/dt = F / m a field model's acceleration is the network's output itself
    with pytest.raises(ValueError, match="output must be 'force' or 'field'"):
        create_model("nbody_nff", {"output": "acceleration"})
    with pytest.raises(ValueError, match="newton3 needs output='force'"):
        create_model("nbody_nff", {"output": "field", "newton3": True})


def test_mixed_force_splits_the_pairs_between_two_laws():
    from nff_vision.core.registry import create_model
    from nff_vision.domains.nbody.model import MixedForce, central_pairs, interaction_mask

    torch.manual_seed(0)
    learned = create_model("nbody_nff", {"hidden": 16}).force
    q = torch.randn(2, 4, 3)
    qd = torch.zeros_like(q)
    ctx = {"mass": torch.tensor([[0.05, 5.0, 0.1, 0.15], [4.0, 0.1, 0.07, 0.0]]),
           "movable": torch.tensor([[1.0, 1, 1, 1], [1, 1, 1, 0]])}  # scene 2: one padded slot
    newton = NewtonForce()
    torch.testing.assert_close(MixedForce(newton, newton, central_pairs)(q, qd, ctx), newton(q, qd, ctx))
    everything = lambda c: torch.ones(2, 4, 4, dtype=torch.bool)  # noqa: E731
    torch.testing.assert_close(MixedForce(learned, newton, everything)(q, qd, ctx), learned(q, qd, ctx))
    # the learned law summed over the central pairs and over the others is the whole law (its bias b once)
    central = central_pairs(ctx)
    assert central[0, 1, 3] and central[0, 3, 1] and not central[0, 2, 3] and central[1, 0, 2]
    real = interaction_mask(ctx["movable"] > 0)
    prepared = MixedForce(learned, newton, everything).prepare(ctx)
    split = (learned(q, qd, {**prepared, "pairs": central & real})
             + learned(q, qd, {**prepared, "pairs": ~central & real}) - learned.field.out.bias)
    torch.testing.assert_close(split, learned(q, qd, prepared))
    with pytest.raises(ValueError, match="must not need prepare"):
        MixedForce(newton, learned, central_pairs)


def test_exact_force_with_a_step_size_per_trajectory_reproduces_rebound(nbody_data):
    """The adaptive integrator with every trajectory on its own steps (norm ``own``; the simulator hands it
    the force of a subset of trajectories) integrates the exact law as REBOUND does, close encounters
    included, and each trajectory's rollout is the one it gets alone."""
    traj = load_trajectories(nbody_data / "train.npz", dtype=torch.float64)
    sim = LearnedSimulator(NewtonForce(), 3, IntegratorConfig("adaptive", tol=1e-9, norm="own"))
    with torch.no_grad():
        q, _ = sim.simulate(traj)
        alone, _ = sim.simulate(traj.select(torch.tensor([5])))
    rmse = trajectory_metrics(q, traj.q, traj.valid, traj.length)["rmse"]
    assert rmse.max() < 1e-4, float(rmse.max())
    assert torch.allclose(q[5:6], alone, atol=1e-9)
