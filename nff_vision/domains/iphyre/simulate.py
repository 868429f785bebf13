"""Playing an I-PHYRE game in the real simulator (``iphyre`` on pymunk) and recording what happened.

An *action sequence* is one elimination time per eliminable block, in object order (seconds; 0 means the
block is never removed), as ``iphyre.utils.generate_actions`` draws them. ``play`` steps pymunk exactly as
``IPHYRE.simulate`` does — at most one click per 1/60 s step, in order of time, the same float clock, the
same elimination routine and success test — so its success label is the simulator's own. Every 6th step
(10 fps) it records, for every object, the centre, orientation, linear and angular velocity read from the
pymunk bodies (``get_all_property`` has no velocities). Recording ends with the first frame in which a
moving object has left through the bottom of the canvas (centre below 600 px: out of the game, as the
success test counts balls; a ball falling on for seconds would otherwise dominate every error), while the
simulation runs on to its own end for the success label: every red ball out, or 15 s.

Orientation is the direction of a bar's segment (its initial direction plus the body's rotation, never
wrapped), and the body's rotation for a ball.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import games as G

JOINT, SPRING = 1, 2  # bond codes


@dataclasses.dataclass
class Episode:
    """One recorded play of a game. Shapes: ``T`` frames (``length`` of them valid), ``N`` objects."""

    game: str
    actions: np.ndarray  # [E] elimination time per eliminable block (0 = never)
    pos: np.ndarray  # [T, N, 2] px (y down)
    angle: np.ndarray  # [T, N] rad
    vel: np.ndarray  # [T, N, 2] px/s
    omega: np.ndarray  # [T, N] rad/s
    half_length: np.ndarray  # [N] px (0 for balls)
    radius: np.ndarray  # [N] px
    ball: np.ndarray  # [N] bool
    eliminable: np.ndarray  # [N] bool
    dynamic: np.ndarray  # [N] bool
    elim_time: np.ndarray  # [N] s, inf where never eliminated
    bond: np.ndarray  # [N, N] int8, JOINT or SPRING between the two objects (symmetric), else 0
    bond_rest: np.ndarray  # [N, N] px: a joint's fixed distance, a spring's rest length (symmetric), else 0
    success: bool
    length: int  # recorded frames

    @property
    def n_objects(self) -> int:
        return len(self.radius)


def eliminable_centres(game: str) -> list[list[float]]:
    """Click positions of the game's eliminable blocks in object order (their centres)."""
    spec = G.game_spec(game)
    n_balls = len(spec["ball"])
    return [[(a[0] + b[0]) / 2, (a[1] + b[1]) / 2] for (a, b), e in zip(spec["block"], spec["eli"][:-n_balls]) if e]


def check_actions(game: str, actions) -> np.ndarray:
    times = np.asarray(actions, dtype=np.float64).reshape(-1)
    n = len(eliminable_centres(game))
    if len(times) != n:
        raise ValueError(f"game {game!r} has {n} eliminable blocks; an action sequence needs {n} times, got {len(times)}")
    if not np.isfinite(times).all() or (times < 0).any() or (times > G.MAX_TIME).any():
        raise ValueError(f"elimination times must lie in [0, {G.MAX_TIME}] s (0 = never), got {times.tolist()}")
    return times


