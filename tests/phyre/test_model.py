"""The vision NFF: rigid mask motion, gravity, and a brief training against "nothing moves"."""
import math

import numpy as np
import pytest
import torch

from nff_vision.domains.phyre import api
from nff_vision.domains.phyre.dataset import GenerateConfig, generate
from nff_vision.domains.phyre.masks import ObjectShapes, rasterize
from nff_vision.domains.phyre.model import PhyreNFFConfig
from nff_vision.domains.phyre.render import iou, move_mask


def jar_like_mask() -> np.ndarray:
    """A U-shaped object (three bars) drawn by the exact rasteriser, tilted."""
    bars = [[(-30, -3), (30, -3), (30, 3), (-30, 3)], [(-30, 3), (-24, 3), (-24, 40), (-30, 40)],
            [(24, 3), (30, 3), (30, 40), (24, 40)]]
    shapes = ObjectShapes(np.array(sum(bars, []), float), np.array([0, 4, 8, 12]), np.zeros(3, int),
                          np.zeros(0, int), np.zeros(0))
    return rasterize(shapes, np.array([[[120.3, 100.7, 0.3]]]))[0, 0]


def test_rigidly_moved_mask_keeps_area_and_inverse_restores_it():
    mask = jar_like_mask()
    rows, cols = np.nonzero(mask)
    com0 = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
    com = com0 + (17.3, -9.6)
    moved = move_mask(mask, com0, com, 0.8)
    assert abs(int(moved.sum()) - int(mask.sum())) <= 0.03 * mask.sum()
    back = move_mask(moved, com, com0, -0.8)
    assert iou(back, mask) > 0.93
    # a whole-pixel translation without rotation is exact
    np.testing.assert_array_equal(move_mask(mask, com0, com0 + (5, -7), 0.0), np.roll(mask, (-7, 5), (0, 1)))


@pytest.fixture(scope="module")
def one_template(tmp_path_factory):
    cfg = GenerateConfig(template_ids=("00002",), tasks_per_template=1, actions_per_task=12, max_scan=2000)
    return generate(tmp_path_factory.mktemp("phyre") / "t00002", cfg, workers=1, progress=False)


def test_phyre_gravity_matches_the_models_initial_value(one_template):
    """A ball still in free fall after 1 s moves down at phyre's gravity times 1 s (several balls agree)."""
    shard = one_template.shard(0)
    vy = shard.velocities[:, 1, -1, 1] / 256.0  # scene units / s after one second
    free = np.isclose(vy, vy.min(), atol=1e-4)
    assert free.sum() >= 3
    assert abs(vy.min() - PhyreNFFConfig().gravity) < 0.01


def test_brief_training_beats_nothing_moves_on_held_out_actions(one_template, tmp_path):
    """After a short training on 8 rollouts of one task, the prediction one second after the ball is placed
    is closer to the real simulator than "nothing moves" on 4 held-out actions. (Long horizons are not
    asserted: a briefly trained field lets objects pass through supports; see docs/RESULTS.md.)"""
    from nff_vision.core.checkpoint import load_model
    from nff_vision.domains.phyre.dataset import Shard

    exp = api.load_experiment(None, ["train.epochs=20", "train.batch_size=16", "train.lr=1e-3",
                                     "train.velocity_weight=1.0", "model.hidden=64", "train.checkpoint_every=100"])
    exp.val_tasks = 0
    shard = one_template.shard(0)

    def sub(ks):
        return Shard(shard.path, {k: (v[ks] if v.ndim and len(v) == len(shard) else v) for k, v in shard.arrays.items()},
                     shard.stride)

    ckpt = api.train_on_shards([sub(np.arange(8))], tmp_path / "run", exp, progress=False)
    from nff_vision.core.checkpoint import read_checkpoint

    assert read_checkpoint(ckpt)["meta"]["selected_epoch"] == 20  # the validated epoch's weights (the last here)
    model = load_model(ckpt).eval()
    res = api.evaluate_shard(model, sub(np.arange(8, 12)))
    err, still = res["center_err"][:, 1], res["center_err_static"][:, 1]
    assert np.isfinite(err).all() and still.mean() > 5  # the objects do move in the first second
    assert err.mean() < still.mean(), (err, still)
    assert res["iou"][:, 1].mean() > res["iou_static"][:, 1].mean()
    # the CLI evaluates every rollout of a dataset and writes the per-frame table as JSON
    import json

    from nff_vision.cli.main import main

    out = tmp_path / "eval.json"
    assert main(["phyre", "evaluate", "--ckpt", str(ckpt), "--data", str(one_template.root), "--json", str(out)]) == 0
    rep = json.loads(out.read_text())
    assert rep["rollouts"] == 12 and len(rep["center_err_median"]) == shard.images.shape[1]
    assert 0 <= min(rep["diverged"]) and max(rep["diverged"]) <= 1
    assert main(["phyre", "evaluate", "--ckpt", str(ckpt), "--data", str(one_template.root), "--held-out"]) == 2


