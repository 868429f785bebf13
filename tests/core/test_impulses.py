"""The rigid-body contact solver (``core.impulses``) against the mechanics of impacts it must reproduce."""
import pytest
import torch

from nff_vision.core import impulses


def contacts(a, b, r_a, r_b, n, inv_m, inv_i):
    t = lambda x: torch.tensor(x, dtype=torch.float64)  # noqa: E731
    return impulses.Contacts(torch.tensor(a), torch.tensor(b), t(r_a), t(r_b), t(n), t(inv_m), t(inv_i))


def test_a_ball_dropped_on_the_ground_stops_or_bounces_at_the_restitution():
    c = contacts([0], [-1], [[0.0, -1.0]], [[0.0, 0.0]], [[0.0, 1.0]], [1.0], [2.0])
    v0, w0 = torch.tensor([[0.3, -2.0]], dtype=torch.float64), torch.zeros(1, dtype=torch.float64)
    for e in (0.0, 0.5):
        v, w, j = impulses.velocity_impulses(c, v0, w0, e, friction=0.0)
        assert float(v[0, 1]) == pytest.approx(2.0 * e)
        assert float(v[0, 0]) == pytest.approx(0.3) and float(w[0]) == 0.0  # no friction: nothing else changes
        assert float(j[0]) == pytest.approx(2.0 * (1 + e))  # the impulse is the momentum change, mass 1


def test_a_slow_closing_contact_does_not_bounce_and_an_opening_one_gets_no_impulse():
    c = contacts([0], [-1], [[0.0, -1.0]], [[0.0, 0.0]], [[0.0, 1.0]], [1.0], [2.0])
    w0 = torch.zeros(1, dtype=torch.float64)
    v, _, _ = impulses.velocity_impulses(c, torch.tensor([[0.0, -0.05]], dtype=torch.float64), w0, 0.5, 0.0,
                                         threshold=0.1)
    assert float(v[0, 1]) == pytest.approx(0.0)
    v, _, j = impulses.velocity_impulses(c, torch.tensor([[0.0, 1.0]], dtype=torch.float64), w0, 0.5, 0.0)
    assert float(v[0, 1]) == 1.0 and float(j[0]) == 0.0


@pytest.mark.parametrize("e", [0.0, 0.5])
def test_a_speculative_contact_lets_a_ball_close_its_gap_and_no_further_and_bounces_inside_the_step(e):
    """A ball 0.1 above the ground, a step of 0.1 s: falling at 0.5 it would not arrive, and keeps its speed;
    falling at 2 it would sink 0.1 deep, so it is slowed to arrive exactly: with restitution e it meets the
    ground after 0.05 s and rises at 2e for the rest of the step, a mean velocity of -1 + e (-gap / h + e (u -
    gap / h)); the impulse is the momentum change (mass 1)."""
    c = contacts([0], [-1], [[0.0, -1.0]], [[0.0, 0.0]], [[0.0, 1.0]], [1.0], [2.0])
    gap_speed, w0 = torch.tensor([0.1 / 0.1], dtype=torch.float64), torch.zeros(1, dtype=torch.float64)
    v, _, j = impulses.velocity_impulses(c, torch.tensor([[0.0, -0.5]], dtype=torch.float64), w0, e, 0.0,
                                         gap_speed=gap_speed)
    assert float(v[0, 1]) == -0.5 and float(j[0]) == 0.0
    v, _, j = impulses.velocity_impulses(c, torch.tensor([[0.0, -2.0]], dtype=torch.float64), w0, e, 0.0,
                                         gap_speed=gap_speed)
    assert float(v[0, 1]) == pytest.approx(-1.0 + e * (2.0 - 1.0))
    assert float(j[0]) == pytest.approx(float(v[0, 1]) + 2.0)
    v, _, _ = impulses.velocity_impulses(c, torch.tensor([[0.0, -2.0]], dtype=torch.float64), w0, e, 0.0,
                                         gap_speed=torch.zeros(1, dtype=torch.float64))
    assert float(v[0, 1]) == pytest.approx(2.0 * e)  # gap 0: the touching contact


def test_equal_masses_exchange_velocities_in_an_elastic_head_on_impact_and_keep_momentum_when_inelastic():
    # body 0 at the left moving right into body 1 at rest; the normal points from 1 towards 0 (to the left)
    c = contacts([0], [1], [[1.0, 0.0]], [[-1.0, 0.0]], [[-1.0, 0.0]], [1.0, 1.0], [1.0, 1.0])
    v0, w0 = torch.tensor([[1.0, 0.0], [0.0, 0.0]], dtype=torch.float64), torch.zeros(2, dtype=torch.float64)
    v, _, _ = impulses.velocity_impulses(c, v0, w0, 1.0, 0.0)
    torch.testing.assert_close(v, torch.tensor([[0.0, 0.0], [1.0, 0.0]], dtype=torch.float64))
    c = contacts([0], [1], [[1.0, 0.0]], [[-1.0, 0.0]], [[-1.0, 0.0]], [1.0, 0.25], [1.0, 1.0])  # body 1: mass 4
    v, _, _ = impulses.velocity_impulses(c, v0, w0, 0.0, 0.0)
    assert float(v[0, 0]) == pytest.approx(0.2) and float(v[1, 0]) == pytest.approx(0.2)  # moving together
    assert float(v[0, 0] + 4 * v[1, 0]) == pytest.approx(1.0)  # momentum kept


