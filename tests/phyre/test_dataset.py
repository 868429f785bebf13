"""Dataset generation through the real phyre: protocol, format, resumption and corruption."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import dataclasses

import numpy as np
import pytest
import torch

from nff_vision.core.checkpoint import read_checkpoint
from nff_vision.domains.phyre.api import (ClassifierExperiment, evaluate, evaluate_scorers, one_second_step,
                                         train_classifier)
from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.domains.phyre.dataset import GenerateConfig, PhyreDataset, action_cache, generate, plan_tasks
from nff_vision.domains.phyre.states import states_from_shards
from nff_vision.io import DataFileError

from ..paths import MODELS

TINY = GenerateConfig(template_ids=("00000", "00012"), tasks_per_template=2, actions_per_task=4, max_scan=600)


def files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("phyre") / "tiny"
    return generate(out, TINY, workers=2, progress=False)


def test_cache_is_phyres_sampler(tmp_path):
    with PhyreWorker() as w:
        cache = action_cache(w, 2000, 42, cache_dir=tmp_path)
        np.testing.assert_array_equal(cache, w.action_cache(2000, 42))
    assert cache.shape == (2000, 3) and cache.dtype == np.float32
    # read back from disk (no worker needed the second time)
    np.testing.assert_array_equal(action_cache(None, 2000, 42, cache_dir=tmp_path), cache)


def test_protocol_plan(tiny):
    with PhyreWorker() as w:
        fold = w.get_fold("ball_cross_template", 1)
    default = plan_tasks(fold, GenerateConfig())
    assert len(default) == 400 and len({t.split(":")[0] for t in default}) == 20
    assert not set(default) & set(fold["test"])  # train + dev only
    assert plan_tasks(fold, GenerateConfig()) == default  # deterministic
    assert tiny.manifest["tasks"] == plan_tasks(fold, TINY)
    # the within-template setup plans the same way: 20 of its templates, tasks of its train + dev split only
    with PhyreWorker() as w:
        within = w.get_fold("ball_within_template", 1)
    plan = plan_tasks(within, GenerateConfig(setup="ball_within_template"))
    assert len(plan) == 400 and len({t.split(":")[0] for t in plan}) == 20
    assert not set(plan) & set(within["test"])
    test_plan = plan_tasks(within, GenerateConfig(setup="ball_within_template", split="test", tasks_per_template=5))
    assert set(test_plan) <= set(within["test"]) and len(test_plan) == 100


def test_shards_hold_balanced_padded_rollouts(tiny):
    assert tiny.complete and len(tiny) == 4
    info = tiny.summary()
    assert info["trajectories"] == 16
    n_static = 0
    for shard in tiny:
        assert len(shard) == 4
        # 2 solved + 2 unsolved where the scan found them, topped up with unsolved otherwise
        assert (shard.statuses == 1).sum() <= 2
        T = shard.images.shape[1]
        assert T == 17
        for k in range(len(shard)):
            n = int(shard.lengths[k])
            assert n == T or shard.statuses[k] == 1  # only solved rollouts stop early
            # padding repeats the last real frame: no blank frames that would reveal the label
            assert (shard.images[k, n:] == shard.images[k, n - 1]).all()
            assert np.abs(shard.velocities[k, 0]).max() == 0  # every rollout starts at rest
        static = np.isin(shard.colors(), (4, 6))  # purple and black objects never move
        n_static += static.sum()
        assert (shard.velocities[:, :, static] == 0).all()
        assert (shard.poses[:, :, static] == shard.poses[:1, :1, static]).all()
    assert n_static > 0


def test_velocities_are_per_step_differences(tiny):
    shard = tiny.shard(0)
    with PhyreWorker() as w:
        handle, _, _ = w.init([shard.task])
        k = 0
        fine = w.simulate(handle, 0, shard.actions[k:k + 1].astype(np.float64), stride=1, need_images=False,
                          need_featurized_objects=True).features
    for frame in range(1, int(shard.lengths[k])):
        step = frame * 60
        expect = (fine[step, :, :2].astype(np.float64) - fine[step - 1, :, :2]) * 256 * 60
        np.testing.assert_allclose(shard.velocities[k, frame, :, :2], expect, rtol=1e-5, atol=1e-3)


def test_dense_rollouts_thinned_to_one_second_are_the_sparse_ones(tmp_path):
    """The same actions recorded every 0.1 s and every 1 s: every tenth dense frame is the sparse frame (what
    the classifier trains on from dense data), lengths included (solved rollouts end early). Angles agree up
    to whole turns: a ball rolls more than half a turn in 1 s, so only the dense frames unwrap it right."""
    cfg = dataclasses.replace(TINY, template_ids=("00000",), tasks_per_template=1)
    sparse = generate(tmp_path / "sparse", cfg, workers=1, progress=False)
    dense = generate(tmp_path / "dense", dataclasses.replace(cfg, stride=6), workers=1, progress=False)
    a, bank = states_from_shards([sparse.shard(0, images=False)])[:2]
    b = states_from_shards([dense.shard(0, images=False)])[0]
    assert b.n_frames == 167 and (a.length < 17).any()  # some rollouts solve before the 17th second
    assert (a.dt, b.dt) == (1.0, 0.1)  # each shard knows its frame interval; one set of them shares one
    assert dense.shard(0).every(10).stride == sparse.shard(0).stride == 60
    with pytest.raises(ValueError, match=r"frames 0.1 s apart, the shards before it 1 s"):
        states_from_shards([sparse.shard(0, images=False), dense.shard(0, images=False)])
    thin = b.every(one_second_step(6, dense.root))
    assert thin.dt == pytest.approx(1.0) and thin.q.shape == a.q.shape
    torch.testing.assert_close(thin.length, a.length)
    real = torch.arange(17)[None, :] < a.length[:, None]  # [S, T]; padding repeats each one's last frame
    torch.testing.assert_close(thin.q[..., :2][real], a.q[..., :2][real])
    torch.testing.assert_close(thin.qd[real], a.qd[real])
    rho = torch.from_numpy(bank.extent(a.ctx["obj_id"].numpy())).float()[:, None]  # [S, 1, N]
    turns = ((thin.q[..., 2] - a.q[..., 2]) / (2 * np.pi * rho))[real]
    torch.testing.assert_close(turns, turns.round(), atol=1e-3, rtol=0)
    assert (turns.round().abs() >= 1).any()  # the sparse frames miss a turn of the rolling ball
    s, d = sparse.shard(0), dense.shard(0).every(10)  # the shard itself, images included
    np.testing.assert_array_equal(d.lengths, s.lengths)
    for r in range(len(s)):
        n = int(s.lengths[r])
        np.testing.assert_array_equal(d.images[r, :n], s.images[r, :n])
        np.testing.assert_allclose(d.poses[r, :n], s.poses[r, :n])
    assert dense.shard(0).every(1).images.shape[1] == 167
    ckpt = MODELS / "phyre" / "nff.pt"  # the prediction metrics read dense data at the 1-s frames too
    want, got = (evaluate(ckpt, ds.root, progress=False) for ds in (sparse, dense))
    for key in ("center_err_median", "center_err_static_median", "iou", "iou_static"):
        np.testing.assert_allclose(got[key], want[key], rtol=1e-5, atol=1e-6)
    exp = ClassifierExperiment(model_config={"dim": 16, "depth": 1, "heads": 2}, val_tasks=0)
    exp.train.epochs, exp.train.batch_size = 1, 4
    out = train_classifier(dense.root, tmp_path / "clf", exp, progress=False)  # sees 17 frames 1 s apart
    assert read_checkpoint(out)["meta"]["n_train"] == 4
    # the scorers' metrics read the same 1-s frames of either recording; on real rollouts the analytic
    # scorer is phyre's own label (99.4 % on cross fold 1's tasks)
    want, got = (evaluate_scorers(ckpt, out, ds.root, progress=False) for ds in (sparse, dense))
    assert got["rollouts"] == want["rollouts"] == len(s) and got["tasks"] == 1
    for key in ("classifier_true", "classifier_nff", "analytic_true", "analytic_nff"):
        assert got[key]["accuracy"] == want[key]["accuracy"], key
        # the angles differ by whole turns (above), which moves the rendered masks by float rounding only
        assert got[key]["brier"] == pytest.approx(want[key]["brier"], abs=1e-3), key
    assert got["analytic_true"]["accuracy"] == 1.0
    with pytest.raises(ValueError, match="divides 60, not 7"):
        one_second_step(7, "data/x")


def test_killed_generation_resumes_to_identical_bytes(tiny, tmp_path):
    out = tmp_path / "resumed"
    cmd = [sys.executable, "-m", "nff_vision.cli.main", "phyre", "generate", "--template-ids", "00000,00012",
           "--tasks-per-template", "2", "--actions-per-task", "4", "--max-scan", "600", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / "shards").glob("*.npz")) and proc.poll() is None:
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its phyre workers, mid-run
    proc.wait()
    partial = len(list((out / "shards").glob("*.npz")))
    assert 1 <= partial < 4, "the kill came too late to interrupt the run"
    resumed = generate(out, TINY, workers=2, progress=False)
    assert resumed.complete
    assert files(out) == files(tiny.root)


def test_corrupt_shard_is_named_and_regenerated(tiny, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(tiny.root, out)
    victim = out / tiny.entries[1]["file"]
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    with pytest.raises(DataFileError, match=victim.name):
        PhyreDataset(out).shard(1)
    generate(out, TINY, workers=1, progress=False)
    assert files(out) == files(tiny.root)


def test_resume_with_another_config_is_refused(tiny, tmp_path):
    import shutil

    out = tmp_path / "other"
    shutil.copytree(tiny.root, out)
    with pytest.raises(ValueError, match="different config"):
        generate(out, GenerateConfig(template_ids=("00000",), tasks_per_template=1), workers=1, progress=False)


def test_show_writes_pictures(tiny, tmp_path):
    from nff_vision.cli.main import main

    png, gif = tmp_path / "t.png", tmp_path / "s.gif"
    assert main(["phyre", "show", "--data", str(tiny.root), "--index", "1", "--masks", "--out", str(png)]) == 0
    task = tiny.entries[0]["task"]
    assert main(["phyre", "show", "--task", task, "--action", "0.5,0.9,0.2", "--out", str(gif)]) == 0
    import imageio.v2 as imageio

    assert imageio.imread(png).ndim == 3 and len(imageio.mimread(gif)) > 1
    assert main(["phyre", "show", "--task", task, "--action", "0.5,2", "--out", str(png)]) == 2


def test_evaluating_an_unfinished_dataset_says_it_is_incomplete(tiny, tmp_path, capsys):
    import json
    import shutil

    from nff_vision.cli.main import main

    out = tmp_path / "partial"
    shutil.copytree(tiny.root, out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["shards"] = manifest["shards"][:3]  # as a killed generation leaves it
    (out / "manifest.json").write_text(json.dumps(manifest))
    ckpt = MODELS / "phyre" / "nff.pt"
    assert main(["phyre", "evaluate", "--ckpt", str(ckpt), "--data", str(out)]) == 2
    assert f"{out}: incomplete dataset, 3 of 4 task shards written" in capsys.readouterr().err


def test_the_action_cache_lives_in_the_users_cache_not_the_install_tree(monkeypatch, tmp_path):
    from nff_vision.domains.phyre import dataset

    monkeypatch.setenv("NFF_VISION_CACHE", str(tmp_path / "mine"))
    assert dataset.user_cache_dir() == tmp_path / "mine" / "phyre"
    monkeypatch.delenv("NFF_VISION_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert dataset.user_cache_dir() == tmp_path / "xdg" / "nff_vision" / "phyre"
    package = Path(dataset.__file__).resolve().parents[3]
    assert package not in dataset.CACHE_DIR.parents


def test_a_shard_read_without_images_holds_the_same_states(tiny):
    full, lean = tiny.shard(1), tiny.shard(1, images=False)
    assert "images" not in lean.arrays and set(full.arrays) - set(lean.arrays) == {"images"}
    for name in lean.arrays:
        np.testing.assert_array_equal(lean.arrays[name], full.arrays[name])
