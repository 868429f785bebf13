"""Per-object masks against the real phyre: its per-object raster and its rendered images."""
import numpy as np
import pytest

from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.domains.phyre.masks import ObjectShapes, compose, object_colors, rasterize

# several templates, with repeated colours (00018, 00023: several gray dynamic objects), jars, sticks
TEMPLATES = ("00000", "00002", "00012", "00013", "00018", "00019", "00023")


@pytest.fixture(scope="module")
def worker():
    with PhyreWorker() as w:
        yield w


@pytest.fixture(scope="module")
def rollouts(worker):
    fold = worker.get_fold("ball_cross_template", 1)
    ids = sorted(set(fold["train"]) | set(fold["dev"]) | set(fold["test"]))
    tasks = [next(t for t in ids if t.startswith(p)) for p in TEMPLATES]
    handle, _, _ = worker.init(tasks)
    cache = worker.action_cache(400, seed=42)
    return tasks, [worker.collect(handle, i, cache, 1, 1, max_scan=400) for i in range(len(tasks))]


def test_masks_reproduce_phyre_images_and_rasters(worker, rollouts):
    tasks, rolls = rollouts
    checked = 0
    for task, roll in zip(tasks, rolls):
        assert len(roll.statuses) >= 1, task
        starts = np.concatenate([[0], np.cumsum(roll.lengths)])
        for k in range(len(roll.statuses)):
            images = roll.images[starts[k]:starts[k + 1]]
            feats = roll.features[starts[k]:starts[k + 1]]
            masks = rasterize(roll.shapes(k), roll.poses[starts[k]:starts[k + 1]])
            assert masks.shape == (len(images), feats.shape[1], 256, 256)
            # union = non-background pixels, and drawing in phyre's order gives phyre's image exactly
            np.testing.assert_array_equal(masks.any(1), images > 0, err_msg=task)
            np.testing.assert_array_equal(compose(masks, object_colors(feats[0])), images, err_msg=task)
            for t in sorted({0, len(images) // 2, len(images) - 1}):
                raster = worker.raster(feats[t]) > 0
                np.testing.assert_array_equal(masks[t], raster, err_msg=f"{task} rollout {k} frame {t}")
                checked += 1
            assert (masks.sum((2, 3)) > 0).all(), f"{task}: an object without pixels"
    assert checked >= 2 * len(tasks)


def test_several_same_coloured_objects_are_separated(rollouts):
    tasks, rolls = rollouts
    roll = rolls[tasks.index(next(t for t in tasks if t.startswith("00018")))]
    colors = object_colors(roll.features[0])
    gray = np.flatnonzero(colors == 5)
    assert len(gray) >= 2
    masks = rasterize(roll.shapes(0), roll.poses[:1])[0]
    areas = masks[gray].sum((1, 2))
    assert (areas > 0).all()
    overlap = masks[gray[0]] & masks[gray[1]]
    assert overlap.sum() < 0.05 * areas.min()  # two objects, not one blob split by colour


def test_discs_match_phyre_including_their_pole_pixels(worker):
    """phyre grows each row of a disc from the column under its centre; random discs must match exactly."""
    rng = np.random.default_rng(0)
    feats = np.zeros((60, 14), np.float32)
    feats[:, 0:2] = rng.uniform(0.05, 0.95, (60, 2))
    feats[:, 2] = rng.uniform(0, 1, 60)
    feats[:, 3] = rng.uniform(4, 64, 60) / 256
    feats[:, 4] = 1  # ball
    feats[::2, 8] = 1  # red (the user's ball)
    feats[1::2, 12] = 1  # gray
    for f in feats:
        shapes = ObjectShapes.from_arrays(worker.geometry(f[None]))
        pose = np.array([[[np.float64(f[0]) * 256, np.float64(f[1]) * 256, np.float64(f[2]) * 2 * np.pi]]])
        np.testing.assert_array_equal(rasterize(shapes, pose)[0, 0], worker.raster(f[None])[0] > 0)


def test_rasterize_rejects_bad_poses(rollouts):
    shapes = rollouts[1][0].shapes(0)
    with pytest.raises(ValueError, match=r"\[T, N, 3\]"):
        rasterize(shapes, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        rasterize(shapes, np.full((1, shapes.n_objects, 3), np.nan))
