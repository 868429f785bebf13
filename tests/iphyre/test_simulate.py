"""The real simulator behind the I-PHYRE data: replay, labels, recorded physics, the file format."""
import math

import numpy as np
import pytest
import torch

from nff_vision.core.augment import get_augment

from nff_vision.core.data import segments
from nff_vision.domains.iphyre import games as G
from nff_vision.domains.iphyre.data import ANGLE_SCALE, load, mirror, save, stack, to_trajectories
from nff_vision.domains.iphyre.simulate import SPRING, JOINT, eliminable_centres, play, sample_actions
from nff_vision.io import DataFileError


def test_pymunk_version_works_with_iphyre():
    import pymunk
    from iphyre.simulator import IPHYRE

    assert pymunk.version.startswith("6."), "iphyre 0.2.3's reset() breaks with pymunk 7"
    env = IPHYRE("support")
    env.reset()
    env.reset()  # the second reset is the one pymunk 7 breaks
    assert len(env.space.bodies) == 3


def test_the_same_actions_replay_identically():
    a = play("seesaw", [0.0, 1.3])
    b = play("seesaw", [0.0, 1.3])
    assert a.length == b.length and a.success == b.success
    np.testing.assert_array_equal(a.pos, b.pos)
    np.testing.assert_array_equal(a.vel, b.vel)


def test_without_actions_static_objects_stay_fixed_and_nothing_is_eliminated():
    for game in ("hinder", "angle", "pendulum"):
        ep = play(game, np.zeros(len(eliminable_centres(game))))
        static = ~ep.dynamic
        np.testing.assert_array_equal(ep.pos[:ep.length, static], np.broadcast_to(ep.pos[:1, static], ep.pos[:ep.length, static].shape))
        assert np.isinf(ep.elim_time).all()
        assert (ep.vel[:ep.length, static] == 0).all()


def test_success_label_is_the_simulators_own():
    from iphyre.simulator import IPHYRE

    rng = np.random.default_rng(1)
    for game in ("support", "hole", "spring", "multi_ball_hole"):
        for _ in range(3):
            acts = sample_actions(len(eliminable_centres(game)), rng)
            env = IPHYRE(game)
            env.reset()
            label = env.simulate([p + [t] for p, t in zip(eliminable_centres(game), acts.tolist())])[0]
            assert play(game, acts).success == bool(label)


def test_free_fall_follows_gravity_and_velocities_match_positions():
    ep = play("support", [0.5, 0.5])  # both blocks removed at 0.5 s: the ball falls freely from then on
    ball = int(np.flatnonzero(ep.ball)[0])
    assert np.isfinite(ep.elim_time[:2]).all() and abs(ep.elim_time[0] - 0.5) < 1 / 60 + 1e-9
    y, vy = ep.pos[:, ball, 1].astype(float), ep.vel[:, ball, 1].astype(float)
    k = np.arange(7, ep.length - 1)  # frames after the removal
    acc = (vy[k + 1] - vy[k]) / 0.1
    np.testing.assert_allclose(acc, 100.0, rtol=0.02)  # pymunk gravity, px/s²
    np.testing.assert_allclose((y[k + 1] - y[k]) / 0.1, 0.5 * (vy[k + 1] + vy[k]), rtol=0.03)
    assert ep.success and ep.length < 150


def test_bonds_come_from_the_game():
    pend = play("pendulum", [0.0, 0.0])
    assert pend.bond[5, 6] == JOINT
    ep = play("multi_ball_spring", np.zeros(4))
    assert ep.bond[6, 8] == ep.bond[8, 6] == SPRING and ep.bond[5, 9] == SPRING
    # rest lengths from pymunk: a pin joint keeps the distance it was made at; iphyre's springs rest at 20 px,
    # far shorter than they start (so they pull from the first frame)
    np.testing.assert_allclose(pend.bond_rest[5, 6], np.linalg.norm(pend.pos[0, 5] - pend.pos[0, 6]), rtol=1e-5)
    # the joint holds: the pendulum's centre distance stays the joint's distance while it swings
    d = np.linalg.norm(pend.pos[:pend.length, 5] - pend.pos[:pend.length, 6], axis=-1)
    np.testing.assert_allclose(d, pend.bond_rest[5, 6], rtol=0.01)
    assert ep.bond_rest[6, 8] == ep.bond_rest[8, 6] == 20.0 and (ep.bond_rest[ep.bond == 0] == 0).all()
    assert np.linalg.norm(ep.pos[0, 6] - ep.pos[0, 8]) > 4 * 20.0


def test_invalid_actions_are_refused_by_value():
    with pytest.raises(ValueError, match="needs 2 times"):
        play("support", [1.0])
    with pytest.raises(ValueError, match="must lie in"):
        play("support", [1.0, -2.0])
    with pytest.raises(ValueError, match="unknown I-PHYRE game"):
        play("nope", [])