def test_held_out_evaluation_needs_a_checkpoint_that_records_its_held_out_tasks(one_template, tmp_path):
    from nff_vision.core.checkpoint import save_checkpoint
    from nff_vision.core.registry import create_model

    ckpt = tmp_path / "m.pt"
    model = create_model("phyre_nff", PhyreNFFConfig(hidden=16))
    save_checkpoint(ckpt, model)
    with pytest.raises(ValueError, match="records no held-out tasks"):
        api.held_out_shards(ckpt, one_template)
    save_checkpoint(ckpt, model, meta={"val_task_ids": ["00002:999"]})
    with pytest.raises(ValueError, match="00002:999"):
        api.held_out_shards(ckpt, one_template)
    task = one_template.entries[0]["task"]
    save_checkpoint(ckpt, model, meta={"val_task_ids": [task]})
    assert api.held_out_shards(ckpt, one_template) == [0]


def test_coulomb_friction_is_bounded_by_the_normal_force_and_free_friction_is_not():
    from nff_vision.domains.phyre.model import pair_acceleration

    raw = torch.tensor([[-2.0, 50.0, 0.0], [1.0, -50.0, 0.0], [0.3, 0.2, 0.0]])
    angle = torch.tensor([0.3, 1.9, -2.4])
    normal = torch.stack([angle.cos(), angle.sin()], -1)
    tangent = torch.stack([-normal[:, 1], normal[:, 0]], -1)
    for mu in (0.4, 1.0):
        cfg = PhyreNFFConfig(friction="coulomb", friction_max=mu)
        a = pair_acceleration(raw, normal, tangent, cfg)
        f_n, f_t = (a * normal).sum(-1), (a * tangent).sum(-1)
        expected_n = torch.nn.functional.softplus(raw[:, 0]) * cfg.force_scale
        torch.testing.assert_close(f_n, expected_n)
        assert bool((f_t.abs() <= mu * f_n + 1e-6).all())
        torch.testing.assert_close(f_t[:2].abs(), mu * f_n[:2], rtol=1e-4, atol=1e-6)  # saturated: tanh(±50)
        assert f_t[0] > 0 > f_t[1]  # the network's sign picks the direction
    free = pair_acceleration(raw, normal, tangent, PhyreNFFConfig())
    assert float((free * tangent).sum(-1)[0]) == pytest.approx(50.0 * PhyreNFFConfig().force_scale, rel=1e-5)
    capped = pair_acceleration(torch.tensor([[1e4, 50.0, 0.0], [0.0, 0.0, 0.0]]), normal[:2], tangent[:2],
                               PhyreNFFConfig(friction="coulomb", accel_max=100.0))
    f_n = (capped * normal[:2]).sum(-1)
    assert float(f_n[0]) == pytest.approx(100.0, rel=1e-5)  # saturated at accel_max
    assert float(f_n[1]) == pytest.approx(100.0 * math.tanh(math.log(2) * 2.0 / 100.0), rel=1e-5)  # ≈ unchanged
    with pytest.raises(ValueError, match="accel_max"):
        PhyreNFFConfig(accel_max=-1.0)
    with pytest.raises(ValueError, match="friction must be one of"):
        PhyreNFFConfig(friction="viscous")
    with pytest.raises(ValueError, match="friction_max"):
        PhyreNFFConfig(friction="coulomb", friction_max=0.0)
    with pytest.raises(ValueError, match="contact_margin must be > 0.*force_scale=0"):
        PhyreNFFConfig(contact_margin=0.0)  # the gap features divide by it


