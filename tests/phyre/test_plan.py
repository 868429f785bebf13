"""Planning through the real phyre: candidate placement, the analytic goal scorer, the rollout classifier,
AUCCESS of ranked submissions, and sharded runs."""
import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from nff_vision.core.checkpoint import load_model, read_checkpoint
from nff_vision.core.registry import create_model
from nff_vision.core.train import fit
from nff_vision.domains.phyre import api, plan
from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.domains.phyre.classifier import ClassifierConfig, rank_loss
from nff_vision.domains.phyre.dataset import GenerateConfig, action_cache, generate
from nff_vision.domains.phyre.frames import FrameRenderer
from nff_vision.domains.phyre.goal import goal_gap, goal_reached
from nff_vision.domains.phyre.states import (SCENE, BankBuilder, candidate_states, shard_motion, shard_states,
                                             states_from_shards)

from ..paths import MODELS

# three templates with different goal objects (purple floor, blue ball, purple jar)
SMALL = GenerateConfig(template_ids=("00000", "00004", "00012"), tasks_per_template=2, actions_per_task=10,
                       max_scan=3000)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return generate(tmp_path_factory.mktemp("phyre") / "small", SMALL, workers=2, progress=False)


@pytest.fixture(scope="module")
def worker():
    with PhyreWorker() as w:
        yield w


def test_candidates_are_placed_as_phyre_places_them(small, worker):
    shard = small.shard(0)
    handle, _, _ = worker.init([shard.task])
    cache = action_cache(worker)[:300]
    scene = worker.candidates(handle, 0, cache)
    statuses = worker.simulate(handle, 0, cache, need_images=False).statuses
    np.testing.assert_array_equal(scene.valid, statuses != 0)  # phyre's own validity, without simulating
    # the dataset's rollouts start where the candidate states put them (phyre's frame 0 is one 1/60 s step
    # later, so falling objects have moved by a fraction of a pixel)
    mine = worker.candidates(handle, 0, shard.actions)
    a, b = BankBuilder(), BankBuilder()
    st, cand = shard_states(shard, a), candidate_states(mine, b, shard.task)
    np.testing.assert_allclose(cand["q"][:, 0], st["q"][:, 0], atol=0.05 / SCENE)
    np.testing.assert_array_equal(cand["color"], st["color"])
    keys = {i: k for k, i in a.keys.items()}, {i: k for k, i in b.keys.items()}
    assert [keys[0][i] for i in st["obj_id"].ravel()] == [keys[1][i] for i in cand["obj_id"].ravel()]
    for key, i in b.keys.items():
        assert b.stats[i][0] == pytest.approx(a.stats[a.keys[key]][0], rel=0.02)  # same mask areas


def test_analytic_scorer_agrees_with_the_simulator_on_true_rollouts(small):
    agree, total = 0, 0
    for shard in small:
        bank = BankBuilder()
        st = shard_states(shard, bank)
        com, rot = shard_motion(shard)
        reached = goal_reached(goal_gap(bank.build(), st["obj_id"], shard.colors(), com, rot))
        agree += int((reached == (shard.statuses > 0)).sum())
        total += len(shard)
    assert total == 60 and agree / total >= 0.9


def test_attempts_in_order_skip_invalid_actions_and_stop_at_a_solution_or_100():
    from nff_vision.planning.protocol import attempts_in_order

    assert attempts_in_order([0, -1, 0, -1, 1, -1]) == [-1, -1, 1]
    assert attempts_in_order([-1] * 150) == [-1] * 100
    seen = []

    def statuses():  # what plan.submit passes: simulated on demand
        for s in [-1, 0, 1, -1, -1]:
            seen.append(s)
            yield s

    assert attempts_in_order(statuses()) == [-1, 1] and seen == [-1, 0, 1]


