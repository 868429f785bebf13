"""Object-mask videos of one's own: the real simulator's masks, imported as plain videos, give back phyre's
motions; the imported dataset trains, evaluates and is drawn through the CLI; bad files are named."""
import json

import numpy as np
import pytest

from nff_vision.cli.main import main
from nff_vision.domains.phyre.dataset import GenerateConfig, PhyreDataset, generate
from nff_vision.domains.phyre.mask_video import disc_radius, import_videos
from nff_vision.domains.phyre.states import disc_radii, shard_angles
from nff_vision.io import DataFileError

# template 00010: a ball that knocks a bar over (turns of up to ~85 degrees in a second)
REAL = GenerateConfig(split="test", template_ids=("00010",), tasks_per_template=2, actions_per_task=2, max_scan=600)


def plain_video(shard, path, **extra):
    """A real shard's rollouts as the plain file a user would bring: per-object masks and colours only."""
    fields = {"masks": np.stack([shard.masks(k) for k in range(len(shard))]),
              "colors": shard.colors().astype(np.int64), "dt": 1.0, "lengths": shard.lengths.astype(np.int64),
              "status": shard.statuses.astype(np.int64), "task": shard.task}
    np.savez_compressed(path, **{**fields, **extra})
    return path


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    root = tmp_path_factory.mktemp("import")
    ds = generate(root / "real", REAL, workers=1, progress=False)
    files = [plain_video(ds.shard(i), root / f"video{i}.npz") for i in range(len(ds))]
    return ds, files, root


def test_imported_masks_give_back_the_simulators_motions(real):
    ds, files, root = real
    imported = import_videos(files, root / "imported")
    assert [e["task"] for e in imported.entries] == [e["task"] for e in ds.entries]
    for i in range(len(ds)):
        true, imp = ds.shard(i), imported.shard(i)
        colors = true.colors()
        moving = ~np.isin(colors, (4, 6))
        np.testing.assert_array_equal(imp.masks(0), true.masks(0))  # stored, bit-packed, exactly
        for k in range(len(true)):
            n = int(true.lengths[k])
            com_err = np.abs(imp.features[k, :n, moving, :2] - true.features[k, :n, moving, :2]).max() * 256
            assert com_err < 2.0, com_err  # px: the mask's centroid is phyre's centre of mass
            discs = disc_radii(true.shapes(k))
            bodies = moving & (discs == 0)
            turn_true = shard_angles(true)[k, :n, bodies] - shard_angles(true)[k, :1, bodies]
            turn_imp = shard_angles(imp)[k, :n, bodies] - shard_angles(imp)[k, :1, bodies]
            assert np.degrees(np.abs(turn_imp - turn_true)).max() < 2.0
            speed_err = np.linalg.norm(imp.velocities[k, :n][:, moving, :2] - true.velocities[k, :n][:, moving, :2], axis=-1)
            assert np.median(speed_err) < 5.0  # px/s, central differences 1 s apart
        masks0 = true.masks(0, slice(0, 1))[0]
        found = np.array([disc_radius(m) for m in masks0])
        np.testing.assert_allclose(found, disc_radii(true.shapes(0)), atol=0.3)  # discs found, bars are not
    assert any(np.degrees(np.abs(shard_angles(ds.shard(i)))).max() > 20 for i in range(len(ds)))  # something turned


