"""Interactive planning on I-PHYRE (§4.4, Table A5): the model as a mental simulator, refined after failures.

Per game and trial, each of 5 rounds draws 500 random elimination sequences, rolls every one out with the
model from the game's initial scene, and executes the best in the real simulator. The model predicts a
success when every red ball's centre passes below the canvas within 15 s; candidates are ranked by the
lowest ball's deepest point (so near-misses rank above clear failures). After a failed execution the
*refined* variant fine-tunes on every play observed so far in that trial (the one trainer, ``core.fit``);
the *fixed* variant keeps the trained model; *random* executes one of the same candidates at random.
``p_i`` is the success rate of round ``i`` over the trials, and the cumulative success after round ``n`` is
``1 - prod_{i <= n} (1 - p_i)``, as in the paper. One atomic JSON record per game: runs resume.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from ...config import config_diff, from_dict, to_dict
from ...core.data import Trajectories
from ...core.train import TrainConfig, fine_tune
from ...io import write_json
from ...planning.planners import VARIANTS, cumulative, interactive_trial
from ...planning.records import RunRecords, parse_shard
from ...runtime import model_device
from . import games as G
from .api import dynamic_loss
from .data import stack, to_trajectories
from .simulate import Episode, eliminable_centres, play, sample_actions

@dataclasses.dataclass
class PlanConfig:
    """Paper protocol: 500 candidates, 5 rounds, 20 trials per game, the 30 cross games."""

    candidates: int = 500
    rounds: int = 5
    trials: int = 20
    seed: int = 0
    games: str = "cross"  # "cross", "basic" or a comma-separated list of games
    chunk_frames: int = 10  # rollouts advance this many frames at a time; decided candidates drop out
    step_size: float = 0.0  # integration step of the planning rollouts, s; 0 = the model's own
    refine_epochs: int = 30  # fine-tuning passes over the observed plays after each failure
    refine_lr: float = 1e-4
    # frames per refinement window; 6 = the training setting, used by the recorded planning runs. Measured on
    # the shipped model and one hinder play: 40 epochs at 1e-3 on 6-frame windows left its 15 s rollout worse
    # (RMSE 0.114 -> 0.156), on 31-frame windows cut it to 0.005 (scripts/studies/iphyre_refine_windows.py, 2026-12-13);
    # on the tests' weaker model 31-frame windows made it worse.
    refine_segment: int = 6
    refine_bf16: bool = True  # bf16 matmuls while refining (the recorded runs); false on CPUs without native bf16

    def __post_init__(self) -> None:
        for k in ("candidates", "rounds", "trials", "chunk_frames", "refine_epochs", "refine_segment"):
            if getattr(self, k) < 1:
                raise ValueError(f"plan.{k} must be >= 1, got {getattr(self, k)}")

    def game_list(self) -> tuple[str, ...]:
        if self.games == "cross":
            return G.cross_games()
        if self.games == "basic":
            return G.BASIC
        return tuple(G.check_game(g) for g in self.games.split(","))


def initial_scene(game: str) -> Trajectories:
    """The game's initial scene (everything at rest) as a one-trajectory, one-frame ``Trajectories``."""
    ep = play(game, np.zeros(len(eliminable_centres(game))), record=True)
    ep = dataclasses.replace(ep, length=2)
    return to_trajectories(stack([ep])).truncate(1)


def candidate_batch(scene: Trajectories, game: str, actions: np.ndarray) -> Trajectories:
    """``scene`` repeated for every candidate ``[K, E]``, each with its own elimination times."""
    K = len(actions)
    idx = torch.zeros(K, dtype=torch.long)
    batch = scene.select(idx)
    eli = torch.nonzero(batch.ctx["dynamic"].new_tensor(G.game_spec(game)["eli"]) > 0)[:, 0]
    t = torch.as_tensor(actions, dtype=batch.q.dtype)
    elim = batch.ctx["elim_time"].clone()
    elim[:, eli] = torch.where(t > 0, t, torch.full_like(t, math.inf))
    return Trajectories(batch.q, batch.qd, batch.length, batch.valid, batch.dt, {**batch.ctx, "elim_time": elim})


REST_SPEED = 1e-3  # canvas units / s (0.6 px/s): a scene whose objects all move slower has come to rest


