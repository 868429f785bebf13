import math
import warnings

import pytest
import torch

from nff_vision.core.data import Trajectories
from nff_vision.core.train import TrainConfig, epoch_order, lr_schedule, masked_mse, noisy_start, robust_mean, segment_loss

from ..paths import MODELS


def trajectories(groups: list[int]) -> Trajectories:
    S = len(groups)
    return Trajectories(torch.zeros(S, 3, 2, 1), torch.zeros(S, 3, 2, 1), torch.full((S,), 3),
                        torch.ones(S, 2, dtype=torch.bool), 1.0, {"task": torch.tensor(groups)})


def test_grouped_order_keeps_each_group_together_and_is_reproducible():
    groups = [g for g in range(7) for _ in range(5)]  # 7 groups of 5
    traj = trajectories(groups)
    cfg = TrainConfig(group="task", seed=3)
    order = epoch_order(traj, cfg, epoch=2)
    assert sorted(order.tolist()) == list(range(len(groups)))  # a permutation
    seq = traj.ctx["task"][order].tolist()
    runs = [g for i, g in enumerate(seq) if i == 0 or seq[i - 1] != g]
    assert sorted(runs) == list(range(7))  # every group appears as one contiguous run
    assert torch.equal(order, epoch_order(traj, cfg, epoch=2))  # same epoch, same order (resume)
    assert not torch.equal(order, epoch_order(traj, cfg, epoch=3))
    plain = epoch_order(traj, TrainConfig(seed=3), epoch=2)
    assert sorted(plain.tolist()) == list(range(len(groups)))


def test_grouped_order_names_a_missing_field():
    with pytest.raises(KeyError, match="train.group='scene'"):
        epoch_order(trajectories([0, 1]), TrainConfig(group="scene"), 0)


def test_compact_drops_only_slots_that_are_padding_everywhere():
    traj = trajectories([0, 1, 2])
    q = torch.randn(3, 3, 5, 1)
    valid = torch.tensor([[1, 1, 0, 0, 0], [1, 1, 1, 0, 0], [1, 0, 0, 0, 0]], dtype=torch.bool)
    traj = Trajectories(q, q.clone(), traj.length, valid, 1.0, {"mass": torch.rand(3, 5), "task": torch.arange(3)})
    small = traj.compact()
    assert small.q.shape == (3, 3, 3, 1) and torch.equal(small.q, q[:, :, :3])
    assert small.ctx["mass"].shape == (3, 3) and torch.equal(small.ctx["task"], torch.arange(3))
    assert torch.equal(small.valid, valid[:, :3])
    assert traj.select(torch.tensor([1])).compact().q.shape[2] == 3
    assert small.compact() is small


def test_load_model_replaces_the_integrator_at_test_time_or_refuses_by_name(tmp_path):
    from nff_vision.core.checkpoint import load_model, save_checkpoint
    from nff_vision.core.integrate import IntegratorConfig
    from nff_vision.core.registry import create_model

    nff = create_model("nbody_nff", {"integrator": {"method": "euler", "step_size": 0.001}})
    save_checkpoint(tmp_path / "nff.pt", nff)
    assert load_model(tmp_path / "nff.pt").integrator == IntegratorConfig("euler", 0.001)
    assert load_model(tmp_path / "nff.pt", integrator=IntegratorConfig.parse("verlet:0.05")).integrator.method == "verlet"
    assert load_model(tmp_path / "nff.pt", step_size=0.01).integrator == IntegratorConfig("euler", 0.01)
    both = load_model(tmp_path / "nff.pt", integrator=IntegratorConfig("rk4", 0.1), step_size=0.2).integrator
    assert both == IntegratorConfig("rk4", 0.2)
    save_checkpoint(tmp_path / "in.pt", create_model("interaction_network", {}))
    with pytest.raises(ValueError, match="in.pt: .*discrete transition model"):
        load_model(tmp_path / "in.pt", integrator=IntegratorConfig("rk4", 0.1))
    with pytest.raises(ValueError, match="in.pt: .*no integration step to set"):
        load_model(tmp_path / "in.pt", step_size=0.1)


