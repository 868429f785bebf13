"""Bad input on the command line: an error naming the field, exit status 2, no traceback."""
import json

from nff_vision.cli.main import main
from nff_vision.domains.nbody.generate import generate

from ..paths import MODELS



def test_a_wrong_type_or_unknown_key_in_set_is_named_as_typed(tmp_path, capsys):
    assert main(["nbody", "train", "--set", "train.epochs=1.5", "--out", str(tmp_path / "run")]) == 2
    assert "error: train.epochs must be an integer, got 1.5" in capsys.readouterr().err
    assert main(["nbody", "train", "--set", "model.hiden=3", "--out", str(tmp_path / "run")]) == 2
    assert "override 'model.hiden=3': unknown key 'hiden'" in capsys.readouterr().err
    assert main(["phyre", "devbench", "--set", "model.project_contacts=maybe", "--out", str(tmp_path / "b")]) == 2
    assert "error: model.project_contacts must be true or false, got 'maybe'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists() and not (tmp_path / "b").exists()


def test_a_training_config_that_cannot_train_is_refused_before_any_file_is_written(tmp_path, capsys):
    assert main(["nbody", "train", "--set", "train.epochs=-1", "--out", str(tmp_path / "run")]) == 2
    assert "error: train.epochs must be >= 1, got -1" in capsys.readouterr().err
    assert main(["nbody", "train", "--set", "train.segment=1", "--out", str(tmp_path / "run")]) == 2
    assert "error: train.segment must be >= 2, got 1" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_nbody_data_that_is_missing_misnamed_or_too_short_is_named(tmp_path, capsys):
    ckpt = str(MODELS / "nbody" / "nff.pt")
    assert main(["nbody", "evaluate", "--ckpt", ckpt, "--data", str(tmp_path / "nowhere")]) == 2
    assert f"error: {tmp_path / 'nowhere'}: no such file or directory" in capsys.readouterr().err
    small = tmp_path / "small"
    generate(small, ["within"], workers=1, scale=0.02, progress=False)
    (small / "within.npz").rename(small / "mine.npz")
    assert main(["nbody", "evaluate", "--ckpt", ckpt, "--data", str(small)]) == 2
    err = capsys.readouterr().err
    assert "no within.npz or cross.npz (it holds ['mine.npz'])" in err and "Traceback" not in err
    # one file is evaluated under its own name, and a horizon past its frames is refused by name
    assert main(["nbody", "evaluate", "--ckpt", ckpt, "--data", str(small / "mine.npz"), "--horizon", "10",
                 "--json", str(tmp_path / "m.json")]) == 0
    assert set(json.loads((tmp_path / "m.json").read_text())) == {"mine_T", "mine_3T"}
    assert main(["nbody", "evaluate", "--ckpt", ckpt, "--data", str(small / "mine.npz"), "--horizon", "51"]) == 2
    assert "150 frames, fewer than the 153 of mine_3T (--horizon 51)" in capsys.readouterr().err
    assert main(["nbody", "evaluate", "--ckpt", ckpt, "--data", str(small / "mine.npz"), "--horizon", "0"]) == 2
    assert "--horizon must be >= 1 frame, got 0" in capsys.readouterr().err
    assert main(["nbody", "plan", "--ckpt", ckpt, "--data", str(small / "mine.npz"), "--target-frame", "150"]) == 2
    assert "--target-frame 150 lies beyond" in capsys.readouterr().err


def test_a_checkpoint_of_another_domain_is_refused_by_name(tmp_path, capsys):
    phyre = MODELS / "phyre" / "nff.pt"
    assert main(["nbody", "field", "--ckpt", str(phyre), "--out", str(tmp_path / "f.png")]) == 2
    assert f"{phyre}: a checkpoint of 'phyre_nff', a model of the phyre domain; nff nbody needs" in capsys.readouterr().err
    assert not (tmp_path / "f.png").exists()


def test_the_shipped_checkpoint_is_the_default_outside_the_repository_too(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["nbody", "field", "--out", "f.png"]) == 0
    assert (tmp_path / "f.png").exists() and (tmp_path / "f.json").exists()
