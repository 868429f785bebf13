"""The comparison models behind the core's Simulator interface: shapes, padding, symmetry, time direction."""
import math

import pytest
import torch
from torch import nn

from nff_vision.baselines import DISCRETE, ODE
from nff_vision.core.dynamics import DiscreteSimulator
from nff_vision.core.force_field import PairMLPField
from nff_vision.core.registry import create_model

SMALL = {"hidden": 32, "layers": 2}


def scene(B=2, N=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    q, qd = torch.randn(B, N, 3, generator=g) * 2, torch.randn(B, N, 3, generator=g) * 0.5
    mass = torch.rand(B, N, generator=g) + 0.1
    movable = torch.ones(B, N)
    movable[1, -1] = 0.0  # scene 1 has one padding slot
    return q, qd, {"mass": mass, "movable": movable}


def rollout(model, q, qd, ctx, frames=6, dt=0.1):
    with torch.no_grad():
        return model.rollout(q, qd, ctx, torch.arange(frames, dtype=torch.float32) * dt)


@pytest.mark.parametrize("name", DISCRETE + ODE)
def test_baseline_rolls_out_and_ignores_padding(name):
    torch.manual_seed(0)
    model = create_model(name, SMALL)
    q, qd, ctx = scene()
    qs, qds = rollout(model, q, qd, ctx)
    assert qs.shape == qds.shape == (2, 6, 4, 3) and torch.isfinite(qs).all()
    assert torch.equal(qs[1, :, -1], q[1, -1].expand(6, 3))  # padding stays where it was
    assert not torch.allclose(qs[0, -1], q[0])  # real objects move
    q2 = q.clone()
    q2[1, -1] += 10.0  # moving the padding slot changes nothing for the real objects
    assert torch.allclose(rollout(model, q2, qd, ctx)[0][1, :, :-1], qs[1, :, :-1], atol=1e-6)


def random_rotation(seed=1):
    a = torch.randn(3, 3, generator=torch.Generator().manual_seed(seed))
    r, _ = torch.linalg.qr(a)
    return r


@pytest.mark.parametrize("name", ["egnn", "segno"])
def test_equivariant_models_commute_with_rotations_and_translations(name):
    torch.manual_seed(0)
    model = create_model(name, SMALL)
    q, qd, ctx = scene()
    R, shift = random_rotation(), torch.tensor([3.0, -1.0, 2.0])
    a, _ = rollout(model, q, qd, ctx, frames=5)
    b, _ = rollout(model, q @ R.T + shift, qd @ R.T, ctx, frames=5)
    assert not torch.allclose(a[:, -1], q)  # something happened
    assert torch.allclose(b, a @ R.T + shift, atol=1e-4), float((b - (a @ R.T + shift)).abs().max())


def test_non_equivariant_baseline_is_not_rotation_invariant():
    torch.manual_seed(0)
    model = create_model("gcn", SMALL)
    q, qd, ctx = scene()
    R = random_rotation()
    a, _ = rollout(model, q, qd, ctx)
    b, _ = rollout(model, q @ R.T, qd @ R.T, ctx)
    assert not torch.allclose(b, a @ R.T, atol=1e-3)  # the symmetry test above has teeth


class ConstantVelocity(nn.Module):
    def forward(self, q, qd, ctx, h):
        return q + h * qd, qd


def test_discrete_simulator_substeps_hit_frames_and_refuse_backward_time():
    sim = DiscreteSimulator(ConstantVelocity(), dims=3, substeps=4)
    q, qd, ctx = scene()
    times = torch.arange(5, dtype=torch.float32) * 0.1
    qs, _ = sim.rollout(q, qd, ctx, times)
    expect = q[:, None] + times[None, :, None, None] * qd[:, None] * ctx["movable"][:, None, :, None]
    assert torch.allclose(qs, expect, atol=1e-6) and sim.last_nfe == 16
    with pytest.raises(ValueError, match="only steps forward"):
        sim.rollout(q, qd, ctx, times.flip(0))
    with pytest.raises(ValueError, match="evenly spaced"):
        sim.rollout(q, qd, ctx, torch.tensor([0.0, 0.1, 0.3]))


def test_pair_mlp_field_equals_a_loop_over_pairs():
    torch.manual_seed(0)
    f = PairMLPField(branch_in=2, trunk_in=3, out_dim=2, hidden=16, layers=3)
    B, N = 2, 4
    src, pair = torch.randn(B, N, 2), torch.randn(B, N, N, 3)
    mask = torch.rand(B, N, N) > 0.4
    out = f(src, pair, mask)
    ref = torch.zeros(B, N, 2)
    for b in range(B):
        for q in range(N):
            for s in range(N):
                if mask[b, q, s]:
                    ref[b, q] += f.net(torch.cat([src[b, s], pair[b, q, s]]))
    assert torch.allclose(out, ref, atol=1e-5)


def test_baseline_configs_fail_loudly():
    with pytest.raises(KeyError, match="valid keys"):
        create_model("slotformer", {"hiden": 3})
    with pytest.raises(ValueError, match="divisible"):
        create_model("slotformer", {"d_model": 30, "heads": 4})
    with pytest.raises(ValueError, match="operator"):
        create_model("nbody_nff", {"operator": "cnn"})
    with pytest.raises(KeyError, match="ctx"):
        q, qd, ctx = scene()
        create_model("gcn", {"node_ctx": ["charge"], **SMALL}).rollout(q, qd, ctx, torch.tensor([0.0, 0.1]))


def test_graph_fields_read_pair_codes_and_the_time_of_removal():
    from nff_vision.baselines.graph import field, pairs

    bond = torch.tensor([[[0, 1, 2], [1, 0, 0], [2, 0, 0]]])
    assert torch.equal(field({"bond": bond}, "bond=2"), bond == 2)
    ctx = {"elim_time": torch.tensor([[math.inf, 0.5, -math.inf]]), "t0": torch.zeros(1), "t": torch.tensor(0.3)}
    assert field(ctx, "present").tolist() == [[True, True, False]]  # padding (-inf) never exists
    later = {**ctx, "t": torch.tensor(0.6)}
    assert field(later, "present").tolist() == [[True, False, False]]  # removed at 0.5
    assert len(pairs(later, "present", torch.zeros(1, 3, 2))[0]) == 0  # one object left: no pair
    b, i, j = pairs({**ctx, "movable": torch.tensor([[1.0, 0.0, 0.0]])}, "present", torch.zeros(1, 3, 2), "movable")
    assert (i.tolist(), j.tolist()) == ([0], [1])  # only the movable object receives
    with pytest.raises(KeyError, match=r"'present' needs ctx \['t'\]"):
        field({"elim_time": ctx["elim_time"], "t0": ctx["t0"]}, "present")


def test_options_a_model_does_not_read_are_refused():
    with pytest.raises(ValueError, match="gcn does not support"):
        create_model("gcn", {**SMALL, "edge_ctx": ["bond=1"]})
    with pytest.raises(ValueError, match="node_q, edge_ctx and receivers do not apply"):
        create_model("slotformer", {**SMALL, "node_q": [2]})
    with pytest.raises(ValueError, match="outside 0..2"):
        create_model("interaction_network", {**SMALL, "node_q": [3]})


def test_discrete_simulator_passes_the_time_of_each_stepped_state():
    seen = []

    class Clock(nn.Module):
        uses_time = True

        def forward(self, q, qd, ctx, h):
            seen.append(float(ctx["t"]))
            return q + h * qd, qd

    q = torch.zeros(1, 1, 2)
    DiscreteSimulator(Clock(), 2, substeps=2).rollout(q, q + 1, {}, torch.tensor([1.0, 1.5, 2.0]))
    assert seen == pytest.approx([1.0, 1.25, 1.5, 1.75])
