"""The I-PHYRE force model: capsule geometry, eliminations, bonds, static objects, the force probes."""
import math

import numpy as np
import torch

from nff_vision.core.registry import create_model
from nff_vision.domains.iphyre import forces
from nff_vision.domains.iphyre.model import segment_contact


def seg(*xy):
    return torch.tensor([xy], dtype=torch.float32)


def test_segment_distance_parallel_endpoint_and_crossing():
    # parallel bars 3 apart
    p1, p2, cross = segment_contact(seg(0, 0), seg(4, 0), seg(1, 3), seg(5, 3))
    assert torch.isclose((p1 - p2).norm(), torch.tensor(3.0)) and not cross.item()
    # endpoint of one to the interior of the other
    p1, p2, cross = segment_contact(seg(2, 1), seg(2, 5), seg(0, 0), seg(4, 0))
    assert torch.allclose(p1, seg(2, 1)) and torch.allclose(p2, seg(2, 0))
    # crossing segments meet at one point, distance 0
    p1, p2, cross = segment_contact(seg(0, -1), seg(0, 1), seg(-1, 0), seg(1, 0))
    assert cross.item() and torch.allclose(p1, p2) and torch.allclose(p1, seg(0, 0), atol=1e-6)
    # a ball (point segment) against a bar
    p1, p2, _ = segment_contact(seg(7, 2), seg(7, 2), seg(0, 0), seg(4, 0))
    assert torch.isclose((p1 - p2).norm(), torch.tensor(math.hypot(3, 2)))


def test_brute_force_agrees_with_segment_contact():
    g = torch.Generator().manual_seed(0)
    a1, b1, a2, b2 = (torch.rand(200, 2, generator=g) for _ in range(4))
    p1, p2, _ = segment_contact(a1, b1, a2, b2)
    s = torch.linspace(0, 1, 401)
    x1 = a1[:, None] + s[None, :, None] * (b1 - a1)[:, None]  # [P, S, 2]
    x2 = a2[:, None] + s[None, :, None] * (b2 - a2)[:, None]
    brute = (x1[:, :, None] - x2[:, None]).norm(dim=-1).flatten(1).min(1).values
    assert ((p1 - p2).norm(dim=-1) - brute).abs().max() < 3e-3


def model():
    torch.manual_seed(0)
    return create_model("iphyre_nff", {"hidden": 32, "integrator": {"method": "euler", "step_size": 0.01, "tol": 1e-5}})


def test_eliminated_block_stops_acting_at_its_time():
    m = model()
    q, qd, ctx = forces.scene(torch.tensor([[300.0, 270.0]]), torch.zeros(1), torch.zeros(1, 2))
    with torch.no_grad():
        before = m.force(q, qd, {**ctx, "elim_time": torch.tensor([[1.0, math.inf]]), "t": torch.tensor(0.5)})
        after = m.force(q, qd, {**ctx, "elim_time": torch.tensor([[1.0, math.inf]]), "t": torch.tensor(1.5)})
    g = m.force.gravity.item()
    assert torch.allclose(after[0, 1], torch.tensor([0.0, g, 0.0]))  # only gravity once the block is gone
    assert not torch.allclose(before[0, 1], after[0, 1])


def test_static_objects_never_move_and_balls_fall_freely_far_from_everything():
    m = model()
    q, qd, ctx = forces.scene(torch.tensor([[300.0, 100.0]]), torch.zeros(1), torch.zeros(1, 2))
    ctx = {k: v for k, v in ctx.items() if k not in ("t", "mass")}
    times = torch.arange(11) * 0.1
    with torch.no_grad():
        qs, _ = m.rollout(q, qd, ctx, times)
    assert torch.equal(qs[0, :, 0], q[0, 0].expand(11, 3))
    g = m.force.gravity.item()
    np.testing.assert_allclose(qs[0, -1, 1, 1] - q[0, 1, 1], 0.5 * g * 1.0, rtol=0.02)  # Euler, 100 steps


def test_force_probes_run_on_an_untrained_model(tmp_path):
    res = forces.responses(model(), n=11)
    assert {"support", "angle", "impact", "spring"} <= set(res)
    assert all(np.isfinite(res[k]["fy"]).all() for k in ("support", "angle", "impact", "spring"))
    far = np.array(res["support"]["fy"])[-1]  # 20 px above contact: beyond the margin, no force
    assert abs(far) < 1e-6
    forces.plot(res, str(tmp_path / "f.png"))
    assert (tmp_path / "f.png").stat().st_size > 1000


def test_a_bond_between_two_moving_bodies_pulls_both_equally_and_oppositely():
    m = model()
    q, qd, ctx = forces.scene(torch.tensor([[300.0, 150.0], [420.0, 120.0]]), torch.zeros(2),
                              torch.tensor([[30.0, -10.0], [0.0, 40.0]]), spring=True)  # 150+ px apart: no contact
    g = m.force.gravity.item() * torch.tensor([0.0, 1.0, 0.0])
    with torch.no_grad():
        anchored_plain = m.force(q, qd, ctx)  # the block is static: the spring acts on the ball only
        m.force.cfg.bond_third_law = True
        anchored = m.force(q, qd, ctx)
        free = {**ctx, "dynamic": torch.ones(2, 2), "movable": torch.ones(2, 2)}
        both = m.force(q, qd, free)
    assert torch.equal(anchored, anchored_plain)  # training plays (static anchors) are untouched
    pull = both - g  # the bond's share; equal masses, so accelerations are equal and opposite
    assert pull[:, :, :2].abs().max() > 1e-4
    assert torch.allclose(pull[:, 0, :2], -pull[:, 1, :2], atol=1e-6)