def test_training_stopped_before_any_validated_epoch_still_writes_its_weights(one_template, tmp_path):
    """A time budget that ends inside the first epoch leaves no best.pt: model.pt holds the weights as they are."""
    from nff_vision.core.checkpoint import load_model, read_checkpoint

    exp = api.load_experiment(None, ["train.epochs=2", "train.batch_size=16", "model.hidden=16",
                                     "train.max_minutes=1e-6"])
    exp.val_tasks = 0
    ckpt = api.train_on_shards([one_template.shard(0)], tmp_path / "run", exp, progress=False)
    assert not (tmp_path / "run" / "best.pt").exists()
    ck = read_checkpoint(ckpt)
    assert "selected_epoch" not in ck["meta"] and ck["history"]["resume_at"] == [0, 1]
    assert load_model(ckpt).integrator.method == "euler"  # the paper's default, as configured


def test_broad_phase_over_movable_objects_finds_every_pair_the_all_pairs_test_finds():
    """``candidates`` queries movable objects only; its pairs are those of the all-pairs definition: a
    movable query, a valid other object or a wall whose bounding circle (or the wall) lies within
    ``contact_margin`` of the query's, in (scene, query, source) order."""
    from nff_vision.core.registry import create_model

    force = create_model("phyre_nff", {}).force
    g = torch.Generator().manual_seed(0)
    B, N, margin = 7, 9, force.cfg.contact_margin
    pos, rho = torch.rand(B, N, 2, generator=g), 0.02 + 0.1 * torch.rand(B, N, generator=g)
    valid = torch.rand(B, N, generator=g) < 0.85
    movable = (torch.rand(B, N, generator=g) < 0.4) & valid
    mov_b, mov_i = movable.nonzero(as_tuple=True)
    got = torch.stack(force.candidates(pos, rho, {"valid": valid, "mov_b": mov_b, "mov_i": mov_i}), 1).tolist()
    expected = []
    for b in range(B):
        walls = [pos[b, :, 1], 1 - pos[b, :, 1], pos[b, :, 0], 1 - pos[b, :, 0]]  # bottom, top, left, right
        for q in range(N):
            if not movable[b, q]:
                continue
            for s in range(N):
                if s != q and valid[b, s] and float((pos[b, q] - pos[b, s]).norm() - rho[b, q] - rho[b, s]) < margin:
                    expected.append([b, q, s])
            expected += [[b, q, N + k] for k in range(4) if float(walls[k][q] - rho[b, q]) < margin]
    assert got == expected
    assert 0 < len(got) < B * N * (N + 4) // 4  # the test covers both outcomes


def test_the_real_simulator_barely_overlaps_objects_by_the_models_contact_geometry(one_template):
    """Box2D keeps objects apart (to within its slop and the SDF grid's resolution), so the deepest overlap the
    model's contact geometry measures on real rollouts is small; an untrained model's predicted rollouts, whose
    contacts are far too soft to hold anything, sink deeper."""
    from nff_vision.core.registry import create_model

    model = create_model("phyre_nff", {"integrator": {"method": "verlet", "step_size": 0.05}}).eval()
    depth = api.overlap_shard(model, one_template.shard(0))
    assert depth["real"].shape == depth["predicted"].shape == (12,)
    assert float(np.median(depth["real"])) < 2.0
    assert float(np.median(depth["predicted"])) > 3 * max(float(np.median(depth["real"])), 1.0)


def test_per_member_steps_are_refused_by_name_for_the_vision_nff():
    """The vision NFF's context indexes movable objects over the whole batch, so it cannot be cut per rollout:
    the adaptive norm 'own' is refused instead of integrating the wrong objects."""
    from nff_vision.core.integrate import IntegratorConfig

    from nff_vision.domains.phyre.scenes import GRAY, scene

    model, q0, ctx = scene([(10.0, GRAY, 100.0, 150.0)], project=False)
    model.integrator = IntegratorConfig("adaptive", tol=1e-6, norm="own")
    with pytest.raises(ValueError, match="norm 'own'.*PhyreSimulator"):
        model.rollout(q0, torch.zeros_like(q0), ctx, torch.tensor([0.0, 0.1]))
