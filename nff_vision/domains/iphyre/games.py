"""The 40 public I-PHYRE games and the paper's splits (Appendix B): 10 basic games for training and the
within setting, 30 noisy / compositional / multi-ball games for the cross setting.

``iphyre`` imports pygame, which wants a display; this module sets ``SDL_VIDEODRIVER=dummy`` first so that
everything runs headless. Nothing else of the library imports ``iphyre``.
"""
from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

BASIC = ("support", "hinder", "direction", "hole", "fill", "seesaw", "angle", "impulse", "pendulum", "spring")
CANVAS = 600.0  # px; positions are stored in px and modelled in canvas units (px / 600)
FPS_SIM = 60  # pymunk steps per second
FPS_OUT = 10  # recorded frames per second (every 6th step)
MAX_TIME = 15.0  # s per game
MAX_OBJECTS = 12
MAX_ELIMINABLE = 6
BAR_RADIUS = 10.0  # px, every block is a segment of this radius


def all_games() -> tuple[str, ...]:
    from iphyre.games import GAMES

    return tuple(GAMES)


def cross_games() -> tuple[str, ...]:
    return tuple(g for g in all_games() if g not in BASIC)


def check_game(game: str) -> str:
    if game not in all_games():
        raise ValueError(f"unknown I-PHYRE game {game!r}; valid games: {list(all_games())}")
    return game


def game_spec(game: str) -> dict:
    """The game's layout from ``iphyre.games.PARAS``: blocks, balls, eliminable/dynamic flags, joints, springs."""
    from iphyre.games import PARAS

    return PARAS[check_game(game)]
