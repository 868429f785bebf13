"""Non-penetration in the vision NFF's integrator (``PhyreNFFConfig.project_contacts``)."""
import pytest
import torch

from nff_vision.domains.phyre.model import PROJECT_SLOP_PX
from nff_vision.domains.phyre.states import SCENE

from nff_vision.domains.phyre.scenes import BAR_Y, BLACK, GRAY, scene

def test_a_ball_sunk_into_a_static_bar_is_moved_out_and_stops_moving_into_it():
    top = BAR_Y + 4
    model, q0, ctx = scene([("bar", BLACK, 128.0, BAR_Y), (10.0, GRAY, 131.0, top + 10 - 5)])  # 5 px deep
    full = model.prepare(ctx, q0)
    assert float(model.force.overlap(q0[:, None], full)) * SCENE == pytest.approx(5.0, abs=1.0)
    qd0 = torch.tensor([[[0.0, 0.0, 0.0], [0.2, -0.5, 0.0]]])
    q, qd = model.force.project(q0, qd0, full)
    assert float(model.force.overlap(q[:, None], full)) * SCENE <= PROJECT_SLOP_PX + 0.5
    assert float(q[0, 1, 1] - q0[0, 1, 1]) * SCENE == pytest.approx(5.0 - PROJECT_SLOP_PX, abs=1.0)  # out, upwards
    assert float(qd[0, 1, 1]) == pytest.approx(0.0, abs=0.02)  # no more velocity into the bar
    assert float(qd[0, 1, 0]) == pytest.approx(0.2, abs=0.02)  # sliding along it is the network's to decide
    torch.testing.assert_close(q[0, 0], q0[0, 0])  # the static bar does not move


def test_two_movable_balls_share_the_correction_by_mass_and_keep_their_centre_of_mass():
    model, q0, ctx = scene([(10.0, GRAY, 100.0, 150.0), (20.0, GRAY, 100.0 + 30 - 6, 150.0)])  # 6 px deep
    full = model.prepare(ctx, q0)
    q, _ = model.force.project(q0, torch.zeros_like(q0), full)
    dx = (q - q0)[0, :, 0] * SCENE
    area = full["area"][0]
    assert float(dx[0]) < 0 < float(dx[1])  # pushed apart
    assert float((area * dx).sum()) == pytest.approx(0.0, abs=0.05 * float(area.sum()))  # momentum-like balance
    assert float(-dx[0] / dx[1]) == pytest.approx(4.0, rel=0.15)  # the light ball (1/4 the area) moves 4x as far
    assert float(model.force.overlap(q[:, None], full)) * SCENE <= PROJECT_SLOP_PX + 0.5


def test_a_falling_ball_passes_through_a_thin_bar_without_projection_and_rests_on_it_with():
    """Gravity only (the untrained contacts are far too soft to stop the ball): in 2 s the ball falls 120 px
    through an 8-px bar unless the integrator forbids it."""
    objects = [("bar", BLACK, 128.0, BAR_Y), (10.0, GRAY, 128.0, BAR_Y + 4 + 10 + 20)]  # 20 px above the bar
    times = torch.linspace(0, 2, 21)
    ends = {}
    for project in (False, True):
        model, q0, ctx = scene(objects, project)
        with torch.no_grad():
            q, qd = model.rollout(q0, torch.zeros_like(q0), ctx, times)
        ends[project] = float(q[0, -1, 1, 1]) * SCENE
        if project:
            depth = model.force.overlap(q, model.prepare(ctx, q0))
            assert float(depth) * SCENE <= PROJECT_SLOP_PX + 1.0
            assert abs(float(qd[0, -1, 1, 1])) < 0.05  # at rest on the bar
    assert ends[False] < BAR_Y - 4 - 10  # fell through, below the bar
    assert ends[True] == pytest.approx(BAR_Y + 4 + 10, abs=PROJECT_SLOP_PX + 1.0)  # resting on top


def test_a_projection_needs_a_fixed_grid_integrator():
    from nff_vision.core.integrate import odeint

    y0 = (torch.zeros(1), torch.ones(1))
    with pytest.raises(ValueError, match="fixed-grid"):
        odeint(lambda t, y: (y[1], -y[0]), y0, torch.tensor([0.0, 1.0]), "adaptive", project=lambda y, h: y)
    (x, v), _ = odeint(lambda t, y: (y[1], torch.zeros(1)), y0, torch.tensor([0.0, 1.0]), "euler", 0.25,
                       project=lambda y, h: (y[0].clamp(max=0.5), y[1]))
    assert float(x[-1]) == 0.5  # a wall at 0.5: every step was projected


def test_the_projection_reuses_the_last_force_evaluations_geometry_without_changing_the_rollout():
    """Velocity Verlet evaluates forces at the positions it then projects, so ``project`` takes that
    evaluation's contact geometry instead of computing it again; the rollout is the same to the bit."""
    objects = [("bar", BLACK, 128.0, BAR_Y), (10.0, GRAY, 120.0, BAR_Y + 4 + 10 + 3), (20.0, GRAY, 150.0, 150.0)]
    model, q0, ctx = scene(objects)
    times = torch.linspace(0, 2, 11)
    with torch.no_grad():
        cached = model.rollout(q0, torch.zeros_like(q0), ctx, times)
        project, fresh_calls = model.force.project, []

        def fresh(q, qd, c, h):
            fresh_calls.append(model.force._geometry is not None and model.force._geometry[0] is q)
            model.force._geometry = None  # forget it: computed afresh
            return project(q, qd, c, h)

        model.force.project = fresh
        again = model.rollout(q0, torch.zeros_like(q0), ctx, times)
    assert all(fresh_calls) and len(fresh_calls) == 40  # 2 s of 0.05-s steps, each one a cache hit before
    for a, b in zip(cached, again):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