@torch.no_grad()
def score(model: torch.nn.Module, scene: Trajectories, game: str, actions: np.ndarray, chunk: int = 10,
          frames: int = 150) -> np.ndarray:
    """``[K]`` predicted depth of the shallowest ball's deepest point (canvas units; > 1: every ball out).

    Candidates leave the batch once decided: every ball out, a diverged state, or everything at rest
    with no elimination still to come (nothing will move again). Rolled out on the model's device.
    """
    model.eval()
    dev = model_device(model)
    batch = candidate_batch(scene, game, actions).to(dev)
    balls = (batch.ctx["ball"] > 0.5)[0]
    moving = (batch.ctx["dynamic"] > 0)[0]
    elim = batch.ctx["elim_time"]
    last_click = torch.where(torch.isfinite(elim), elim, torch.zeros_like(elim)).amax(1)  # [K]
    best = torch.full((len(actions),), -math.inf, device=dev)
    deepest = torch.full((len(actions), int(balls.sum())), -math.inf, device=dev)
    q, qd, ctx = batch.q[:, 0], batch.qd[:, 0], dict(batch.ctx)
    alive = torch.arange(len(actions), device=dev)
    for start in range(0, frames - 1, chunk):
        n = min(chunk, frames - 1 - start)
        times = torch.arange(n + 1, dtype=q.dtype, device=dev) * batch.dt
        ctx["t0"] = torch.full((len(alive),), start * batch.dt, dtype=q.dtype, device=dev)
        qs, qds = model.rollout(q, qd, ctx, times)
        y = qs[..., 1][:, :, balls]  # [A, n + 1, balls]
        deepest[alive] = torch.maximum(deepest[alive], torch.nan_to_num(y, nan=-math.inf).amax(1))
        best[alive] = deepest[alive].amin(1)
        q, qd = qs[:, -1], qds[:, -1]
        now = (start + n) * batch.dt
        at_rest = (qd[:, moving].abs().amax((1, 2)) < REST_SPEED) & (last_click[alive] < now)
        keep = (best[alive] <= 1.0) & torch.isfinite(q).all(-1).all(-1) & ~at_rest
        alive, q, qd = alive[keep], q[keep], qd[keep]
        ctx = {k: v[keep] for k, v in ctx.items()}
        if not len(alive):
            break
    return best.cpu().numpy()


def refine(model: torch.nn.Module, observed: list[Episode], cfg: PlanConfig, seed: int) -> torch.nn.Module:
    """Fine-tunes a copy of ``model`` on the observed plays with the one trainer."""
    tuned = copy.deepcopy(model)
    traj = to_trajectories(stack(observed))
    segment = max(2, min(cfg.refine_segment, int(traj.length.max())))  # a play may end sooner
    tc = TrainConfig(epochs=cfg.refine_epochs, segment=segment, segment_stride=5, batch_size=150, lr=cfg.refine_lr,
                     lr_min=cfg.refine_lr / 10, weight_decay=1e-5, autocast_bf16=cfg.refine_bf16, grad_clip=1.0, seed=seed,
                     checkpoint_every=cfg.refine_epochs)
    return fine_tune(tuned, traj, tc, loss_fn=dynamic_loss)


