import numpy as np
import pytest

from nff_vision.domains.nbody.data import DataFileError, load_npz, load_trajectories, save_npz


def test_round_trip_and_core_view(nbody_data):
    tr = load_trajectories(nbody_data / "train.npz")
    assert tr.q.shape[1:] == (50, 3, 3) and set(tr.valid.sum(1).tolist()) == {2, 3}
    assert (tr.ctx["movable"] == tr.valid.float()).all()


def test_corrupt_file_is_named(tmp_path):
    bad = tmp_path / "train.npz"
    bad.write_bytes(b"this is not a zip archive")
    with pytest.raises(DataFileError, match=str(bad)):
        load_npz(bad)


def test_misshaped_field_is_named(nbody_data, tmp_path):
    a = load_npz(nbody_data / "val.npz")
    a["vel"] = a["vel"][:, :, :, :2]
    with pytest.raises(DataFileError, match="'vel'"):
        save_npz(tmp_path / "x.npz", a)
    b = load_npz(nbody_data / "val.npz")
    b["pos"][0, 3, 0, 1] = np.nan
    np.savez(tmp_path / "nan.npz", **b)
    with pytest.raises(DataFileError, match=r"nan\.npz.*'pos'.*NaN"):
        load_npz(tmp_path / "nan.npz")
    c = dict(b)
    del c["mass"]
    np.savez(tmp_path / "nomass.npz", **c)
    with pytest.raises(DataFileError, match="missing field.*mass"):
        load_npz(tmp_path / "nomass.npz")


def test_a_fractional_or_nan_body_count_is_named(nbody_data, tmp_path):
    a = load_npz(nbody_data / "val.npz")
    for bad in (a["n_bodies"] + 0.5, np.full(a["n_bodies"].shape, np.nan)):
        np.savez(tmp_path / "frac.npz", **{**a, "n_bodies": bad})
        with pytest.raises(DataFileError, match=r"frac\.npz: field 'n_bodies' must be integers, got float64"):
            load_npz(tmp_path / "frac.npz")
