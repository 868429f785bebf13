"""``--device`` reaches every verb that rolls a model out, trains it or plans with it; a device this machine
lacks is named. With CUDA present, rollouts there agree with the CPU's."""
import numpy as np
import pytest
import torch

from nff_vision.cli.main import build_parser, main
from nff_vision.runtime import device

from ..paths import MODELS
from .test_help import _verbs

CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")

# every verb that runs a model (the others simulate, import, draw or merge records)
MODEL_VERBS = {("nbody", v) for v in ("train", "evaluate", "plan", "rollout")} | \
              {("iphyre", v) for v in ("train", "evaluate", "plan", "rollout")} | \
              {("phyre", v) for v in ("train", "train-classifier", "score", "plan", "devbench", "evaluate",
                                      "rollout", "field", "benchmark")}


def test_every_verb_that_runs_a_model_takes_a_device():
    verbs = dict(_verbs(build_parser()))
    assert MODEL_VERBS <= set(verbs)
    missing = [" ".join(v) for v in sorted(MODEL_VERBS) if not any("--device" in a.option_strings
                                                                    for a in verbs[v]._actions)]
    assert not missing, missing


def test_a_device_that_is_not_there_is_named(tmp_path, capsys):
    for spec, says in (("bogus", "is not a torch device"), ("mps", "only cpu and cuda")):
        with pytest.raises(ValueError, match=says):
            device(spec)
    assert main(["nbody", "evaluate", "--device", "gpu0", "--data", str(tmp_path)]) == 2
    assert "error: --device: device 'gpu0' is not a torch device" in capsys.readouterr().err
    if not torch.cuda.is_available():
        assert main(["iphyre", "evaluate", "--device", "cuda", "--data", str(tmp_path)]) == 2
        assert "--device: device 'cuda': CUDA is not available on this machine" in capsys.readouterr().err
        assert main(["nbody", "train", "--device", "cuda", "--out", str(tmp_path / "run")]) == 2
        assert not (tmp_path / "run").exists()


@CUDA
def test_nbody_and_iphyre_rollouts_on_cuda_agree_with_the_cpu(tmp_path):
    from nff_vision.core.checkpoint import load_model
    from nff_vision.domains.iphyre import plan as iplan
    from nff_vision.domains.nbody.api import evaluate
    from nff_vision.domains.nbody.generate import generate

    scene = iplan.initial_scene("support")
    acts = iplan.draw_candidates(len(iplan.eliminable_centres("support")), 8, np.random.default_rng(0))
    scores = [iplan.score(load_model(MODELS / "iphyre" / "nff.pt", d, domain="iphyre"), scene, "support", acts)
              for d in ("cpu", "cuda")]
    np.testing.assert_allclose(scores[1], scores[0], atol=1e-3)
    generate(tmp_path, ["within"], workers=1, scale=0.01)
    res = [evaluate(MODELS / "nbody" / "nff.pt", tmp_path, 20, d, settings=("within_T",)) for d in ("cpu", "cuda")]
    assert res[1]["within_T"]["rmse"] == pytest.approx(res[0]["within_T"]["rmse"], rel=1e-3)


@CUDA
def test_phyre_rollouts_and_the_classifier_on_cuda_agree_with_the_cpu():
    from nff_vision.core.checkpoint import load_model
    from nff_vision.domains.phyre.api import predict_states
    from nff_vision.domains.phyre.states import SCENE, BankBuilder

    from nff_vision.domains.phyre.scenes import BLACK, GRAY, bar, disc

    bank = BankBuilder()
    ids = np.array([[bar(bank), disc(bank, 10.0), disc(bank, 20.0)]] * 2)  # a ball falls onto a fixed bar
    xy = np.array([[[128, 80], [128, 40], [60, 30]], [[128, 80], [100, 50], [170, 20]]], np.float32) / SCENE
    st = {"q": np.concatenate([xy, np.zeros((2, 3, 1), np.float32)], -1)[:, None], "obj_id": ids,
          "color": np.array([[BLACK, 1, GRAY]] * 2), "theta0": np.zeros((2, 3), np.float32)}
    pred = [predict_states(load_model(MODELS / "phyre" / "nff.pt", d, domain="phyre"), st, bank, 17)
            for d in ("cpu", "cuda")]
    np.testing.assert_allclose(pred[1]["com"], pred[0]["com"], atol=0.5)  # px, after 17 s of contacts
    assert (np.abs(pred[0]["com"][:, -1, 1:, 1] - pred[0]["com"][:, 0, 1:, 1]) > 5).any()  # something fell
    p = []
    for d in ("cpu", "cuda"):
        clf = load_model(MODELS / "phyre" / "classifier.pt", d, domain="phyre").attach(bank.build())
        p.append(clf.predict(torch.from_numpy(ids), torch.from_numpy(st["color"]),
                             torch.from_numpy(pred[0]["com"]).float(), torch.from_numpy(pred[0]["rotation"]).float()))
    assert p[1].device.type == "cpu"
    np.testing.assert_allclose(p[1].numpy(), p[0].numpy(), atol=1e-3)
