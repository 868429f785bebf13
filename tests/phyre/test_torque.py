"""Where a body's turning comes from in the vision NFF (``PhyreNFFConfig.free_torque``)."""
import torch

from nff_vision.domains.phyre.scenes import BAR_Y, GRAY, scene


def spin_of_a_ball_dropped_on_a_bar(free_torque: bool, torque_bias: float) -> torch.Tensor:
    """A ball released 2 px above the middle of a movable bar that rests on a ball; the network's third output
    (the free torque) set to ``torque_bias`` everywhere. Returns both objects' angular velocities ``[T, 2]``."""
    torch.manual_seed(0)
    model, q0, ctx = scene([("bar", GRAY, 128.0, BAR_Y), (10.0, GRAY, 128.0, BAR_Y + 16.0)], project=False,
                           free_torque=free_torque)
    with torch.no_grad():
        model.force.field.out.bias[2] = torque_bias
        _, qd = model.rollout(q0, torch.zeros_like(q0), ctx, torch.linspace(0, 0.5, 11))
    return qd[0, :, :, 2]


def test_without_free_torque_only_forces_at_the_contacts_turn_a_body():
    still = spin_of_a_ball_dropped_on_a_bar(free_torque=False, torque_bias=0.0)
    pushed = spin_of_a_ball_dropped_on_a_bar(free_torque=False, torque_bias=5.0)
    torch.testing.assert_close(pushed, still)  # the network's torque output is not used
    free = spin_of_a_ball_dropped_on_a_bar(free_torque=True, torque_bias=5.0)
    assert float((free - still).abs().max()) > 1e-3  # with it, the same output spins the bodies


def test_gravity_fixed_at_phyres_stays_there_through_training_steps():
    """``learn_gravity=false``: the trainer's optimiser (Adam over every parameter) leaves gravity at phyre's
    value while the contact network learns; with the default it moves."""
    moved = {}
    for learn in (True, False):
        torch.manual_seed(0)
        model, q0, ctx = scene([("bar", GRAY, 128.0, BAR_Y), (10.0, GRAY, 128.0, BAR_Y + 16.0)], project=False,
                               learn_gravity=learn)
        opt = torch.optim.Adam(model.parameters(), lr=1e-2)
        net_before = model.force.field.out.weight.detach().clone()
        for _ in range(3):
            q, _ = model.rollout(q0, torch.zeros_like(q0), ctx, torch.linspace(0, 0.5, 6))
            loss = (q[0, -1, 1, 1] - (BAR_Y + 30.0) / 256) ** 2  # "the ball should have bounced up"
            opt.zero_grad()
            loss.backward()
            opt.step()
        assert not torch.equal(model.force.field.out.weight, net_before)  # the network did train
        moved[learn] = model.force.gravity.item() - torch.tensor(model.force.cfg.gravity).item()  # float32
    assert moved[False] == 0.0 and abs(moved[True]) > 1e-3, moved
