"""Contact geometry from masks: signed distances, boundary samples, gaps to objects and walls."""
import math

import numpy as np
import pytest
import torch

from nff_vision.domains.phyre import contact
from nff_vision.domains.phyre.states import BankBuilder

from .test_model import jar_like_mask


def _bank_with(mask, disc=0.0):
    rows, cols = np.nonzero(mask)
    com = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
    b = BankBuilder()
    b.add(("t", 0), mask, com, disc)
    return b.build(), com, rows, cols


def test_mask_sdf_matches_the_brute_force_distance_outside_and_is_negative_inside():
    mask = jar_like_mask()
    bank, com, rows, cols = _bank_with(mask)
    pix = np.stack([cols + 0.5, rows + 0.5], 1)
    pts = np.random.default_rng(0).uniform(com - 70, com + 70, (1500, 2))
    value, grad = contact.grid_sdf(bank.sdf, torch.ones(len(pts), dtype=torch.long),
                                   torch.tensor((pts - com) / 256, dtype=torch.float32))
    value = value.numpy() * 256
    true = np.sqrt(((pts[:, None] - pix[None]) ** 2).sum(-1)).min(1) - 0.5
    inside = mask[pts[:, 1].astype(int), pts[:, 0].astype(int)]
    far = ~inside & (true > 3)
    err = np.abs(value[far] - true[far])
    # bilinear on 4-px cells: sub-pixel on average, at most half a cell at the ridges (inside the jar)
    assert err.mean() < 0.25 and err.max() < contact.CELL / 2
    assert (value[inside] < 1.5).all()
    # the gradient points away from the object: one more pixel along it, about one more pixel away
    g = grad.numpy()[far]
    assert np.median(np.linalg.norm(g, axis=1)) > 0.9


def test_the_fine_sdf_reads_every_pixel_near_a_mask_and_resolves_a_line_thinner_than_a_coarse_cell():
    mask = jar_like_mask()
    mask[40:43, 20:236] = True  # and a 3-px line, phyre's thinnest static objects
    bank, com, rows, cols = _bank_with(mask)
    pix = np.stack([cols + 0.5, rows + 0.5], 1)
    pts = np.random.default_rng(1).uniform([10, 30], [246, 200], (3000, 2))
    ids = torch.ones(len(pts), dtype=torch.long)
    p = torch.tensor((pts - com) / 256, dtype=torch.float32)
    fine, grad = (t.numpy() for t in contact.fine_grid_sdf(bank.fine, ids, p))
    coarse = contact.grid_sdf(bank.sdf, ids, p)[0].numpy()
    true = np.sqrt(((pts[:, None] - pix[None]) ** 2).sum(-1)).min(1) - 0.5
    near = (true > 1) & (true < contact.FINE_PAD)  # (within a pixel the surface is a square's, not a disc's)
    err = np.abs(fine[near] * 256 - true[near])
    assert err.mean() < 0.05 and err.max() < 0.5  # bilinear between the mask's own pixel centres (corners)
    assert np.abs(coarse[near] * 256 - true[near]).mean() > 0.2  # the coarse grid: 4-px cells on a rounded canvas
    assert np.median(np.linalg.norm(grad[near], axis=1)) > 0.9
    # inside the line, 1 px below its top: the fine SDF reads about -1 px; the coarse grid misses the overlap
    probe = torch.tensor([[(x - com[0]) / 256, (42.0 - com[1]) / 256] for x in range(40, 220, 7)], dtype=torch.float32)
    one = torch.ones(len(probe), dtype=torch.long)
    assert (contact.fine_grid_sdf(bank.fine, one, probe)[0].numpy() * 256 < -0.5).all()
    assert (contact.grid_sdf(bank.sdf, one, probe)[0].numpy() * 256 > -0.5).mean() > 0.5
    # far from the mask (off its box), the distance to the box still grows
    far = torch.tensor([[0.0, 0.9], [0.0, 0.95]])
    v = contact.fine_grid_sdf(bank.fine, torch.ones(2, dtype=torch.long), far)[0]
    assert float(v[1] - v[0]) * 256 == pytest.approx(0.05 * 256, abs=0.5)


def test_an_empty_mask_gets_a_fine_sdf_that_is_far_everywhere():
    grid, origin = contact.fine_sdf(np.zeros((256, 256), bool), np.array([128.0, 128.0]))
    assert (grid > 0).all() and np.isfinite(origin).all()


