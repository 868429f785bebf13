"""Bodies that stay slow in contact come to rest (``PhyreNFFConfig.rest_speed_px``), as phyre's Box2D puts
them to sleep; bodies in flight and bodies pushed fast again are left to the forces."""
import torch

from nff_vision.domains.phyre.states import SCENE

from nff_vision.domains.phyre.scenes import BAR_Y, BLACK, GRAY, scene

REST = {"rest_speed_px": 2.0, "rest_time": 0.5, "free_torque": False}  # no spin from an untrained torque
TIMES = torch.linspace(0, 3, 31)


def roll(objects, qd0=None, times=TIMES, **cfg):
    """A rollout of ``objects`` whose contacts only push along the normal (the untrained network's output
    layer made constant: no friction, no torque), so that what the rule does is all that stops them."""
    model, q0, ctx = scene(objects, project=True, **cfg)
    with torch.no_grad():
        model.force.field.out.weight.zero_()
        model.force.field.out.bias[1:] = 0.0
        return model.rollout(q0, torch.zeros_like(q0) if qd0 is None else qd0, ctx, times)


def test_a_ball_creeping_on_a_bar_comes_exactly_to_rest_and_stays_there():
    on_bar = [("bar", BLACK, 128.0, BAR_Y), (10.0, GRAY, 128.0, BAR_Y + 4 + 10)]
    creep = torch.tensor([[[0.0, 0.0, 0.0], [1.0 / SCENE, 0.0, 0.0]]])  # 1 px/s along a frictionless bar
    q, qd = roll(on_bar, creep, **REST)
    assert (qd[0, 10:, 1] == 0).all()  # from 1 s on: exactly at rest, as phyre's sleeping bodies are
    assert abs(float(q[0, -1, 1, 0] - q[0, 0, 1, 0])) * SCENE < 1.0  # stopped within its first half second
    assert abs(float(q[0, -1, 1, 1] - q[0, 0, 1, 1])) * SCENE < 2.0  # on the bar, where it was put
    q_free, qd_free = roll(on_bar, creep, free_torque=False)
    assert float(qd_free[0, -1, 1, 0]) * SCENE > 0.9  # without the rule it creeps on
    assert float(q_free[0, -1, 1, 0] - q_free[0, 0, 1, 0]) * SCENE > 2.5


def test_a_ball_in_flight_is_not_stopped_even_where_it_is_slow():
    far = [("bar", BLACK, 128.0, BAR_Y), (10.0, GRAY, 128.0, 200.0)]  # 100 px above the bar
    up = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.2, 0.0]]])  # thrown up: slow at the top of its arc
    q_rest, _ = roll(far, up, TIMES[:21], **REST)  # 2 s: up 11 px, down 40 px, far from the bar throughout
    q_free, _ = roll(far, up, TIMES[:21], free_torque=False)
    torch.testing.assert_close(q_rest[0, :, 1], q_free[0, :, 1], rtol=0, atol=0)


def test_a_body_at_rest_wakes_when_pushed_faster_than_the_rest_speed():
    model, q0, ctx = scene([("bar", BLACK, 128.0, BAR_Y), (10.0, GRAY, 128.0, BAR_Y + 4 + 10)], project=True,
                           **REST)
    full = model.prepare(ctx, q0)
    g = model.force.pair_geometry(q0, full, model.force.objects(q0, torch.zeros_like(q0), full))
    full["still_s"][:] = 1.0  # asleep for a second
    slow = torch.tensor([[[0.0, 0.0, 0.0], [0.005, 0.0, 0.0]]])  # 1.3 px/s
    assert (model.force.rest(slow, full, g, 0.05) == 0).all()
    fast = torch.tensor([[[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]]])  # 13 px/s: struck
    torch.testing.assert_close(model.force.rest(fast, full, g, 0.05), fast)
    assert float(full["still_s"][0, 1]) == 0.0  # and it must stay slow for rest_time again before resting