def test_goal_priority_ranks_reached_goals_by_frames_touching_not_by_overlap_depth():
    from nff_vision.domains.phyre.goal import goal_priority, goal_score

    far = np.full(8, 50.0)
    gap = np.stack([
        np.r_[far[:4], [-30.0] * 4],  # reached, 4 frames touching, deep overlap
        np.r_[far[:2], [1.0] * 6],  # reached, 6 frames touching, barely
        np.r_[far[:5], [2.0] * 3],  # touching 3 frames only: not reached
        np.r_[far[:4], [4.0] * 4],  # 1.5 px short of touching
        far,  # nowhere near
    ])
    assert goal_reached(gap).tolist() == [True, True, False, False, False]
    assert np.argsort(-goal_score(gap)).tolist()[:2] == [0, 1]  # the margin rewards the deep overlap
    p = goal_priority(gap)
    assert np.argsort(-p).tolist() == [1, 0, 3, 2, 4]
    assert (p[:2] >= 0).all() and (p[2:] < 0).all()  # every reached goal above every other candidate
    assert p[3] == pytest.approx(-1.0 - 1.5) and p[1] == pytest.approx(6 / 9)
    with pytest.raises(ValueError, match="analytic='depth'"):
        plan.PlanConfig(analytic="depth")
    # the planner's own touching rule: a 4-px tolerance reaches the 4th series, a 6-frame window drops the 1st
    assert (plan.ANALYTIC_ORDERS["touching"](gap, 4, 4.0) >= 0).tolist() == [True, True, False, True, False]
    assert (plan.ANALYTIC_ORDERS["touching"](gap, 6, 2.5) >= 0).tolist() == [False, True, False, False, False]
    assert plan.ANALYTIC_ORDERS["margin"](gap, 4, 99.0).tolist() == goal_score(gap).tolist()
    for bad in ({"touch_window": 0}, {"touch_window": 18}, {"touch_tolerance_px": float("nan")}):
        with pytest.raises(ValueError, match="need a gap >= 0 px and a window of 1 to 17 frames"):
            plan.PlanConfig(**bad)


def test_the_hybrid_order_puts_predicted_goals_first_and_orders_each_group_by_the_classifier():
    from nff_vision.domains.phyre.goal import goal_priority, reached_then_classifier
    gap = np.array([[0.0] * 17, [30.0] * 17, [0.0] * 10 + [40.0] * 7, [1.0] * 17, [np.inf] * 17])
    analytic = goal_priority(gap)
    assert list(analytic >= 0) == [True, False, True, True, False]
    prob = np.array([0.2, 0.99, 0.1, 0.7, 0.95])
    analytic[4] = -np.inf  # a diverged rollout
    order = np.argsort(-reached_then_classifier(analytic, prob), kind="stable")
    assert list(order) == [3, 0, 2, 1, 4]  # reached by probability, then the rest; the diverged one last


def test_an_ensemble_ranks_by_its_members_votes_then_by_their_mean_priority():
    from nff_vision.domains.phyre.goal import ensemble_priority, goal_priority

    far, touch = np.full(8, 50.0), np.r_[np.full(4, 50.0), np.zeros(4)]
    near = lambda px: np.r_[np.full(4, 50.0), np.full(4, px)]  # noqa: E731 - px short of touching at the end
    one = np.stack([touch, near(10), touch, touch])  # member 1's gaps of candidates 0-3
    two = np.stack([far, near(10), touch, near(8)])  # member 2's
    score = ensemble_priority(np.stack([one, two]))
    assert np.argsort(-score, kind="stable").tolist() == [2, 3, 0, 1]  # 2 votes; 1 vote, 8 px before 50 px; none
    assert np.floor(score).tolist() == [1, 0, 2, 1]  # the tie-break never outweighs a vote
    alone = np.stack([touch, near(3), near(30), touch[::-1], far])
    np.testing.assert_array_equal(np.argsort(-ensemble_priority(alone[None]), kind="stable"),
                                  np.argsort(-goal_priority(alone), kind="stable"))  # one member: its own order
    no_rollout = ensemble_priority(np.stack([one, np.full_like(two, np.inf)]))  # member 2 diverged everywhere
    assert np.floor(no_rollout).tolist() == [1, 0, 1, 1]


