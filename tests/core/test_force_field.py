import pytest
import torch

from nff_vision.config import apply_overrides, from_dict
from nff_vision.core.force_field import DeepONetField
from nff_vision.core.integrate import IntegratorConfig
from nff_vision.domains.nbody.model import NBodyNFFConfig


def test_pair_gather_equals_a_loop_over_pairs():
    torch.manual_seed(0)
    B, N, Fb, Fp = 3, 4, 2, 5
    field = DeepONetField(Fb, Fp, 3, hidden=16, layers=3)
    src, pair = torch.randn(B, N, Fb), torch.randn(B, N, N, Fp)
    mask = torch.rand(B, N, N) > 0.4
    got = field(src, pair, mask)
    for b in range(B):
        for q in range(N):
            acc = torch.zeros(16)
            for s in range(N):
                if mask[b, q, s]:
                    acc += field.branch(src[b, s]) * field.trunk(pair[b, q, s])
            assert torch.allclose(got[b, q], field.out(acc), atol=1e-5)


def test_branch_runs_once_per_object_and_trunk_once_per_pair():
    field = DeepONetField(1, 4, 3, hidden=8)
    seen = {}
    field.branch.register_forward_hook(lambda m, i, o: seen.__setitem__("branch", i[0].shape[:-1].numel()))
    field.trunk.register_forward_hook(lambda m, i, o: seen.__setitem__("trunk", i[0].shape[0]))
    mask = torch.ones(2, 5, 5, dtype=torch.bool) & ~torch.eye(5, dtype=torch.bool)
    field(torch.randn(2, 5, 1), torch.randn(2, 5, 5, 4), mask)
    assert seen == {"branch": 10, "trunk": 40}


def test_configs_fail_loudly_on_unknown_keys():
    with pytest.raises(KeyError, match="hiden"):
        from_dict(NBodyNFFConfig, {"hiden": 3})
    cfg = from_dict(NBodyNFFConfig, {"integrator": {"method": "rk4", "step_size": 0.1}})
    assert isinstance(cfg.integrator, IntegratorConfig) and cfg.integrator.method == "rk4"
    assert apply_overrides(cfg, ["integrator.step_size=0.05", "hidden=32"]).hidden == 32
    with pytest.raises(KeyError, match="stepsize"):
        apply_overrides(cfg, ["integrator.stepsize=0.05"])


def test_antisymmetric_field_obeys_the_third_law_and_conserves_momentum():
    from nff_vision.core.dynamics import LearnedSimulator
    from nff_vision.domains.nbody.model import NBodyForce

    torch.manual_seed(0)
    B, N = 4, 5
    field = DeepONetField(2, 3, 3, hidden=16, antisymmetric=True)
    valid = torch.rand(B, N) > 0.2
    mask = valid[:, :, None] & valid[:, None, :] & ~torch.eye(N, dtype=torch.bool)
    f = field(torch.randn(B, N, 2), torch.randn(B, N, N, 3), mask)
    assert torch.allclose(f.sum(1), torch.zeros(B, 3), atol=1e-5)  # internal forces cancel
    with pytest.raises(ValueError, match="symmetric"):
        field(torch.randn(B, N, 2), torch.randn(B, N, N, 3), mask & (torch.rand(B, N, N) > 0.5))
    # a rollout of the N-body model keeps total momentum fixed
    sim = LearnedSimulator(NBodyForce(hidden=16, newton3=True), 3, IntegratorConfig("rk4", 0.05))
    q0, v0 = torch.randn(2, 4, 3), torch.randn(2, 4, 3)
    ctx = {"mass": torch.rand(2, 4) + 0.1, "movable": torch.ones(2, 4)}
    with torch.no_grad():
        _, v = sim.rollout(q0, v0, ctx, torch.linspace(0, 1, 6))
    p = (ctx["mass"][:, None, :, None] * v).sum(2)  # [B, T, 3]
    assert torch.allclose(p, p[:, :1].expand_as(p), atol=1e-4)


def test_pair_list_with_query_features_equals_the_concatenated_trunk_input():
    """Projecting a query's own features once per object and gathering them is exact."""
    torch.manual_seed(1)
    B, N, M, Fb, Fp, Fq = 2, 3, 5, 4, 6, 7
    field = DeepONetField(Fb, Fp + Fq, 3, hidden=16, layers=3)
    src, query = torch.randn(B, M, Fb), torch.randn(B, N, Fq)
    b, q, s = torch.tensor([0, 0, 1, 1, 1]), torch.tensor([0, 0, 2, 1, 2]), torch.tensor([1, 4, 0, 3, 3])
    pair = torch.randn(len(b), Fp)
    got = field.forward_pairs(src, pair, b, q, s, N, query=query)
    terms = field.forward_pairs(src, pair, b, q, s, N, query=query, reduce=False)  # [P, 3]
    for (bi, qi) in {(0, 0), (1, 1), (1, 2)}:
        sel = (b == bi) & (q == qi)
        acc = (field.branch(src[bi, s[sel]]) * field.trunk(torch.cat([pair[sel], query[bi, q[sel]]], -1))).sum(0)
        assert torch.allclose(got[bi, qi], field.out(acc), atol=1e-5)
        assert torch.allclose(terms[sel].sum(0), field.out(acc) + (sel.sum() - 1) * field.out.bias, atol=1e-5)
    assert torch.allclose(got[0, 1], field.out.bias)  # no neighbour: b only