def play(game: str, actions, record: bool = True) -> Episode:
    """Plays ``game`` with one elimination time per eliminable block; records 10 fps frames if ``record``."""
    from iphyre.simulator import IPHYRE

    times = check_actions(game, actions)
    env = IPHYRE(game)
    env.reset()
    bodies = list(env.space.bodies)
    N = len(bodies)
    shapes = [next(iter(b.shapes)) for b in bodies]
    is_ball = np.array([hasattr(s, "radius") and not hasattr(s, "a") for s in shapes])
    base = np.array([0.0 if ball else math.atan2(s.b[1] - s.a[1], s.b[0] - s.a[0]) for s, ball in zip(shapes, is_ball)])
    half = np.array([0.0 if ball else 0.5 * math.dist(tuple(s.a), tuple(s.b)) for s, ball in zip(shapes, is_ball)])
    spec = G.game_spec(game)
    bond = np.zeros((N, N), np.int8)
    for code, key in ((JOINT, "joint"), (SPRING, "spring")):
        for i, j in spec.get(key, []):
            bond[i, j] = bond[j, i] = code
    rest = bond_rest(env.space, bodies)
    dyn = np.array(spec["dynamic"], bool)
    clicks = sorted(zip(times.tolist(), eliminable_centres(game)), key=lambda a: a[0])
    steps_per_frame = G.FPS_SIM // G.FPS_OUT
    T = int(round(G.MAX_TIME * G.FPS_OUT))
    pos = np.zeros((T, N, 2), np.float32)
    angle, omega = np.zeros((T, N), np.float32), np.zeros((T, N), np.float32)
    vel = np.zeros((T, N, 2), np.float32)
    elim = np.full(N, np.inf)
    alive = {id(b): i for i, b in enumerate(bodies)}
    frame, step, k, clock, success = 0, 0, 0, 0.0, False
    while clock < env.max_time:  # the loop of IPHYRE.simulate
        if k < len(clicks) and clock >= clicks[k][0]:
            if clicks[k][0] != 0 and env.eliminate(clicks[k][1]) != -1:
                gone = set(alive) - {id(b) for b in env.space.bodies}
                for key in gone:
                    elim[alive.pop(key)] = clock
            k += 1
        if record and step % steps_per_frame == 0 and frame < T:
            _record(bodies, base, elim, pos, angle, vel, omega, frame)
            frame += 1
            record = not (pos[frame - 1, dyn, 1] > G.CANVAS).any()  # something left the game: stop here
        env.space.step(env.timestep)
        clock += env.timestep
        step += 1
        if env.examine_success():
            success = True
            break
    eli = np.array(spec["eli"], bool)
    radius = np.array([s.radius for s in shapes], np.float32)
    return Episode(game, times.astype(np.float32), pos, angle, vel, omega, half.astype(np.float32), radius, is_ball,
                   eli, dyn, elim, bond, rest, success, frame)


def bond_rest(space, bodies) -> np.ndarray:
    """``[N, N]`` px read from the pymunk constraints: a pin joint's distance (fixed when it is made), a damped
    spring's rest length (iphyre's are 20 px, far shorter than the distance a game starts them at)."""
    import pymunk

    index = {id(b): i for i, b in enumerate(bodies)}
    rest = np.zeros((len(bodies), len(bodies)), np.float32)
    for c in space.constraints:
        i, j = index[id(c.a)], index[id(c.b)]
        if isinstance(c, pymunk.PinJoint):
            rest[i, j] = rest[j, i] = c.distance
        elif isinstance(c, pymunk.DampedSpring):
            rest[i, j] = rest[j, i] = c.rest_length
        else:
            raise ValueError(f"unexpected pymunk constraint {type(c).__name__} between objects {i} and {j}")
    return rest


def _record(bodies, base, elim, pos, angle, vel, omega, t) -> None:
    for i, b in enumerate(bodies):
        if np.isfinite(elim[i]):  # eliminated (always a static block): it keeps its last pose
            pos[t, i], angle[t, i] = pos[t - 1, i], angle[t - 1, i]
            continue
        pos[t, i] = b.position
        angle[t, i] = base[i] + b.angle
        vel[t, i] = b.velocity
        omega[t, i] = b.angular_velocity


def sample_actions(n_eliminable: int, rng: np.random.Generator, epsilon: float = 0.2,
                   max_action_time: float = 7.0, interval: float = 0.1) -> np.ndarray:
    """One random sequence as ``iphyre.utils.generate_actions`` draws it: distinct times on a 0.1 s grid
    below 7 s, each dropped (set to 0, never) with probability ``epsilon``."""
    grid = np.round(np.arange(0.0, max_action_time, interval), 6)
    t = rng.choice(grid, size=n_eliminable, replace=False)
    return (t * (rng.uniform(size=n_eliminable) > epsilon)).astype(np.float64)