def test_a_load_on_the_end_of_a_plank_on_a_pivot_turns_the_plank_towards_it_keeping_angular_momentum():
    """A plank (mass 1, half-length 1, I = 1/3) rests on a fixed pivot under its centre; a ball (mass 1, a
    point) falls on its right end at speed 1. Inelastic: the ball and the plank's end move down together,
    the plank turns clockwise, and the angular momentum about the pivot is what the ball brought."""
    inv_m, inv_i = [1.0, 1.0], [1e-9, 3.0]  # body 0 the ball (no turning of its own), body 1 the plank
    c = contacts([0, 1], [1, -1], [[0.0, 0.0], [0.0, 0.0]], [[1.0, 0.0], [0.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]],
                 inv_m, inv_i)
    v0 = torch.tensor([[0.0, -1.0], [0.0, 0.0]], dtype=torch.float64)
    v, w, j = impulses.velocity_impulses(c, v0, torch.zeros(2, dtype=torch.float64), 0.0, 0.0, iterations=200)
    assert float(w[1]) < 0  # clockwise: the right end goes down
    end = float(v[1, 1] + w[1] * 1.0)
    assert float(v[0, 1]) == pytest.approx(end, abs=1e-3)  # the ball moves with the plank's end
    assert float(v[1, 1]) == pytest.approx(0.0, abs=1e-3)  # the pivot holds the centre
    momentum = 1.0 * (1.0 * float(v[0, 1])) + (1 / 3) * float(w[1])  # about the pivot: r x (m v) + I w
    assert momentum == pytest.approx(-1.0, abs=1e-3)
    assert float(w[1]) == pytest.approx(-0.75, abs=1e-3)  # -1 / (I + m r^2) = -1 / (4/3)
    assert (j >= 0).all()  # contacts only push


def test_friction_stops_sliding_when_it_can_and_is_bounded_by_the_normal_impulse_when_it_cannot():
    c = contacts([0], [-1], [[0.0, -1.0]], [[0.0, 0.0]], [[0.0, 1.0]], [1.0], [0.0])  # a box that cannot turn
    w0 = torch.zeros(1, dtype=torch.float64)
    v, _, _ = impulses.velocity_impulses(c, torch.tensor([[0.3, -1.0]], dtype=torch.float64), w0, 0.0, 0.5)
    assert float(v[0, 0]) == pytest.approx(0.0)  # 0.3 < 0.5 * 1: static friction
    v, _, _ = impulses.velocity_impulses(c, torch.tensor([[2.0, -1.0]], dtype=torch.float64), w0, 0.0, 0.5)
    assert float(v[0, 0]) == pytest.approx(1.5)  # sliding: slowed by mu * j = 0.5


def test_friction_at_a_balls_surface_makes_it_roll():
    """A ball (radius 1, mass 1, I = 2/5) sliding on the ground with no spin, with enough friction, leaves
    the contact rolling: its contact point stops, and v = 5/7 of the start (angular momentum about the
    contact point is kept)."""
    c = contacts([0], [-1], [[0.0, -1.0]], [[0.0, 0.0]], [[0.0, 1.0]], [1.0], [2.5])
    v, w, _ = impulses.velocity_impulses(c, torch.tensor([[1.0, -0.1]], dtype=torch.float64),
                                         torch.zeros(1, dtype=torch.float64), 0.0, 10.0, iterations=50)
    assert float(v[0, 0]) == pytest.approx(5 / 7, abs=1e-6)
    assert float(v[0, 0] + w[0] * 1.0) == pytest.approx(0.0, abs=1e-6)  # contact point at rest: rolling


def test_position_impulses_split_an_overlap_by_inverse_mass_and_turn_a_body_hit_off_centre():
    c = contacts([0], [1], [[0.0, -1.0]], [[0.5, 1.0]], [[0.0, 1.0]], [1.0, 0.5], [1.0, 1.0])
    dx, dphi = impulses.position_impulses(c, torch.tensor([0.3], dtype=torch.float64), fraction=1.0)
    gap_closed = float(dx[0, 1] - dx[1, 1] - dphi[1] * 0.5)  # ball up, the other body's contact point down
    assert gap_closed == pytest.approx(0.3, rel=1e-6)
    assert float(dx[0, 1]) > 0 > float(dx[1, 1]) and float(dphi[1]) < 0  # pushed down on its right: clockwise
    assert float(dx[0, 1]) > -float(dx[1, 1])  # the lighter body moves further
    dx, dphi = impulses.position_impulses(c, torch.tensor([-0.1], dtype=torch.float64))
    assert float(dx.abs().sum() + dphi.abs().sum()) == 0.0  # no overlap, no correction


def test_gradients_flow_through_the_impulses():
    v0 = torch.tensor([[0.0, -1.0], [0.0, 0.0]], dtype=torch.float64, requires_grad=True)
    e = torch.tensor(0.3, dtype=torch.float64, requires_grad=True)
    c = contacts([0], [1], [[0.0, -1.0]], [[0.0, 1.0]], [[0.0, 1.0]], [1.0, 1.0], [1.0, 1.0])
    v, _, _ = impulses.velocity_impulses(c, v0, torch.zeros(2, dtype=torch.float64), e, 0.5)
    v[1, 1].backward()
    assert float(e.grad) == pytest.approx(-0.5) and torch.isfinite(v0.grad).all()