def draw_candidates(n_eliminable: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """``[k, E]`` random elimination sequences: one round's candidates."""
    return np.stack([sample_actions(n_eliminable, rng) for _ in range(k)])


def trial_rng(cfg: PlanConfig, game: str, trial: int) -> np.random.Generator:
    """A trial's random stream, seeded by its index alone (so trials planned later extend a record exactly)."""
    return np.random.default_rng([cfg.seed, G.all_games().index(game), trial])


def first_pick(model: torch.nn.Module, game: str, cfg: PlanConfig, trial: int) -> list[float]:
    """The sequence the model executes in round 1 of ``trial`` (the same for the fixed and refined variants):
    replaying it against a record checks which model planned that record."""
    cands = draw_candidates(len(eliminable_centres(game)), cfg.candidates, trial_rng(cfg, game, trial))
    return cands[int(np.argmax(score(model, initial_scene(game), game, cands, cfg.chunk_frames)))].tolist()


def plan_game(model: torch.nn.Module, game: str, cfg: PlanConfig, first_trial: int = 0) -> dict[str, Any]:
    """Trials ``first_trial .. cfg.trials - 1`` of one game (each seeded by its index alone, so trials planned
    later extend a record exactly; ``planners.interactive_trial``); returns per-variant success per round
    ``[trials, rounds]`` and the actions."""
    scene = initial_scene(game)
    E = len(eliminable_centres(game))

    def execute(a: np.ndarray):
        ep = play(game, a)
        return ep.success, ep

    trials = []
    for trial in range(first_trial, cfg.trials):
        rng = trial_rng(cfg, game, trial)
        trials.append(interactive_trial(
            model, cfg.rounds, lambda: draw_candidates(E, cfg.candidates, rng),
            lambda m, cands: score(m, scene, game, cands, cfg.chunk_frames), lambda k: int(rng.integers(k)), execute,
            lambda observed, r: refine(model, observed, cfg, seed=cfg.seed + 1000 * trial + r)))
    return {"game": game, "config": to_dict(cfg),
            **{f"success_{v}": [[s for s, _ in t[v]] for t in trials] for v in VARIANTS},
            "actions": {v: [a.tolist() for t in trials for _, a in t[v]] for v in VARIANTS}}


def run(ckpt: str | os.PathLike, out_dir: str | os.PathLike, cfg: PlanConfig, progress: bool = True,
        shard: tuple[int, int] | str = (0, 1), device: str = "cpu") -> dict[str, Any]:
    """Plans every game of ``cfg`` (one record ``<out>/<game>.json`` each; finished games are skipped, and
    a record of the same config with fewer trials gets only the missing ones).

    ``shard = (i, n)`` plans only every n-th game from the i-th; the summary covers every record present.
    Each record keeps the sha256 of ``ckpt`` (``ckpt_sha256``) and is only extended with that checkpoint.
    Rollouts and refinement run on ``device``.
    """
    i, n = parse_shard(shard)
    from ...core.checkpoint import fingerprint, load_model, same_model

    model = load_model(ckpt, device, step_size=cfg.step_size or None, domain="iphyre")  # step_size 0: the checkpoint's own step
    sha = fingerprint(ckpt)
    rec = RunRecords(Path(out_dir), what="games")  # one <game>.json per game, each with its config: extended by later trials
    for game in tqdm(cfg.game_list()[i::n], desc="iphyre plan", disable=not progress):
        path = rec.path(game)
        if not path.exists():
            write_json(path, {**plan_game(model, game, cfg), "ckpt_sha256": sha})
            continue
        rec = json.loads(path.read_text())
        same_model(str(path), rec.get("ckpt_sha256"), sha)
        done = from_dict(PlanConfig, rec["config"])
        if dataclasses.replace(done, trials=cfg.trials) != cfg or done.trials > cfg.trials:
            diff = config_diff(rec["config"], to_dict(cfg))
            more = " (a record is only extended to more trials)" if done.trials > cfg.trials else ""
            raise ValueError(f"{path} was planned with another config ({diff}){more}; use a new --out")
        if done.trials < cfg.trials:
            write_json(path, extended(rec, plan_game(model, game, cfg, first_trial=done.trials)))
    return summary(out_dir, cfg)


def extended(rec: dict[str, Any], more: dict[str, Any]) -> dict[str, Any]:
    """A game's record followed by the record of its later trials (``more``, whose config it takes)."""
    out = {**rec, "config": more["config"], "actions": {v: rec["actions"][v] + more["actions"][v] for v in VARIANTS}}
    for v in VARIANTS:
        out[f"success_{v}"] = rec[f"success_{v}"] + more[f"success_{v}"]
    return out


def summary(out_dir: str | os.PathLike, cfg: PlanConfig) -> dict[str, Any]:
    """Cumulative success per round (mean ± SEM over games; SEM None for one game) of every variant.

    ``trials`` is what the records hold: one count, or a sorted list of counts while a directory is being
    extended (``trials_by_game`` then says which game has how many); ``ckpt_sha256`` the checkpoint that
    planned them (a list where records of several meet; "None" for records from before it was kept)."""
    rec = RunRecords(Path(out_dir))
    recs = [json.loads(rec.path(g).read_text()) for g in cfg.game_list() if rec.path(g).exists()]
    held = {r["game"]: len(r["success_refined"]) for r in recs}
    counts = sorted(set(held.values()))
    shas = sorted({str(r.get("ckpt_sha256")) for r in recs})
    out: dict[str, Any] = {"games": len(recs), "trials": counts[0] if len(counts) == 1 else counts,
                           "candidates": cfg.candidates, "ckpt_sha256": shas[0] if len(shas) == 1 else shas}
    if len(counts) > 1:
        out["trials_by_game"] = held
    for v in VARIANTS:
        per_game = np.array([cumulative(np.array(r[f"success_{v}"])) for r in recs])  # [games, rounds]
        if not len(per_game):
            continue
        sem = per_game.std(0, ddof=1) / math.sqrt(len(per_game)) if len(per_game) > 1 else [None] * cfg.rounds
        out[v] = {f"round{i + 1}": float(m) for i, m in enumerate(per_game.mean(0))}
        out[v].update({f"round{i + 1}_sem": None if s is None else float(s) for i, s in enumerate(sem)})
    return out