def test_a_diverged_nan_point_reads_the_sdf_without_changing_the_finite_ones():
    bank, com, _, _ = _bank_with(jar_like_mask())
    pts = torch.tensor([[0.01, -0.02], [0.05, 0.03]])
    ids = torch.ones(3, dtype=torch.long)
    value, grad = contact.grid_sdf(bank.sdf, ids, torch.cat([pts, torch.tensor([[float("nan"), 0.0]])]))
    alone = contact.grid_sdf(bank.sdf, ids[:2], pts)
    assert torch.equal(value[:2], alone[0]) and torch.equal(grad[:2], alone[1])  # no index error, same numbers


def test_boundary_samples_lie_on_the_outline_and_start_at_the_extremes():
    mask = np.zeros((256, 256), bool)
    mask[100:106, 50:150] = True  # a horizontal bar
    bank, com, *_ = _bank_with(mask)
    pts = bank.points[0].numpy() * 256 + com
    assert len(pts) == contact.K_POINTS
    assert mask[(pts[:, 1]).astype(int), (pts[:, 0]).astype(int)].all()
    ends = sorted(pts[:2, 0])
    assert ends[0] < 52 and ends[1] > 148  # the two ends first (farthest-point sampling)


def _contact(q_pos, q_points, q_pad, s_pos, s_kind, s_radius=0.0, s_angle=0.0, sdf=None, q_angle=0.0):
    t = lambda x: torch.tensor([x], dtype=torch.float32)  # noqa: E731
    sdf = torch.zeros(1, contact.GRID, contact.GRID, dtype=torch.float16) if sdf is None else sdf
    return contact.pair_contact(torch.tensor([q_pos], dtype=torch.float32), t(math.cos(q_angle)), t(math.sin(q_angle)),
                                torch.tensor(q_points, dtype=torch.float32)[None], t(q_pad),
                                torch.tensor([s_pos], dtype=torch.float32), t(math.cos(s_angle)), t(math.sin(s_angle)),
                                torch.tensor([s_kind]), t(s_radius), torch.tensor([1 if sdf.shape[0] > 1 else 0]), sdf)


def test_disc_disc_and_wall_gaps_are_exact():
    centre = np.zeros((contact.K_POINTS, 2))
    c = _contact((0.5, 0.4), centre, 0.05, (0.6, 0.5), 1, s_radius=0.08)
    d = math.hypot(0.1, 0.1)
    assert abs(float(c["gap"]) - (d - 0.13)) < 1e-6
    np.testing.assert_allclose(c["normal"][0].numpy(), [-1 / math.sqrt(2), -1 / math.sqrt(2)], atol=1e-6)
    np.testing.assert_allclose(c["arm"][0].numpy(), [0.05 / math.sqrt(2), 0.05 / math.sqrt(2)], atol=1e-6)
    # a tilted bar above the floor: the gap is its lowest corner's height
    corners = np.array([[-0.2, -0.01], [0.2, -0.01], [0.2, 0.01], [-0.2, 0.01]] * 3)
    c = _contact((0.5, 0.3), corners, 0.0, (0.5, 0.0), 2, q_angle=0.4)
    low = min(0.3 + math.sin(0.4) * x + math.cos(0.4) * y for x, y in corners)
    assert abs(float(c["gap"]) - low) < 1e-6
    np.testing.assert_allclose(c["normal"][0].numpy(), [0, 1], atol=1e-6)
    for kind, pos, gap in ((3, (0.5, 0.9), 0.1 - 0.05), (4, (0.2, 0.5), 0.2 - 0.05), (5, (0.7, 0.5), 0.3 - 0.05)):
        assert abs(float(_contact(pos, centre, 0.05, (0, 0), kind)["gap"]) - gap) < 1e-6


def test_gap_to_a_mask_turns_with_the_source():
    """A disc touching a bar's end: rotating the bar and the disc's position together keeps the gap."""
    mask = np.zeros((256, 256), bool)
    mask[125:131, 78:178] = True  # 100 x 6 px bar centred at (128, 128)
    bank, com, *_ = _bank_with(mask)
    centre = np.zeros((contact.K_POINTS, 2))
    q = np.array([0.0, 20 / 256])  # a disc of radius 5 px, 20 px above the bar's centre
    g0 = float(_contact(tuple(com / 256 + q), centre, 5 / 256, tuple(com / 256), 0, sdf=bank.sdf)["gap"]) * 256
    assert abs(g0 - (20 - 3 - 5)) < 1.0
    a = 0.7
    rq = np.array([math.cos(a) * q[0] - math.sin(a) * q[1], math.sin(a) * q[0] + math.cos(a) * q[1]])
    c = _contact(tuple(com / 256 + rq), centre, 5 / 256, tuple(com / 256), 0, s_angle=a, sdf=bank.sdf)
    assert abs(float(c["gap"]) * 256 - g0) < 0.5
    np.testing.assert_allclose(c["normal"][0].numpy(), [-math.sin(a), math.cos(a)], atol=0.05)