def test_an_imported_dataset_trains_evaluates_and_is_drawn_through_the_cli(real, tmp_path, capsys):
    _, files, _ = real
    data, run = tmp_path / "mine", tmp_path / "run"
    assert main(["phyre", "import", "--npz", *map(str, files), "--out", str(data)]) == 0
    assert "2 task(s), 4 videos, frames 1 s apart" in capsys.readouterr().out
    assert main(["phyre", "train", "--data", str(data), "--out", str(run), "--set", "train.epochs=1",
                 "model.hidden=32"]) == 0
    assert main(["phyre", "evaluate", "--ckpt", str(run / "model.pt"), "--data", str(data),
                 "--json", str(tmp_path / "eval.json")]) == 0
    res = json.loads((tmp_path / "eval.json").read_text())
    assert res["rollouts"] == 4 and all(np.isfinite(res["center_err"]))
    assert res["center_err_static"][-1] > 5  # the videos do move: the error measures something
    assert main(["phyre", "show", "--data", str(data), "--out", str(tmp_path / "video.gif")]) == 0
    assert (tmp_path / "video.gif").stat().st_size > 1000
    # no 'status' given: the outcome is unknown, and the solved/not-solved classifier refuses to learn from it
    bare = plain_video(PhyreDataset(data).shard(0), tmp_path / "bare.npz", task="bare:000")
    with np.load(bare) as z:
        np.savez(bare, **{k: z[k] for k in z.files if k != "status"})
    assert main(["phyre", "import", "--npz", str(bare), "--out", str(tmp_path / "bare")]) == 0
    assert main(["phyre", "train-classifier", "--data", str(tmp_path / "bare"), "--out", str(tmp_path / "c")]) == 2
    assert "task bare:000 (1 task(s) in all) has rollouts of unknown outcome" in capsys.readouterr().err


def test_a_bad_video_file_is_named_by_file_and_field(real, tmp_path):
    _, files, _ = real
    with np.load(files[0]) as z:
        good = {k: z[k] for k in z.files}
    cases = {"masks": ({"masks": good["masks"][..., :128]}, "field 'masks' has shape"),
             "colors": ({"colors": good["colors"] + 6}, "field 'colors' must be"),
             "dt": ({"dt": 0.01}, "field 'dt' is 0.01"),
             "task": ({"task": "no colon"}, "field 'task' is 'no colon'"),
             "empty": ({"masks": np.where(np.arange(good["masks"].shape[2])[None, None, :, None, None] == 1, False,
                                          good["masks"])}, "object 1 has no pixel in frame 0 of video 0")}
    for name, (change, says) in cases.items():
        path = tmp_path / f"{name}.npz"
        np.savez(path, **{**good, **change})
        with pytest.raises(DataFileError, match=f"{name}.npz: {says}" if name != "empty" else says):
            import_videos([path], tmp_path / f"out_{name}")
        assert not (tmp_path / f"out_{name}").exists()  # nothing written for a bad file
    with pytest.raises(DataFileError, match="is in more than one file"):
        import_videos([files[0], files[0]], tmp_path / "twice")


def test_the_example_video_imports_and_shows_its_bar_knocked_over(tmp_path):
    """data/examples/mask_video.npz (one real rollout of 00010:495 as masks only) needs no simulator."""
    from ..paths import REPO

    ds = import_videos([REPO / "data" / "examples" / "mask_video.npz"], tmp_path / "example")
    shard = ds.shard(0)
    assert ds.entries[0]["task"] == "00010:495" and shard.masks(0).shape == (17, 6, 256, 256)
    turns = np.degrees(np.abs(shard_angles(shard)[0, -1] - shard_angles(shard)[0, 0]))
    assert turns[2] > 20  # the gray bar tips over
    found = np.array([disc_radius(m) for m in shard.masks(0, slice(0, 1))[0]])
    assert (found[4:] > 5).all() and (found[:4] == 0).all()  # the green and red balls are discs, the rest not


def test_a_datasets_digest_follows_its_shards_bytes(tmp_path):
    """Two imports of the same video have one digest; a shard whose bytes differ changes it."""
    import json

    from nff_vision.domains.phyre.dataset import PhyreDataset

    from ..paths import REPO

    video = REPO / "data" / "examples" / "mask_video.npz"
    a, b = (import_videos([video], tmp_path / name) for name in ("a", "b"))
    assert a.digest() == b.digest() == a.summary()["digest"] and len(a.digest()) == 64
    manifest = tmp_path / "b" / "manifest.json"
    m = json.loads(manifest.read_text())
    m["shards"][0]["sha256"] = "0" * 64  # as if the shard had other bytes
    manifest.write_text(json.dumps(m))
    assert PhyreDataset(tmp_path / "b").digest() != a.digest()