def test_jittered_initial_states_move_only_movable_objects_by_the_given_spread():
    K, N = 4000, 3
    q = np.zeros((K, 1, N, 3))
    st = {"q": q, "color": np.broadcast_to(np.array([6, 2, 1]), (K, N))}  # black (static), green, red
    a = plan.jittered(st, 2.0, np.random.default_rng(0))
    b = plan.jittered(st, 2.0, np.random.default_rng(0))
    np.testing.assert_array_equal(a["q"], b["q"])  # seeded
    assert not a["q"][:, 0, 0].any() and not a["q"][..., 2].any() and not q.any()  # static, angle, input untouched
    moved = a["q"][:, 0, 1:, :2] * 256.0  # px
    assert moved.std() == pytest.approx(2.0, rel=0.05) and abs(moved.mean()) < 0.1


def test_spread_order_passes_over_near_copies_of_earlier_picks():
    reached, near_copy, other, far = np.r_[[50.0] * 8, [0.0] * 9], np.r_[[50.0] * 8, [0.5] * 9], \
        np.r_[[50.0] * 12, [0.0] * 5], np.full(17, 50.0)
    gap = np.stack([reached, near_copy, other, far, far + np.nan])
    summary = plan.outcome_summary(gap)
    assert summary.max() == 1.0 and np.isfinite(summary).all()  # capped at 50 px; a NaN gap counts as the cap
    score = np.array([0.9, 0.8, 0.5, -1.0, -np.inf])
    assert plan.spread_order(score, summary, 0.0).tolist() == [0, 1, 2, 3, 4]  # off: best first
    # candidate 1 predicts nearly the same outcome as 0 (0.5 px in 9 frames: distance 0.03), so it waits
    # until every candidate far from an earlier pick has been tried; 3 and 4 predict the same miss
    assert plan.spread_order(score, summary, 0.1).tolist() == [0, 2, 3, 1, 4]
    assert plan.spread_order(score, summary, 0.1, picks=2).tolist() == [0, 2, 1, 3, 4]  # then best first
    assert plan.spread_order(score, summary, 0.01).tolist() == [0, 1, 2, 3, 4]  # radius below their distance
    # an attempt already made (0) counts as an earlier pick of the candidates left
    assert plan.spread_order(score[1:], summary[1:], 0.1, seen=summary[:1]).tolist() == [1, 2, 0, 3]
    with pytest.raises(ValueError, match="spread=nan"):
        plan.PlanConfig(spread=float("nan"))


def test_refining_on_an_observed_failure_lowers_the_error_on_it(small, worker):
    """The rollout a failed attempt shows is the simulator's (it replays the stored one exactly); a few
    fine-tuning steps on it lower the sparse NFF's 1-s error on that rollout (``nff_sparse.pt``, trained on 1-s
    frames as this rollout's), and leave the NFF as it was."""
    from nff_vision.core.data import segments
    from nff_vision.core.train import TrainConfig, segment_loss
    from nff_vision.domains.phyre.refine import RefineConfig, observed_shard, refine

    shard = small.shard(0)
    k = int(np.flatnonzero(shard.statuses < 0)[0])
    handle, _, _ = worker.init([shard.task])
    seen = observed_shard(worker, handle, shard.task, shard.actions[k], shard.features.shape[1])
    assert seen.statuses.tolist() == [-1]
    np.testing.assert_array_equal(seen.poses[0], shard.poses[k])
    np.testing.assert_array_equal(seen.images[0], shard.images[k])
    nff = load_model(str(MODELS / "phyre" / "nff_sparse.pt"))
    before = {n: p.clone() for n, p in nff.state_dict().items()}
    tuned = refine(nff, [seen], RefineConfig(steps=10, lr=3e-4))

    def loss(model) -> float:
        traj, bank, _ = states_from_shards([seen])
        model.attach(bank.build())
        with torch.no_grad():
            return float(segment_loss(model, segments(traj, 2), TrainConfig(robust_scale=0.01, velocity_weight=1.0)))

    assert loss(tuned) < 0.7 * loss(nff)
    assert all(torch.equal(before[n], p) for n, p in nff.state_dict().items())
    with pytest.raises(ValueError, match="is invalid"):
        observed_shard(worker, handle, shard.task, np.array([0.5, 0.0, 0.0]), 17)  # a ball through the floor
    with pytest.raises(ValueError, match="steps=0"):
        RefineConfig(steps=0)


