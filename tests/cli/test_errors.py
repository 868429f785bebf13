"""Bad input on the command line: an error naming the field, exit status 2, no traceback."""
from nff_vision.cli.main import main


def test_a_wrong_type_or_unknown_key_in_set_is_named_as_typed(tmp_path, capsys):
    assert main(["nbody", "train", "--set", "train.epochs=1.5", "--out", str(tmp_path / "run")]) == 2
    assert "error: train.epochs must be an integer, got 1.5" in capsys.readouterr().err
    assert main(["nbody", "train", "--set", "model.hiden=3", "--out", str(tmp_path / "run")]) == 2
    assert "override 'model.hiden=3': unknown key 'hiden'" in capsys.readouterr().err
    assert main(["phyre", "devbench", "--set", "model.project_contacts=maybe", "--out", str(tmp_path / "b")]) == 2
    assert "error: model.project_contacts must be true or false, got 'maybe'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists() and not (tmp_path / "b").exists()