def test_a_checkpoint_keeps_its_test_time_integrator_apart_from_the_trained_one(tmp_path):
    from nff_vision.core.checkpoint import load_model, read_checkpoint, save_checkpoint, set_test_integrator
    from nff_vision.core.integrate import IntegratorConfig
    from nff_vision.core.registry import create_model

    nff = create_model("nbody_nff", {"integrator": {"method": "verlet", "step_size": 0.1}})
    save_checkpoint(tmp_path / "nff.pt", nff)
    set_test_integrator(tmp_path / "nff.pt", tmp_path / "fine.pt", IntegratorConfig("verlet", 0.02))
    fine = read_checkpoint(tmp_path / "fine.pt")
    assert fine["model_config"]["integrator"]["step_size"] == 0.1  # what it trained with stays on record
    assert load_model(tmp_path / "fine.pt").integrator == IntegratorConfig("verlet", 0.02)
    assert load_model(tmp_path / "fine.pt", integrator=IntegratorConfig("rk4", 0.05)).integrator.method == "rk4"
    assert load_model(tmp_path / "fine.pt", step_size=0.01).integrator == IntegratorConfig("verlet", 0.01)
    for k, v in nff.state_dict().items():
        assert torch.equal(load_model(tmp_path / "fine.pt").state_dict()[k], v)
    set_test_integrator(tmp_path / "fine.pt", tmp_path / "fine.pt", None)  # in place, back to as trained
    assert load_model(tmp_path / "fine.pt").integrator == IntegratorConfig("verlet", 0.1)
    save_checkpoint(tmp_path / "in.pt", create_model("interaction_network", {}))
    with pytest.raises(ValueError, match="in.pt: .*no integrator to set"):
        set_test_integrator(tmp_path / "in.pt", tmp_path / "x.pt", IntegratorConfig("verlet", 0.02))


def test_per_segment_mse_counts_only_valid_objects():
    true = torch.zeros(2, 2, 3, 1)
    pred = torch.zeros(2, 2, 3, 1)
    pred[0, :, 0] = 1.0  # segment 0: object 0 off by 1 in both frames
    pred[1, :, 2] = 2.0  # segment 1: a padding slot, which must not count
    pred[1, 1, 1] = 3.0  # segment 1: object 1 off by 3 in one frame
    valid = torch.tensor([[1, 1, 1], [1, 1, 0]], dtype=torch.bool)
    per = masked_mse(pred, true, valid, per_segment=True)
    assert torch.allclose(per, torch.tensor([2 / 6, 9 / 4]))
    assert torch.allclose(masked_mse(pred, true, valid), torch.tensor((2 + 9) / 10))


def test_robust_loss_is_mse_for_small_errors_and_caps_an_outliers_gradient():
    c = 1e-4
    small = torch.full((4,), 1e-7)
    assert torch.allclose(robust_mean(small, c), small.mean(), rtol=1e-3)
    err = torch.tensor([1e-6, 1e-6, 1e-6, 1.0], requires_grad=True)  # one close encounter
    robust_mean(err, c).backward()
    assert err.grad[0] == pytest.approx(0.25 * c / (c + 1e-6))  # d/de c log(1 + e/c) = c / (c + e)
    assert err.grad[3] < 1e-3 * err.grad[0]  # under plain MSE all four would weigh the same
    with pytest.raises(ValueError, match="train.robust_scale"):
        TrainConfig(robust_scale=-1.0)


class Echo(torch.nn.Module):
    """A "model" whose rollout is the segment it is started from, so a loss measures the start's noise."""

    def simulate(self, batch):
        self.started = batch
        return batch.q, batch.qd