def test_goal_gap_is_the_distance_between_the_moved_masks(small):
    shard = small.shard(2)
    bank = BankBuilder()
    st = shard_states(shard, bank)
    com, rot = shard_motion(shard)
    gap = goal_gap(bank.build(), st["obj_id"], shard.colors(), com, rot)  # [K, T] px
    from scipy import ndimage

    from nff_vision.domains.phyre.goal import goal_objects

    i, j = goal_objects(shard.colors())
    for t in (0, 8, 16):
        masks = shard.masks(0, slice(t, t + 1))[0]
        dist = ndimage.distance_transform_edt(~masks[j])  # px from each pixel centre to the goal object
        brute = dist[masks[i]].min() - 1.0 if not (masks[i] & masks[j]).any() else 0.0
        assert gap[0, t] == pytest.approx(brute, abs=2.5)


def test_frames_render_the_masks_at_low_resolution(small):
    shard = small.shard(1)
    bank = BankBuilder()
    st = shard_states(shard, bank)
    com, rot = shard_motion(shard)
    frames = FrameRenderer(bank.build(), 64).render(torch.from_numpy(st["obj_id"]),
                                                    torch.from_numpy(st["color"].astype(np.int64)),
                                                    torch.from_numpy(com).float(), torch.from_numpy(rot).float())
    masks = shard.masks(3)  # [T, N, 256, 256]
    for t in (0, 10, 16):
        for n, c in enumerate(shard.colors()):
            true = masks[t, n].reshape(64, 4, 64, 4).mean((1, 3))
            err = np.abs(frames[3, t, c - 1].numpy() - true).sum() / true.sum()
            assert err < 0.2  # coverage agrees up to the bilinear blur of the outline


def test_classifier_loss_adds_the_weighted_ranking_term(small):
    traj, bank, _ = states_from_shards([small.shard(0), small.shard(2)])
    traj.length.fill_(traj.q.shape[1])
    solved = traj.ctx["status"] > 0
    torch.manual_seed(0)
    model = create_model("phyre_classifier", ClassifierConfig(dim=32, depth=1, heads=2, rank_weight=0.5))
    model.attach(bank.build()).eval()
    with torch.no_grad():
        logit = model(model.frames(traj.q, traj.ctx, traj.valid))
        bce = torch.nn.functional.binary_cross_entropy_with_logits(logit, solved.float())
        rank = rank_loss(logit, solved, traj.ctx["task"])
        assert rank > 0  # the two shards' tasks each hold solving and failing rollouts
        assert model.loss(traj).item() == pytest.approx((bce + 0.5 * rank).item(), rel=1e-6)
    with pytest.raises(ValueError, match="rank_weight"):
        ClassifierConfig(rank_weight=-1.0)


def test_classifier_overfits_a_tiny_labelled_set(small, tmp_path):
    torch.manual_seed(0)
    traj, bank, _ = states_from_shards([small.shard(0), small.shard(2)])
    traj.length.fill_(traj.q.shape[1])
    cfg = ClassifierConfig(dim=32, depth=1, heads=2, dropout=0.0)
    model = create_model("phyre_classifier", cfg).attach(bank.build())
    train_cfg = api.classifier_train_config()
    train_cfg.epochs, train_cfg.batch_size, train_cfg.lr, train_cfg.checkpoint_every = 150, 20, 3e-3, 150
    fit(model, traj, train_cfg, tmp_path, progress=False, loss_fn=api.classifier_loss)
    model.eval()
    with torch.no_grad():
        p = torch.sigmoid(model(model.frames(traj.q, traj.ctx, traj.valid)))
    assert ((p > 0.5) == (traj.ctx["status"] > 0)).float().mean() == 1.0
    m = api.binary_metrics(p.numpy(), traj.ctx["status"].numpy() > 0)
    assert m["accuracy"] == 1.0 and m["auc"] == 1.0 and m["n"] == 20


