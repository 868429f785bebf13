import pytest
import torch

from nff_vision.core.data import Trajectories
from nff_vision.core.train import TrainConfig, epoch_order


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
    save_checkpoint(tmp_path / "in.pt", create_model("interaction_network", {}))
    with pytest.raises(ValueError, match="in.pt: .*discrete transition model"):
        load_model(tmp_path / "in.pt", integrator=IntegratorConfig("rk4", 0.1))
