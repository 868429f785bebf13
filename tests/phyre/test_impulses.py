"""Hard contact by impulses in the vision NFF's integrator (``PhyreNFFConfig.contact_solver='impulse'``)."""
import pytest
import torch

from nff_vision.domains.phyre.model import PROJECT_SLOP_PX, PhyreNFFConfig
from nff_vision.domains.phyre.scenes import BAR_Y, BLACK, GRAY, scene, silent
from nff_vision.domains.phyre.states import SCENE

TIMES = torch.linspace(0, 2, 21)


def roll(objects, **cfg):
    model, q0, ctx = scene(objects, project=False, **cfg)
    with torch.no_grad():
        q, qd = model.rollout(q0, torch.zeros_like(q0), ctx, TIMES)
    return model, q, qd, model.prepare(ctx, q0)


def test_a_ball_dropped_on_a_static_bar_comes_to_rest_on_top_of_it():
    model, q, qd, full = roll([("bar", BLACK, 128.0, BAR_Y), (10.0, GRAY, 128.0, BAR_Y + 4 + 10 + 20)],
                              contact_solver="impulse")
    assert float(q[0, -1, 1, 1]) * SCENE == pytest.approx(BAR_Y + 4 + 10, abs=PROJECT_SLOP_PX + 1.0)
    assert abs(float(qd[0, -1, 1, 1])) < 0.05
    assert float(model.force.overlap(q, full)) * SCENE <= PROJECT_SLOP_PX + 1.5


@pytest.mark.parametrize("side", [40.0, -40.0])
def test_a_ball_landing_on_one_end_of_a_plank_on_a_pivot_tips_it_that_way_which_a_projection_never_does(side):
    """A movable bar lies across a fixed ball under its centre; a ball falls on it 40 px right (left) of the
    centre. A rigid body tips towards the load (its torque about the pivot), the right end down (up); the
    projection (``project_contacts``), which moves bodies but never turns them, leaves the bar level."""
    objects = [(20.0, BLACK, 128.0, BAR_Y - 4 - 20), ("bar", GRAY, 128.0, BAR_Y),
               (10.0, GRAY, 128.0 + side, BAR_Y + 4 + 10 + 10)]
    angle = {}
    for name, cfg in {"impulse": {"contact_solver": "impulse"}, "projection": {"project_contacts": True}}.items():
        model, q0, ctx = scene(objects, project=False, **cfg)
        with torch.no_grad():
            q, _ = silent(model).rollout(q0, torch.zeros_like(q0), ctx, TIMES)
        angle[name] = float(q[0, -1, 1, 2] / model.prepare(ctx, q0)["extent"][0, 1])
    assert -angle["impulse"] * side / abs(side) > 0.3  # rad after 2 s, towards the load
    assert angle["projection"] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("speed", [200.0, 400.0])
def test_a_bar_dropped_fast_and_flat_on_another_lands_flat_on_top_with_speculative_contacts_and_a_manifold(speed):
    """A bar falls flat at 200 (400) px/s onto a static bar 20 (40) px below: 10 (20) px per 0.05-s step,
    more than the bars' 8-px thickness can stop by overlap. With speculative contacts (``speculative_margin``)
    and a contact point at every touching sample (``impulse_manifold``) it stops on top, level, as a rigid
    body does; with one contact point at the deepest sample and contacts only once overlapping (the
    solver of every checkpoint before), it is hit at one corner, spins and falls off."""
    objects = [("bar", BLACK, 128.0, BAR_Y), ("bar", GRAY, 128.0, BAR_Y + 8 + speed / 10)]
    times = torch.linspace(0, 2, 41)
    pose = {}
    for name, cfg in {"rigid": {"speculative_margin": 0.06, "impulse_manifold": True}, "before": {}}.items():
        model, q0, ctx = scene(objects, project=False, contact_solver="impulse", **cfg)
        qd0 = torch.zeros_like(q0)
        qd0[0, 1, 1] = -speed / SCENE
        with torch.no_grad():
            q, _ = silent(model).rollout(q0, qd0, ctx, times)
        extent = model.prepare(ctx, q0)["extent"][0, 1]
        pose[name] = (float(q[0, -1, 1, 1]) * SCENE, float((q[0, :, 1, 2] / extent).abs().max()))
    y, turned = pose["rigid"]
    assert y == pytest.approx(BAR_Y + 8, abs=PROJECT_SLOP_PX + 1.0) and turned < 0.02  # rad
    assert pose["before"][1] > 0.5 or pose["before"][0] < BAR_Y


def test_speculative_contacts_and_the_manifold_are_the_contact_solvers():
    with pytest.raises(ValueError, match="speculative_margin"):
        PhyreNFFConfig(speculative_margin=0.06)
    with pytest.raises(ValueError, match="speculative_margin"):
        PhyreNFFConfig(contact_solver="impulse", speculative_margin=-0.01)
    with pytest.raises(ValueError, match="impulse_manifold"):
        PhyreNFFConfig(impulse_manifold=True)


def test_two_balls_pressed_together_are_pushed_apart_equally_and_oppositely():
    model, q0, ctx = scene([(20.0, GRAY, 100.0, 150.0), (20.0, GRAY, 100.0 + 40 - 6, 150.0)], project=False,
                           contact_solver="impulse")
    full = model.prepare(ctx, q0)
    qd0 = torch.tensor([[[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]]])
    model.force._geometry = None
    q, qd = model.force.project(q0, qd0, full)
    torch.testing.assert_close(qd[0, :, :2].sum(0), torch.zeros(2), atol=1e-5, rtol=0)  # momentum kept (equal areas)
    assert float(qd[0, 0, 0]) == pytest.approx(0.0, abs=1e-4)  # inelastic: the closing velocity is gone
    dx = (q - q0)[0, :, 0] * SCENE
    assert float(dx[0]) < 0 < float(dx[1]) and float(dx[0] + dx[1]) == pytest.approx(0.0, abs=1e-3)