def test_rank_loss_pairs_only_solving_and_failing_rollouts_of_one_task():
    logit = torch.tensor([2.0, 0.0, 1.0, -1.0, 5.0], requires_grad=True)
    solved = torch.tensor([True, False, True, False, True])
    task = torch.tensor([0, 0, 1, 1, 2])  # task 2 has no failing rollout: no pair
    loss = rank_loss(logit, solved, task)
    assert loss.item() == pytest.approx(math.log1p(math.exp(-2.0)))  # both pairs have margin 2
    loss.backward()
    assert logit.grad[4] == 0 and logit.grad[0] < 0 < logit.grad[1]  # it raises the solved, lowers the failed
    offset = torch.tensor([3.0, 3.0, -7.0, -7.0, 0.0])  # a constant per task: the order within each task stays
    assert rank_loss(logit.detach() + offset, solved, task).item() == pytest.approx(loss.item())
    swapped = rank_loss(torch.tensor([0.0, 2.0, -1.0, 1.0, 5.0]), solved, task)
    assert swapped.item() == pytest.approx(math.log1p(math.exp(2.0)))
    empty = torch.zeros(3, requires_grad=True)
    none = rank_loss(empty, torch.tensor([True, True, False]), torch.tensor([0, 0, 1]))
    none.backward()
    assert none.item() == 0 and empty.grad is not None


def test_classifier_learns_from_the_rollouts_planning_shows_it(small, tmp_path):
    """The NFF-predicted training rollouts are the planner's rollouts of the same actions (padding aside);
    a run on "both" sees each rollout twice, true then predicted, with the real label."""
    nff = load_model(str(MODELS / "phyre" / "nff.pt")).eval()
    shards = [small.shard(0), small.shard(2)]  # different templates: different object counts, so padding
    traj, bank, _ = states_from_shards(shards)
    traj.length.fill_(traj.q.shape[1])
    pred = api.predicted_rollouts(nff, traj, bank, batch=7)  # batches that straddle the two shards
    lo = 0
    for sh in shards:
        b = BankBuilder()
        st = shard_states(sh, b)
        want = api.predict_states(nff, st, b, traj.n_frames, allow_nonfinite=True)
        assert np.isfinite(want["rotation"]).all()  # 00004:567 has a one-pixel object (extent clamped)
        n = st["obj_id"].shape[1]
        got = pred.q[lo:lo + len(sh), :, :n].double().numpy()
        # batching changes float rounding (~1e-4 px); the impulse solver's contacts switch on at a threshold,
        # so on some CPUs that rounding grows to ~0.1 px by the time a contact begins. A padding fault moves
        # objects by many pixels.
        np.testing.assert_allclose(got[..., :2] * SCENE, want["com"], atol=0.5)
        assert not np.allclose(got, traj.q[lo:lo + len(sh), :, :n].numpy(), atol=1e-3)  # not the true rollouts
        lo += len(sh)
    torch.testing.assert_close(pred.q[:, 0], traj.q[:, 0])  # predicted from the true frame 0
    exp = api.ClassifierExperiment(model_config={"dim": 16, "depth": 1, "heads": 2}, rollouts="both",
                                   nff=str(MODELS / "phyre" / "nff.pt"), val_tasks=1)
    exp.train.epochs, exp.train.batch_size = 1, 40
    out = api.train_classifier(small.root, tmp_path / "clf", exp, progress=False)
    meta = read_checkpoint(out)["meta"]
    assert meta["n_train"] == 2 * 3 * 10  # 3 training tasks (one of each template held out), twice
    assert meta["experiment"]["rollouts"] == "both"
    with pytest.raises(ValueError, match="needs the NFF checkpoint"):
        api.ClassifierExperiment(rollouts="nff")
    with pytest.raises(ValueError, match="must be one of"):
        api.ClassifierExperiment(rollouts="simulated")


