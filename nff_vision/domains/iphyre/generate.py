"""I-PHYRE datasets from the public games (Appendix B): random elimination sequences played in ``iphyre``.

Per game, sequences are drawn as ``iphyre.utils.generate_actions`` draws them (distinct ones only) and
played until each split has its quota of successful and failed plays; a game's splits come from one stream,
so they never share a sequence. Splits (successes + failures per game):

- ``train``: 5 + 5 of each basic game (the paper's 100 trajectories)
- ``val``: 2 + 2 of each basic game (ours: checkpoint selection)
- ``within``: 10 + 10 of each basic game
- ``cross``: 10 + 10 of each of the 30 other games
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from . import games as G
from .data import save, stack
from .simulate import Episode, eliminable_centres, play, sample_actions


@dataclasses.dataclass(frozen=True)
class Split:
    name: str
    basic: bool  # basic games (else the 30 cross games)
    succeed: int
    fail: int


SPLITS = (Split("train", True, 5, 5), Split("val", True, 2, 2), Split("within", True, 10, 10),
          Split("cross", False, 10, 10))
MAX_TRIES = 20_000


def game_episodes(game: str, quotas: list[tuple[int, int]], seed: int) -> list[list[Episode]]:
    """Plays distinct random sequences of ``game`` until every ``(succeed, fail)`` quota, in order, is met."""
    rng = np.random.default_rng([seed, G.all_games().index(game)])
    E = len(eliminable_centres(game))
    out: list[list[Episode]] = [[] for _ in quotas]
    seen: set[tuple[float, ...]] = set()
    for _ in range(MAX_TRIES):
        if all(sum(e.success for e in o) == s and sum(not e.success for e in o) == f for o, (s, f) in zip(out, quotas)):
            return out
        a = sample_actions(E, rng)
        if tuple(a) in seen:
            continue
        seen.add(tuple(a))
        ep = play(game, a)
        for o, (s, f) in zip(out, quotas):
            have = sum(e.success == ep.success for e in o)
            if have < (s if ep.success else f):
                o.append(ep)
                break
    raise RuntimeError(f"{game}: could not find the requested successful/failed sequences in {MAX_TRIES} draws")


def generate(out_dir: str | os.PathLike, splits: list[str] | None = None, seed: int = 0,
             overwrite: bool = False, progress: bool = True) -> dict[str, Path]:
    """Writes ``<out_dir>/<split>.npz`` for the chosen splits; existing files are kept unless ``overwrite``."""
    names = [s.name for s in SPLITS]
    chosen = [s for s in SPLITS if splits is None or s.name in splits]
    bad = sorted(set(splits or []) - set(names))
    if bad:
        raise ValueError(f"unknown I-PHYRE split(s) {bad}; valid: {names}")
    out_dir = Path(out_dir)
    paths = {s.name: out_dir / f"{s.name}.npz" for s in chosen}
    todo = [s for s in chosen if overwrite or not paths[s.name].exists()]
    episodes: dict[str, list[Episode]] = {s.name: [] for s in todo}
    for basic in (True, False):
        group = [s for s in SPLITS if s.basic == basic]  # every split of the group, so streams stay fixed
        if not any(s in todo for s in group):
            continue
        games = G.BASIC if basic else G.cross_games()
        for game in tqdm(games, desc="iphyre " + ("basic" if basic else "cross"), disable=not progress):
            for s, eps in zip(group, game_episodes(game, [(s.succeed, s.fail) for s in group], seed)):
                if s in todo:
                    episodes[s.name].extend(eps)
    for s in todo:
        save(paths[s.name], stack(episodes[s.name]))
    return paths