def test_file_round_trip_and_clear_errors(tmp_path):
    eps = [play("support", [0.0, 0.0]), play("pendulum", [0.0, 2.0])]
    a = stack(eps)
    save(tmp_path / "x.npz", a)
    b = load(tmp_path / "x.npz")
    assert set(b) == set(a) and b["game"].tolist() == ["support", "pendulum"]
    bad = dict(a, pos=a["pos"][..., :1])
    with pytest.raises(DataFileError, match="'pos'"):
        save(tmp_path / "y.npz", bad)
    nan = dict(a, vel=a["vel"].copy())
    nan["vel"][0, 3, 0, 0] = np.nan
    with pytest.raises(DataFileError, match="'vel' contains NaN"):
        save(tmp_path / "y.npz", nan)
    assert not (tmp_path / "y.npz").exists()
    loose = dict(a, bond_rest=np.zeros_like(a["bond_rest"]))  # a pendulum's joint without its distance
    with pytest.raises(DataFileError, match="'bond_rest' must be > 0 wherever 'bond'"):
        save(tmp_path / "y.npz", loose)
    old = {k: v for k, v in a.items() if k != "bond_rest"}  # a file written before rest lengths were recorded
    with pytest.raises(DataFileError, match="bond_rest"):
        save(tmp_path / "y.npz", old)
    (tmp_path / "z.npz").write_bytes(b"garbage")
    with pytest.raises(DataFileError, match="z.npz"):
        load(tmp_path / "z.npz")


def test_core_view_units_and_segment_times():
    ep = play("pendulum", [0.0, 2.0])
    traj = to_trajectories(stack([ep]))
    assert torch.allclose(traj.q[0, :ep.length, :ep.n_objects, :2] * G.CANVAS, torch.as_tensor(ep.pos[:ep.length]), atol=1e-3)
    assert traj.ctx["movable"][0].tolist()[:ep.n_objects] == ep.dynamic.astype(float).tolist()
    segs = segments(traj, 6, 5)
    assert torch.allclose(segs.ctx["t0"], torch.arange(len(segs)) * 0.5)  # windows start 5 frames apart
    assert traj.compact().ctx["bond"].shape[1:] == (ep.n_objects, ep.n_objects)
    assert torch.allclose(traj.ctx["bond_length"][0, 5, 6] * G.CANVAS, torch.tensor(float(ep.bond_rest[5, 6])))


def _mirrored_spec(spec: dict) -> dict:
    flip = lambda x: G.CANVAS - x  # noqa: E731
    return {**spec, "block": [[[flip(a[0]), a[1]], [flip(b[0]), b[1]]] for a, b in spec["block"]],
            "ball": [[flip(x), y, r] for x, y, r in spec["ball"]]}


@pytest.mark.parametrize("game, frames", [("support", 150), ("pendulum", 150), ("impulse_spring", 150), ("seesaw", 20)])
def test_mirror_augmentation_is_what_pymunk_plays_on_the_mirrored_layout(game, frames, monkeypatch):
    """The ``mirror`` training augmentation against the real simulator: the game's layout mirrored about the
    canvas centre and played by iphyre/pymunk gives the mirrored recording (a bar's θ up to π). Exact up to
    rounding, which an unstable balance (seesaw) amplifies after about 2 s: compared over ``frames``."""
    from iphyre.games import PARAS

    actions = [1.0] * len(eliminable_centres(game))
    ep = play(game, actions)
    ours = to_trajectories(stack([ep]), torch.float64)
    monkeypatch.setitem(PARAS, game, _mirrored_spec(PARAS[game]))
    ep_m = play(game, actions)
    real = to_trajectories(stack([ep_m]), torch.float64)
    assert ep.success == ep_m.success and ep.length == ep_m.length
    turned = mirror(ours, torch.tensor([True]))
    T = min(frames, int(ours.length))
    assert torch.allclose(turned.q[:, :T, :, :2], real.q[:, :T, :, :2], atol=0.5 / G.CANVAS)  # 0.5 px
    assert torch.allclose(turned.qd[:, :T, :, :2], real.qd[:, :T, :, :2], atol=2.0 / G.CANVAS)  # 2 px/s
    dtheta = (turned.q[:, :T, :, 2] - real.q[:, :T, :, 2]) / ANGLE_SCALE
    assert (torch.remainder(dtheta + math.pi / 2, math.pi) - math.pi / 2).abs().max() < 0.05  # rad
    assert torch.allclose(mirror(turned, torch.tensor([True])).q, ours.q, atol=1e-12)  # an involution


def test_mirror_augmentation_flips_a_random_half_and_keeps_padding():
    ep = play("support", [1.0, 0.0])
    traj = to_trajectories(stack([ep] * 16))
    out = get_augment("mirror")(traj, torch.Generator().manual_seed(0))
    flipped = out.q[:, 0, 0, 0] != traj.q[:, 0, 0, 0]
    assert 0 < int(flipped.sum()) < 16
    assert (out.q[:, int(ep.length):] == 0).all() and (out.q[~traj.valid[:, None].expand_as(out.q[..., 0])] == 0).all()
    same = get_augment("mirror")(traj, torch.Generator().manual_seed(0))
    assert torch.equal(same.q, out.q)
