"""Every registered model, the same three checks: it runs forward on a small input of its domain, a loss on
its output has a finite, non-zero gradient, and a saved checkpoint loads (weights only) into a model that
gives the same output. A model registered without an example here fails the coverage test."""
import math

import pytest
import torch

from nff_vision.core.checkpoint import load_model, save_checkpoint
from nff_vision.core.registry import create_model, list_models

from nff_vision.domains.phyre import scenes

SMALL = {"hidden": 16, "layers": 2}
TIMES = torch.arange(4, dtype=torch.float32) * 0.1


def state_scene(B=2, N=3, seed=0):
    """Bodies in 3-D with masses, the input of the N-body NFF and of the state-based baselines."""
    g = torch.Generator().manual_seed(seed)
    q, qd = torch.randn(B, N, 3, generator=g), torch.randn(B, N, 3, generator=g) * 0.5
    return q, qd, {"mass": torch.rand(B, N, generator=g) + 0.5, "movable": torch.ones(B, N)}


def rollout_of(q, qd, ctx, times=TIMES, prepare=None):
    def run(model):
        if prepare is not None:
            prepare(model)
        return model.rollout(q, qd, ctx, times)[0]
    return run


def iphyre_example():
    from nff_vision.domains.iphyre import forces

    q, qd, ctx = forces.scene(torch.tensor([[300.0, 250.0]]), torch.zeros(1), torch.zeros(1, 2))
    ctx = {k: v for k, v in ctx.items() if k not in ("t", "mass")}
    return {"hidden": 16}, rollout_of(q, qd, ctx)


def phyre_example():
    # a 10-px ball dropped onto a gray 20-px ball resting on the black bar
    model, q0, ctx = scenes.scene([("bar", scenes.BLACK, 128.0, scenes.BAR_Y), (20.0, scenes.GRAY, 128.0, 104.0),
                                   (10.0, 1, 131.0, 140.0)], hidden=16)
    bank = model.force.bank
    return (model.config, rollout_of(q0, torch.zeros_like(q0), ctx, torch.arange(3) * 0.2,
                                     prepare=lambda m: m.attach(bank)))


def classifier_example():
    cfg = {"dim": 16, "depth": 1, "heads": 2}
    frames = torch.rand(2, 17, 6, 64, 64, generator=torch.Generator().manual_seed(0))

    def run(model):
        return model(model.select(frames))
    return cfg, run


def examples():
    out = {name: (SMALL, rollout_of(*state_scene())) for name in
           ("nbody_nff", "interaction_network", "gcn", "egnn", "segno", "graph_ode", "slotformer")}
    out["iphyre_nff"] = iphyre_example
    out["phyre_nff"] = phyre_example
    out["phyre_classifier"] = classifier_example
    return out


def example(name):
    ex = examples()[name]
    return ex() if callable(ex) else ex


def test_every_registered_model_has_an_example():
    assert set(list_models()) == set(examples())


@pytest.mark.parametrize("name", sorted(examples()))
def test_forward_backward_and_a_weights_only_round_trip(name, tmp_path):
    torch.manual_seed(0)
    cfg, run = example(name)
    model = create_model(name, cfg)
    out = run(model)
    assert torch.isfinite(out).all()
    out.float().square().mean().backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)  # the output depends on the weights
    save_checkpoint(tmp_path / "m.pt", model)
    again = load_model(tmp_path / "m.pt")
    with torch.no_grad():
        a, b = run(model.eval()), run(again)
    assert torch.allclose(a, b, atol=1e-6, rtol=0), float((a - b).abs().max())
    assert math.isfinite(float(b.sum()))