def test_training_noise_moves_only_the_first_frame_of_movable_objects_and_only_in_training():
    torch.manual_seed(0)
    S, T, N = 4000, 3, 3
    q, qd = torch.rand(S, T, N, 2), torch.rand(S, T, N, 2)
    valid = torch.tensor([True, True, False]).expand(S, N)  # slot 2 is padding
    movable = torch.tensor([1.0, 0.0, 1.0]).expand(S, N)  # object 1 is static
    batch = Trajectories(q, qd, torch.full((S,), T), valid, 0.1, {"movable": movable})
    noisy = noisy_start(batch, 0.01, 0.5)
    dq, dqd = noisy.q - q, noisy.qd - qd
    assert dq[:, 0, 0].std().item() == pytest.approx(0.01, rel=0.05)  # the movable object, first frame
    assert dqd[:, 0, 0].std().item() == pytest.approx(0.5, rel=0.05)
    assert dq[:, 0, 1:].abs().max() == 0 and dqd[:, 0, 1:].abs().max() == 0  # static and padding untouched
    assert dq[:, 1:].abs().max() == 0 and dqd[:, 1:].abs().max() == 0  # the targets stay the real frames
    assert batch.q is q and torch.equal(batch.q, q)  # the batch itself is not modified

    cfg = TrainConfig(input_noise=0.01, velocity_weight=0.0)
    echo = Echo()
    echo.train()
    loss = segment_loss(echo, batch, cfg)  # the start's noise, counted at frame 0 of 1 valid object of 2
    assert loss.item() == pytest.approx(0.01 ** 2 / (2 * T), rel=0.1)
    echo.eval()
    assert segment_loss(echo, batch, cfg).item() == 0.0 and echo.started is batch  # validation: never perturbed
    with pytest.raises(ValueError, match="train.input_noise_velocity"):
        TrainConfig(input_noise_velocity=-1.0)


def schedule(cfg: TrainConfig, steps: int) -> list[float]:
    opt = torch.optim.SGD([torch.zeros(1, requires_grad=True)], lr=cfg.lr)
    sched, lrs = lr_schedule(opt, cfg, steps), []
    for _ in range(steps):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    return lrs


def test_warmup_ramps_linearly_into_the_cosine_schedule():
    cfg = TrainConfig(lr=1e-3, lr_min=1e-5)
    plain, warm = schedule(cfg, 20), schedule(TrainConfig(lr=1e-3, lr_min=1e-5, warmup_steps=4), 20)
    cosine = [1e-5 + (1e-3 - 1e-5) * (1 + math.cos(math.pi * s / 20)) / 2 for s in range(20)]
    assert plain == pytest.approx(cosine)  # warmup 0: the cosine alone, as before the field existed
    assert warm[:4] == pytest.approx([(s + 1) / 4 * cosine[s] for s in range(4)])  # lr/4 at the first step
    assert warm[4:] == pytest.approx(cosine[4:])
    with pytest.raises(ValueError, match="train.warmup_steps must be >= 0"):
        TrainConfig(warmup_steps=-1)


def test_bf16_autocast_on_a_cpu_without_native_bf16_warns_before_training(monkeypatch):
    from nff_vision.core import train as T

    cpu = torch.device("cpu")
    monkeypatch.setattr(T, "native_bf16_cpu", lambda: False)
    with pytest.warns(RuntimeWarning, match="autocast_bf16=false"):
        T.warn_if_emulated_bf16(TrainConfig(autocast_bf16=True), cpu)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        T.warn_if_emulated_bf16(TrainConfig(autocast_bf16=False), cpu)  # fp32: nothing to say
        monkeypatch.setattr(T, "native_bf16_cpu", lambda: True)
        T.warn_if_emulated_bf16(TrainConfig(autocast_bf16=True), cpu)  # native bf16: nothing to say
        T.warn_if_emulated_bf16(TrainConfig(autocast_bf16=True), torch.device("meta"))  # not a CPU


class _RunsCode:
    """An object whose unpickling calls a function: what a crafted checkpoint uses to run code."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import pathlib

        return pathlib.Path.touch, (pathlib.Path(self.marker),)


def test_a_checkpoint_that_would_run_code_when_loaded_is_refused_by_name_without_running_it(tmp_path):
    import torch

    from nff_vision.core.checkpoint import load_model, read_checkpoint
    from nff_vision.core.registry import create_model

    marker = tmp_path / "ran"
    model = create_model("interaction_network", {})
    bad = tmp_path / "crafted.pt"
    torch.save({"model_name": "interaction_network", "model_config": {}, "state_dict": model.state_dict(),
                "meta": _RunsCode(marker)}, bad)
    for load in (read_checkpoint, load_model):
        with pytest.raises(ValueError, match="crafted.pt holds more than weights"):
            load(bad)
    assert not marker.exists()


def test_every_shipped_checkpoint_loads_as_weights_only():
    from nff_vision.core.checkpoint import load_model

    shipped = sorted(MODELS.rglob("*.pt"))
    assert len(shipped) >= 7
    for path in shipped:
        assert sum(p.numel() for p in load_model(path).parameters()) > 0, path