def test_a_rollout_counts_as_diverged_only_within_its_recorded_frames():
    from nff_vision.core.data import Trajectories
    from nff_vision.domains.iphyre.api import FAR, stayed

    pred = torch.full((4, 5, 2, 3), 0.5)
    plays = Trajectories(pred.clone(), torch.zeros_like(pred), torch.tensor([5, 5, 5, 3]),
                         torch.ones(4, 2, dtype=torch.bool), 0.1)
    pred[1, 3, 0, 0] = 0.5 + FAR  # blown up at frame 3, inside its 5 recorded frames
    pred[2, 4, 1, 1] = float("nan")  # NaN anywhere
    pred[3, 4, 0, 1] = 0.5 + 2 * FAR  # blown up after its 3 recorded frames (a ball falling on): kept
    assert stayed(pred, plays).tolist() == [True, False, False, True]


def test_the_outcome_of_a_rollout_is_read_as_the_planner_reads_it():
    from nff_vision.core.data import Trajectories
    from nff_vision.domains.iphyre.api import outcome, predicted_success

    pred = torch.full((3, 4, 3, 3), 0.5)  # 3 plays, 4 frames, objects: ball, ball, bar
    pred[0, 2, 0, 1] = pred[0, 3, 1, 1] = 1.2  # both balls out, at different frames: solved
    pred[1, 1, 0, 1] = 1.2  # one ball of two out: not solved
    pred[1, :, 1, 1] = float("nan")
    pred[2, 3, :2, 1] = 0.99  # both just inside the canvas: not solved
    pred[2, 1, 2, 1] = 3.0  # a bar out does not count
    ball = torch.tensor([[1.0, 1.0, 0.0]] * 3)
    assert predicted_success(pred, ball).tolist() == [True, False, False]
    traj = Trajectories(pred, torch.zeros_like(pred), torch.full((3,), 4), torch.ones(3, 3, dtype=torch.bool), 0.1,
                        {"ball": ball})
    got = outcome(pred, traj, torch.tensor([True, True, False]))
    assert got == {"outcome_accuracy": 2 / 3, "false_success": 0, "false_failure": 1}


def test_mirror_average_gives_a_mirrored_scene_exactly_the_mirrored_force():
    from nff_vision.domains.iphyre.data import MIRROR

    m = model()
    xy = torch.tensor([[310.0, 268.0], [262.0, 275.0], [350.0, 281.0]])  # touching a tilted bar, moving
    q, qd, ctx = forces.scene(xy, torch.tensor([0.3, -0.2, 0.5]), torch.tensor([[20.0, 40.0], [-30.0, 5.0], [0.0, 60.0]]))
    qd[:, 1, 2] = 0.7 * 0.1  # spinning balls (q holds 0.1 θ)
    with torch.no_grad():
        plain, plain_m = m.force(q, qd, ctx), m.force(q * MIRROR, qd * MIRROR, ctx) * MIRROR
        m.force.cfg.mirror_average = True
        sym, sym_m = m.force(q, qd, ctx), m.force(q * MIRROR, qd * MIRROR, ctx) * MIRROR
    assert (plain[:, 1] - plain_m[:, 1]).abs().max() > 1e-4  # the bare field is not symmetric...
    assert torch.allclose(sym, sym_m, atol=1e-6)  # ...its mirror average is
    assert torch.allclose(sym, 0.5 * (plain + plain_m), atol=1e-6)


def test_a_released_contact_cannot_push_a_separating_pair_apart():
    m = model()
    touch = forces.G.BAR_RADIUS + forces.BALL_R
    vy = torch.tensor([20.0, 0.0, -1.0, -10.0])  # px/s; y points down: approaching, resting, separating slowly, fast
    q, qd, ctx = forces.scene(torch.tensor([[300.0, 300.0 - touch + 1.0]]).repeat(4, 1), torch.zeros(4),
                              torch.stack([torch.zeros(4), vy], -1))  # a ball 1 px into a flat block
    up = torch.tensor([0.0, -1.0])
    with torch.no_grad():
        free = m.force(q, qd, ctx)[:, 1, :2]
        m.force.cfg.contact_release_speed = 3.0 / forces.G.CANVAS
        gated = m.force(q, qd, ctx)[:, 1, :2]
    g = torch.tensor([0.0, m.force.gravity.item()])
    push_free, push_gated = (free - g) @ up, (gated - g) @ up
    assert (push_free > 0).all()  # the contact pushes up at every speed without the gate...
    torch.testing.assert_close(push_gated[:2], push_free[:2])  # ...and with it while approaching or resting,
    torch.testing.assert_close(push_gated[2], push_free[2] * (1 - 1 / 3))  # fading as the pair separates,
    assert push_gated[3] == 0  # and not at all faster than the release speed
