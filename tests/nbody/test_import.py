"""Your own trajectories: a plain file of positions imported into the N-body format, then trained on,
evaluated and rolled out through the CLI."""
import json

import numpy as np
import pytest

from nff_vision.cli.main import main
from nff_vision.domains.nbody.data import DataFileError, import_plain, load_npz
from nff_vision.domains.nbody.generate import Case, draw_initial_states, simulate

from ..paths import REPO

EXAMPLE = REPO / "data" / "examples" / "plain_orbits.npz"


def test_imported_velocities_are_the_simulators_and_a_plane_lies_at_z_0():
    pos0, vel0, mass = draw_initial_states(Case("planetary", 1, 1, 60), seed=3)
    pos, vel = simulate(pos0[0], vel0[0], mass[0], 60, 0.05)  # REBOUND, [T, N, 3]; the orbit lies in a plane
    out = import_plain({"pos": pos, "dt": np.float64(0.05), "mass": mass[0]}, "orbit")
    assert out["pos"].shape == (1, 60, 2, 3) and out["n_bodies"].tolist() == [2] and out["length"].tolist() == [60]
    inner = slice(1, -1)  # central differences; the two end frames are one-sided
    err = np.abs(out["vel"][0, inner] - vel[inner]).max() / np.abs(vel).max()
    assert err < 0.01, err
    flat = import_plain({"pos": pos[..., :2], "dt": 0.05}, "flat")
    assert (flat["pos"][..., 2] == 0).all() and (flat["mass"] == 1).all()


def test_a_plain_file_that_cannot_be_imported_is_named_by_field():
    pos = np.zeros((10, 3, 3))
    with pytest.raises(DataFileError, match=r"mine\.npz: missing field 'dt'"):
        import_plain({"pos": pos}, "mine.npz")
    with pytest.raises(DataFileError, match=r"field 'pos' must be \[T, N, D\]"):
        import_plain({"pos": np.zeros((10, 3, 4)), "dt": 0.1}, "mine.npz")
    with pytest.raises(DataFileError, match=r"field 'mass' must be \[N\] or \[S, N\] with N = 3"):
        import_plain({"pos": pos, "dt": 0.1, "mass": np.ones(4)}, "mine.npz")
    with pytest.raises(DataFileError, match="field 'dt' must be one number > 0"):
        import_plain({"pos": pos, "dt": -0.1}, "mine.npz")
    with pytest.raises(DataFileError, match="field 'n_bodies' must be integers"):
        import_plain({"pos": pos, "dt": 0.1, "n_bodies": np.array([2.5])}, "mine.npz")


def test_import_then_train_evaluate_and_roll_out_on_the_imported_file(tmp_path, capsys):
    orbits = tmp_path / "orbits.npz"
    assert main(["nbody", "import", "--npz", str(EXAMPLE), "--out", str(orbits)]) == 0
    assert "2 trajectories, 40 frames 0.1 s apart, up to 3 bodies (velocities by central differences)" in capsys.readouterr().out
    assert int(load_npz(orbits)["format"]) == 1
    run = tmp_path / "run"
    assert main(["nbody", "train", "--data", str(orbits), "--out", str(run),
                 "--set", "train.epochs=3", "model.hidden=16", "train.batch_size=64"]) == 0
    assert main(["nbody", "evaluate", "--ckpt", str(run / "model.pt"), "--data", str(orbits), "--horizon", "10",
                 "--json", str(tmp_path / "eval.json")]) == 0
    res = json.loads((tmp_path / "eval.json").read_text())
    assert set(res) == {"orbits_T", "orbits_3T"} and res["orbits_T"]["n"] == 2 and np.isfinite(res["orbits_3T"]["rmse"])
    assert main(["nbody", "rollout", "--ckpt", str(run / "model.pt"), "--data", str(orbits),
                 "--out", str(tmp_path / "r.png")]) == 0
    assert (tmp_path / "r.png").stat().st_size > 0