def test_the_solver_is_checked_by_name():
    with pytest.raises(ValueError, match="contact_solver"):
        PhyreNFFConfig(contact_solver="sequential")
    with pytest.raises(ValueError, match="replaces project_contacts"):
        PhyreNFFConfig(contact_solver="impulse", project_contacts=True)
    with pytest.raises(ValueError, match="impulse_restitution"):
        PhyreNFFConfig(contact_solver="impulse", impulse_restitution=1.5)
    with pytest.raises(ValueError, match="learn_impulse"):
        PhyreNFFConfig(learn_impulse=True)
    with pytest.raises(ValueError, match="sdf_cell must be 4 .the coarse grid. or 1"):
        PhyreNFFConfig(sdf_cell=2)
    with pytest.raises(ValueError, match="contact_slop_px must be >= 0 px, got -1"):
        PhyreNFFConfig(contact_slop_px=-1.0)


def heights(objects, qd0, **cfg):
    """``[T]`` and ``[T]`` the last object's height and horizontal position (px) under the silent network
    (gravity and the solver alone), and the model."""
    model, q0, ctx = scene(objects, project=False, contact_solver="impulse", **cfg)
    q, _ = silent(model).rollout(q0, torch.as_tensor(qd0, dtype=q0.dtype).expand_as(q0), ctx, TIMES)
    return q[0, :, -1, 1] * SCENE, q[0, :, -1, 0] * SCENE, model


@pytest.mark.parametrize("quantity, truth, start", [("restitution", 0.5, 0.1), ("friction", 0.2, 0.6)])
def test_learned_contact_constants_get_gradients_that_point_to_the_ones_that_made_the_motion(quantity, truth, start):
    """A ball dropped 40 px onto a static bar bounces by the restitution; a bar sliding at 30 px/s on another
    stops by the friction. With the constants learned (``learn_impulse``), one gradient of the rollout's
    squared error against the motion made with the true constant moves the learned one towards it."""
    if quantity == "restitution":
        objects, qd0, index = [("bar", BLACK, 128.0, BAR_Y), (10.0, GRAY, 128.0, BAR_Y + 4 + 10 + 40)], 0.0, 0
    else:
        objects, index = [("bar", BLACK, 128.0, BAR_Y), ("bar", GRAY, 128.0, BAR_Y + 8)], 1
        qd0 = [[[0.0, 0.0, 0.0], [30.0 / SCENE, 0.0, 0.0]]]
    const = {"restitution": "impulse_restitution", "friction": "impulse_friction"}[quantity]
    with torch.no_grad():
        target = heights(objects, qd0, **{const: truth})[index]
    y, x, model = heights(objects, qd0, learn_impulse=True, **{const: start})
    e, mu = model.force.contact_constants()
    assert float({"restitution": e, "friction": mu}[quantity].detach()) == pytest.approx(start)
    loss = (((y, x)[index] - target) ** 2).mean()
    assert float(loss.detach()) > 1.0  # the two constants make visibly different motions (px²)
    loss.backward()
    grad = model.force.impulse_constants.grad[{"restitution": 0, "friction": 1}[quantity]]
    assert float(grad) * (start - truth) > 0  # descent moves the constant towards the truth


def test_a_bar_sliding_on_another_stops_after_coulombs_distance():
    """Sliding at 30 px/s on a static bar with friction 0.6, a bar stops after v² / (2 mu g) ≈ 12.5 px."""
    objects = [("bar", BLACK, 128.0, BAR_Y), ("bar", GRAY, 128.0, BAR_Y + 8)]
    with torch.no_grad():
        _, x, model = heights(objects, [[[0.0, 0.0, 0.0], [30.0 / SCENE, 0.0, 0.0]]], impulse_friction=0.6)
    g = -float(model.force.gravity) * SCENE
    assert float(x[-1] - x[0]) == pytest.approx(30.0 ** 2 / (2 * 0.6 * g), abs=3.0)
    assert float(x[-1] - x[-5]) == pytest.approx(0.0, abs=0.1)  # at rest over the last 0.4 s


@pytest.mark.parametrize("speed", [0.0, 200.0])
def test_a_bar_on_a_three_pixel_line_rests_on_it_with_the_fine_sdf_and_sinks_through_with_the_coarse_one(speed):
    """phyre's thinnest static objects are 3-px lines. The coarse SDF (4-px cells) reads a bar's overlap with
    one about a pixel too shallow, within the slop, and the bar sinks past the line's middle, where the normal
    is lost; read at every pixel (``sdf_cell=1``) with a 0.25-px slop, the bar rests on top (5.5 px above the
    line's centre), also landing at 200 px/s."""
    height = {}
    for name, cfg in {"fine": {"sdf_cell": 1, "contact_slop_px": 0.25, "impulse_iterations": 16}, "coarse": {}}.items():
        model, q0, ctx = scene([("line", BLACK, 128.0, BAR_Y), ("short bar", GRAY, 128.0, BAR_Y + 6.0 + speed / 10)],
                               project=False, contact_solver="impulse", speculative_margin=0.06, impulse_manifold=True,
                               **cfg)
        qd0 = torch.zeros_like(q0)
        qd0[0, 1, 1] = -speed / SCENE
        with torch.no_grad():
            q, _ = silent(model).rollout(q0, qd0, ctx, torch.linspace(0, 3, 61))
        height[name] = float(q[0, -1, 1, 1]) * SCENE - BAR_Y
    assert height["fine"] == pytest.approx(5.5, abs=1.0)
    assert height["coarse"] < 1.5  # at least 4 px into a 3-px line: through its middle
