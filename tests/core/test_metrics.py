import math

import pytest
import torch

from nff_vision.core.metrics import mean_sem, summarize, trajectory_metrics


def test_hand_computed_case_with_padding_and_ragged_lengths():
    # trajectory 0: 3 valid frames, object 1 is padding; trajectory 1: 2 valid frames, both objects real
    S, T, N, D = 2, 4, 2, 2
    true = torch.zeros(S, T, N, D)
    pred = torch.zeros(S, T, N, D)
    pred[0, :, 0, 0] = torch.tensor([0.0, 1.0, 2.0, 99.0])  # frame 3 is past the length
    pred[0, :, 1] = 1e6  # padding object: must not count
    true[1, :, :, 1] = torch.arange(T, dtype=torch.float)[:, None]
    pred[1, :, :, 1] = 2 * torch.arange(T, dtype=torch.float)[:, None]
    pred[1, 2:] = -50.0  # past the length
    valid = torch.tensor([[True, False], [True, True]])
    length = torch.tensor([3, 2])
    m = trajectory_metrics(pred, true, valid, length)
    # traj 0: errors 0, 1, 2 in one coordinate over 3 frames x 1 object x 2 dims
    assert m["rmse"][0].item() == pytest.approx(math.sqrt((0 + 1 + 4) / 6))
    assert m["fpe"][0].item() == pytest.approx(2.0)  # its own last valid frame (t = 2), not t = 3
    assert m["pce"][0].item() == pytest.approx(1.0)  # each displacement off by 1
    assert math.isnan(m["r"][0].item())  # the true trajectory is constant: correlation undefined
    # traj 1: error t in y for t = 0, 1 on two objects
    assert m["rmse"][1].item() == pytest.approx(math.sqrt((0 + 1) * 2 / 8))
    assert m["fpe"][1].item() == pytest.approx(1.0)
    assert m["pce"][1].item() == pytest.approx(1.0)
    # pred = 2 * true on the y entries and 0 = 0 on x: perfect linear relation over the valid entries only
    xs, ys = pred[1, :2].flatten(), true[1, :2].flatten()
    assert m["r"][1].item() == pytest.approx(torch.corrcoef(torch.stack([xs, ys]))[0, 1].item())


def test_r_ignores_padding_entries():
    torch.manual_seed(0)
    true = torch.randn(1, 5, 3, 2)
    pred = true + 0.1 * torch.randn(1, 5, 3, 2)
    valid = torch.tensor([[True, True, False]])
    ref = trajectory_metrics(pred[:, :, :2], true[:, :, :2], valid[:, :2], torch.tensor([5]))
    pred2 = pred.clone()
    pred2[:, :, 2] = 1e3
    got = trajectory_metrics(pred2, true, valid, torch.tensor([5]))
    for k in ("rmse", "fpe", "pce", "r"):
        assert got[k].item() == pytest.approx(ref[k].item())


def test_nan_rollout_is_rejected():
    pred = torch.zeros(1, 3, 1, 2)
    pred[0, 1] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        trajectory_metrics(pred, torch.zeros_like(pred), torch.ones(1, 1, dtype=torch.bool), torch.tensor([3]))


def test_mean_sem_and_summary():
    mean, sem = mean_sem(torch.tensor([1.0, 2.0, 3.0, 4.0]))
    assert mean == pytest.approx(2.5)
    assert sem == pytest.approx(torch.tensor([1.0, 2, 3, 4]).std().item() / 2)
    s = summarize({"rmse": torch.tensor([1.0, 3.0])})
    assert s["rmse"] == 2.0 and s["n"] == 2 and s["rmse_sem"] == pytest.approx(1.0)
