"""Newton's third law between movable objects in the vision NFF (``PhyreNFFConfig.third_law``)."""
import numpy as np
import pytest
import torch

from nff_vision.domains.phyre.model import equal_and_opposite, reverse_pairs

from nff_vision.domains.phyre.scenes import GRAY, scene


def test_reverse_pairs_finds_the_opposite_direction_of_movable_pairs_only():
    # one scene, objects 0, 1 movable, 2 static; pairs (q, s) in (b, q, s) order, s = 3 + w is wall w
    b = torch.tensor([0, 0, 0, 0, 0])
    q = torch.tensor([0, 0, 0, 1, 1])
    s = torch.tensor([1, 2, 3, 0, 2])
    rev = reverse_pairs(b, q, s, 3, torch.tensor([[1.0, 1.0, 0.0]]))
    assert rev.tolist() == [3, -1, -1, 0, -1]


@pytest.mark.parametrize("law", ["force", "reduced"])
def test_equal_and_opposite_makes_each_pairs_forces_cancel_and_leaves_the_others(law):
    a = torch.tensor([[1.0, 2.0], [-3.0, 0.5], [7.0, 7.0]])
    m_q, m_s = torch.tensor([1.0, 4.0, 2.0]), torch.tensor([4.0, 1.0, 3.0])
    out = equal_and_opposite(a, m_q, m_s, torch.tensor([1, 0, -1]), law)
    force = out * m_q[:, None]
    torch.testing.assert_close(force[0], -force[1])
    if law == "force":
        torch.testing.assert_close(force[0], (a[0] * 1.0 - a[1] * 4.0) / 2)  # the antisymmetric part of m a
    else:  # the relative acceleration (a_0 - a_1) / 2, shared: the light query takes 4/5 of it, the heavy 1/5
        torch.testing.assert_close(out[0], (a[0] - a[1]) / 2 * 0.8)
        torch.testing.assert_close(out[1], (a[1] - a[0]) / 2 * 0.2)
    torch.testing.assert_close(out[2], a[2])  # no reverse: untouched


def momentum_through_a_collision(third_law: str) -> tuple[torch.Tensor, torch.Tensor]:
    """A small ball thrown at 1 scene unit / s (256 px / s) against a large ball at rest, mid-air and far
    from the walls, with strong untrained contacts; returns the horizontal momentum ``[T]`` (area x vx
    summed) and the large ball's ``vx`` ``[T]`` over 0.4 s."""
    model, q0, ctx = scene([(10.0, GRAY, 110.0, 150.0), (20.0, GRAY, 150.0, 150.0)], project=False,
                           third_law=third_law)
    torch.manual_seed(0)
    with torch.no_grad():
        model.force.field.out.bias[0] = 2.0  # softplus(2) x force_scale ≈ 4 scene units / s² within the margin
        qd0 = torch.tensor([[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])
        _, qd = model.rollout(q0, qd0, ctx, torch.linspace(0, 0.4, 9))
    area = model.prepare(ctx, q0)["area"][0]
    return (qd[0, :, :, 0] * area).sum(-1), qd[0, :, 1, 0]


@pytest.mark.parametrize("law", ["force", "reduced"])
def test_with_the_third_law_a_collision_keeps_the_horizontal_momentum_and_passes_it_on(law):
    """Gravity is vertical, the walls are far: only the pair's contact forces change the horizontal
    momentum. With the law it stays what it was, to rounding, while the struck ball is set in motion."""
    p, vx = momentum_through_a_collision(third_law=law)
    assert float(vx[-1]) > 0.05  # the push reached the large ball
    assert float((p - p[0]).abs().max()) == pytest.approx(0.0, abs=1e-6 * float(p[0].abs()) + 1e-9)
    p_free, vx_free = momentum_through_a_collision(third_law="off")
    assert float(vx_free[-1]) > 0.05
    assert float((p_free - p_free[0]).abs().max()) > 0.05 * float(p_free[0].abs())  # two independent forces


def test_the_first_runs_boolean_third_law_reads_as_force_and_a_wrong_law_is_named():
    from nff_vision.domains.phyre.model import PhyreNFFConfig

    assert PhyreNFFConfig(third_law=True).third_law == "force" and PhyreNFFConfig(third_law=False).third_law == "off"
    with pytest.raises(ValueError, match="third_law must be one of"):
        PhyreNFFConfig(third_law="true")


@pytest.mark.parametrize("law", ["off", "force"])
def test_pair_terms_sum_to_the_force_and_the_probe_measures_the_third_law(law):
    """``pair_terms`` is what ``forward`` sums (plus gravity, times the mass); the pair-force probe's imbalance
    of two touching balls is 0 under the law and clearly not without it (two independent evaluations)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "pair_forces", Path(__file__).parents[2] / "scripts" / "studies" / "phyre_pair_forces.py")
    probe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(probe)
    model, q0, ctx = scene([(10.0, GRAY, 110.0, 150.0), (20.0, GRAY, 140.5, 150.0)], project=False, third_law=law)
    torch.manual_seed(0)
    with torch.no_grad():
        for p in model.force.field.parameters():
            p.add_(torch.randn_like(p) * 0.05)  # a field whose two directions of a pair differ
        model.force.field.out.bias[0] = 2.0  # contacts well above the untrained ~0.1 scene units / s²
        qd = torch.tensor([[[0.2, 0.0, 0.0], [0.0, 0.0, 0.0]]])
        ctx = model.prepare(ctx, q0)
        pr = model.force.pair_terms(q0, qd, ctx)
        total = torch.zeros(1, 2, 3).index_put_((pr["b"], pr["q"]), pr["acc"], accumulate=True)
        total[..., 1] += model.force.gravity
        total[..., 2] *= ctx["extent"]
        torch.testing.assert_close(model.force(q0, qd, ctx), total * ctx["mass"])
    pair = (pr["s"] < 2).numpy()
    assert pair.sum() == 2  # the balls are 0.5 px apart: both directions are evaluated
    t = {"b": pr["b"].numpy()[pair], "q": pr["q"].numpy()[pair], "s": pr["s"].numpy()[pair],
         "gap": pr["gap"].numpy()[pair], "acc": pr["acc"].double().numpy()[pair],
         "area": ctx["area"][0].double().numpy(), "movable": np.array([True, True]), "disc": np.array([True, True]),
         "rho": ctx["extent"][0].double().numpy(), "gravity": float(model.force.gravity.detach()),
         "qd": np.zeros((1, 2, 3)), "dt": 0.1}
    imbalance = probe.measure(t)["imbalance"]
    assert len(imbalance) == 1
    if law == "force":
        assert float(imbalance[0]) == pytest.approx(0.0, abs=1e-5)
    else:
        assert float(imbalance[0]) > 0.05