def test_template_folds_leave_templates_out_and_the_classifier_sees_each_predicted_by_a_model_that_never_saw_it(
        small, tmp_path):
    """``template_fold=i/k`` trains without the i-th of k groups of templates (recorded in the checkpoint);
    ``rollouts="unseen"`` predicts every rollout with the checkpoint that left its template out."""
    exp = api.load_experiment(None, ["train.epochs=1", "train.batch_size=16", "model.hidden=16",
                                     "experiment.template_fold=1/3"])
    ckpt = api.train(small.root, tmp_path / "fold1", exp, progress=False)
    meta = read_checkpoint(ckpt)["meta"]
    assert meta["held_out_templates"] == ["00004"]  # sorted 00000, 00004, 00012: every 3rd from the 2nd
    assert meta["train_tasks"] + meta["val_tasks"] == 4 and not any(t.startswith("00004") for t in meta["val_task_ids"])
    # the other folds: the shipped weights, told which template they left out
    ck = torch.load(MODELS / "phyre" / "nff.pt", weights_only=True)
    folds = {"00004": str(ckpt)}
    for t in ("00000", "00012"):
        torch.save({**ck, "meta": {"held_out_templates": [t]}}, tmp_path / f"{t}.pt")
        folds[t] = str(tmp_path / f"{t}.pt")
    shards = [small.shard(i) for i in range(len(small))]
    traj, bank, tasks = states_from_shards(shards)
    loaded = {}
    got = api.unseen_predictions(list(folds.values()), traj, bank, tasks, loaded=loaded)
    assert sorted(loaded) == sorted(folds.values())
    kept = dict(loaded)
    again = api.unseen_predictions(list(folds.values()), traj, bank, tasks, loaded=loaded)  # no checkpoint read twice
    assert all(loaded[c] is kept[c] for c in kept) and torch.equal(again.q, got.q)
    for t, c in folds.items():
        rows = torch.tensor([s for s, task in enumerate(tasks) if task.startswith(t)])
        want = api.predicted_rollouts(load_model(c).eval(), traj.select(rows), bank)
        torch.testing.assert_close(got.q[rows], want.q)
    assert not torch.equal(got.q, api.predicted_rollouts(load_model(folds["00000"]).eval(), traj, bank).q)
    cexp = api.ClassifierExperiment(model_config={"dim": 16, "depth": 1, "heads": 2}, rollouts="unseen",
                                    nff=",".join(folds.values()), val_tasks=1)
    cexp.train.epochs, cexp.train.batch_size = 1, 40
    out = api.train_classifier(small.root, tmp_path / "clf", cexp, progress=False)
    assert read_checkpoint(out)["meta"]["n_train"] == 3 * 10
    with pytest.raises(ValueError, match=r"left out template\(s\) \['00012'\]"):
        api.unseen_predictions([folds["00000"], folds["00004"]], traj, bank, tasks)
    with pytest.raises(ValueError, match="left out by both"):
        api.unseen_template_models([folds["00000"], folds["00000"]], tasks)
    with pytest.raises(ValueError, match="trained on every template"):
        api.unseen_template_models([str(MODELS / "phyre" / "nff.pt")], tasks)
    with pytest.raises(ValueError, match="several checkpoints only"):
        api.ClassifierExperiment(rollouts="nff", nff="a.pt,b.pt")
    for bad in ("3/3", "1/1", "x"):
        with pytest.raises(ValueError, match="template_fold"):
            api.PhyreExperiment(template_fold=bad)


def test_binary_metrics_by_hand():
    m = api.binary_metrics(np.array([0.9, 0.8, 0.3, 0.1]), np.array([True, False, True, False]))
    assert m["accuracy"] == 0.5 and m["auc"] == 0.75
    assert m["brier"] == pytest.approx((0.01 + 0.64 + 0.49 + 0.01) / 4)


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """An unsharded and a 2-way sharded plan of the same 5 test tasks (one per template)."""
    root = tmp_path_factory.mktemp("plan")
    nff = load_model(str(MODELS / "phyre" / "nff.pt"))
    torch.manual_seed(0)
    clf = create_model("phyre_classifier", ClassifierConfig(dim=32, depth=1, heads=2)).eval()
    cfg = plan.PlanConfig(candidates=40, tasks_per_template=1)
    plan.run(root / "whole", nff, clf, cfg, progress=False)
    for i in (1, 0):
        plan.run(root / "sharded", nff, clf, cfg, shard=(i, 2), progress=False)
    return root, cfg


def test_sharded_plan_merges_to_the_unsharded_one(planned, worker):
    root, _ = planned
    whole, sharded = plan.merge(root / "whole", worker), plan.merge(root / "sharded", worker)
    assert whole["tasks"] == 5
    for name in ("random", "analytic", "classifier"):
        assert whole[name]["auccess"] == pytest.approx(sharded[name]["auccess"])
        # our AUCCESS of the submitted attempts is phyre.Evaluator's
        assert whole[name]["auccess"] == pytest.approx(whole[name]["auccess_phyre"], abs=1e-9)
    for f in sorted((root / "whole" / "tasks").glob("*.json")):
        a, b = json.loads(f.read_text()), json.loads((root / "sharded" / "tasks" / f.name).read_text())
        assert a["attempts"] == b["attempts"]
        for statuses in a["attempts"].values():  # valid attempts only, stopping at the first success
            assert 0 not in statuses and len(statuses) <= 100 and all(s < 1 for s in statuses[:-1])


def test_plan_refuses_another_config_and_merge_names_missing_tasks(planned, tmp_path):
    root, cfg = planned
    with pytest.raises(ValueError, match=r"another config \(candidates: \d+ -> 41"):
        plan.run(root / "whole", None, None, plan.PlanConfig(candidates=41, tasks_per_template=1), progress=False)
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "plan.json").write_text(json.dumps({"config": {}, "tasks": ["00008:000"]}))
    with pytest.raises(FileNotFoundError, match="1 of 1 tasks"):
        plan.merge(tmp_path / "p")
    import shutil

    shutil.copytree(root / "whole", tmp_path / "c")
    bad = sorted((tmp_path / "c" / "tasks").glob("*.json"))[0]
    bad.write_text(bad.read_text()[:50])
    with pytest.raises(ValueError, match=f"record {bad} is corrupt"):
        plan.merge(tmp_path / "c")
    # a run resumes only with the checkpoints that started it (plan.json names them by sha256)
    shutil.copytree(root / "whole", tmp_path / "m")
    meta = json.loads((tmp_path / "m" / "plan.json").read_text())
    with pytest.raises(ValueError, match=r"\(nff\) does not name the checkpoint"):  # planned before it was kept
        plan.run(tmp_path / "m", None, None, cfg, progress=False, models={"nff": "b" * 64})
    (tmp_path / "m" / "plan.json").write_text(json.dumps({**meta, "models": {"nff": "a" * 64}}))
    with pytest.raises(ValueError, match=r"\(nff\) was planned with another checkpoint \(sha256 aaaaaaaaaaaa"):
        plan.run(tmp_path / "m", None, None, cfg, progress=False, models={"nff": "b" * 64})
    with pytest.raises(ValueError, match="planned with a nff checkpoint"):
        plan.run(tmp_path / "m", None, None, cfg, progress=False)
    with pytest.raises(ValueError, match="candidates=0"):
        plan.PlanConfig(candidates=0)
    # a plan.json written before spread existed was made without it: it resumes as spread 0, not the default
    shutil.copytree(root / "whole", tmp_path / "o")
    meta = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert meta["config"]["spread"] == cfg.spread == 1.0
    del meta["config"]["spread"]
    (tmp_path / "o" / "plan.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"another config \(spread: 0.0 -> 1.0"):
        plan.run(tmp_path / "o", None, None, cfg, progress=False, models=meta["models"])
    legacy = dataclasses.replace(cfg, spread=0.0)
    assert plan.run(tmp_path / "o", None, None, legacy, progress=False, models=meta["models"]) == meta["tasks"]
    # and before the touching rule was configurable, with goal.py's rule (2.5 px for 4 frames)
    assert (cfg.touch_tolerance_px, cfg.touch_window) == (6.0, 6)
    del meta["config"]["touch_tolerance_px"], meta["config"]["touch_window"]
    (tmp_path / "o" / "plan.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"another config \(.*touch_tolerance_px: 2.5 -> 6.0"):
        plan.run(tmp_path / "o", None, None, legacy, progress=False, models=meta["models"])
    legacy = dataclasses.replace(legacy, touch_tolerance_px=2.5, touch_window=4)
    assert plan.run(tmp_path / "o", None, None, legacy, progress=False, models=meta["models"]) == meta["tasks"]
    with pytest.raises(ValueError, match="shard 2/2"):
        plan.run(tmp_path / "q", None, None, cfg, shard=(2, 2), progress=False)


def test_hybrid_plan_adds_its_ranking_and_leaves_the_others_as_they_were(planned, worker, tmp_path):
    root, cfg = planned
    nff = load_model(str(MODELS / "phyre" / "nff.pt"))
    with pytest.raises(ValueError, match="hybrid=true ranks by the classifier too"):
        plan.run(tmp_path / "none", nff, None, dataclasses.replace(cfg, hybrid=True), progress=False)
    torch.manual_seed(0)  # the planned fixture's classifier
    clf = create_model("phyre_classifier", ClassifierConfig(dim=32, depth=1, heads=2)).eval()
    plan.run(tmp_path / "hybrid", nff, clf, dataclasses.replace(cfg, hybrid=True), progress=False)
    res = plan.merge(tmp_path / "hybrid", worker)
    assert res["hybrid"]["auccess"] == pytest.approx(res["hybrid"]["auccess_phyre"], abs=1e-9)
    for f in sorted((root / "whole" / "tasks").glob("*.json")):
        fixed, hybrid = json.loads(f.read_text()), json.loads((tmp_path / "hybrid" / "tasks" / f.name).read_text())
        assert {k: hybrid["attempts"][k] for k in fixed["attempts"]} == fixed["attempts"]
        assert 0 not in hybrid["attempts"]["hybrid"] and len(hybrid["attempts"]["hybrid"]) <= 100
    # its scores: every candidate the analytic rule says reaches the goal above every other finite one
    mixed = 0
    for task in json.loads((root / "whole" / "plan.json").read_text())["tasks"]:
        handle, _, _ = worker.init([task])
        p = plan.predicted_scores(nff, clf, worker.candidates(handle, 0, action_cache(worker)[: cfg.candidates]),
                                  task, hybrid=True)
        reached, finite = p["score_analytic"] >= 0, np.isfinite(p["score_analytic"])
        assert np.array_equal(np.isfinite(p["score_hybrid"]), finite)
        if reached.any() and (~reached & finite).any():
            mixed += 1
            assert p["score_hybrid"][reached].min() > p["score_hybrid"][~reached & finite].max()
    assert mixed > 0


def test_refining_plan_starts_as_the_fixed_one_and_refines_only_after_failures(planned, worker, tmp_path):
    root, cfg = planned
    nff = load_model(str(MODELS / "phyre" / "nff.pt"))
    plan.run(tmp_path / "refined", nff, None, dataclasses.replace(cfg, refine=2, refine_steps=5), progress=False)
    res = plan.merge(tmp_path / "refined", worker)
    assert res["analytic"]["auccess"] == pytest.approx(res["analytic"]["auccess_phyre"], abs=1e-9)
    for f in sorted((root / "whole" / "tasks").glob("*.json")):
        fixed, refined = json.loads(f.read_text()), json.loads((tmp_path / "refined" / "tasks" / f.name).read_text())
        a, b = fixed["attempts"]["analytic"], refined["attempts"]["analytic"]
        assert b[0] == a[0] and 0 not in b and len(b) <= 100 and all(s < 1 for s in b[:-1])
        assert refined["attempts"]["random"] == fixed["attempts"]["random"]
        # one refinement per failed attempt, at most two
        assert len(refined["refine_wall_s"]["analytic"]) == min(2, len(b) - (b[-1] == 1))
        if a == [1]:
            assert b == [1]
    with pytest.raises(ValueError, match="another config"):  # a refined plan resumes only as one
        plan.run(tmp_path / "refined", nff, None, cfg, progress=False)
    with pytest.raises(ValueError, match="refine=-1"):
        plan.PlanConfig(refine=-1)
