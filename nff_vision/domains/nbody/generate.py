"""N-body data with REBOUND (Appendix B): planetary and cometary systems around a central mass.

A central body rests at the origin; each orbiting body starts at radius r, azimuth phi in [0, 2 pi] and
elevation (polar tilt) theta in [-pi/6, pi/6], moving along the azimuthal direction with the Keplerian
speed sqrt(M / r) (planetary) or the escape speed sqrt(2 M / r) (cometary). Radii, angles and masses of
each case are drawn by a Latin hypercube with a seed of their own, so no two cases share draws. REBOUND's
ias15 integrates with G = 1 and frames are ``dt`` = 0.1 apart.
"""
from __future__ import annotations

import dataclasses
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.stats import qmc
from tqdm.auto import tqdm

from .data import save_npz


@dataclasses.dataclass(frozen=True)
class Case:
    """One system type of a split: ``count`` systems of ``n_orbiting`` bodies around a central mass."""

    kind: str  # "planetary" | "cometary"
    n_orbiting: int
    count: int
    frames: int
    radius: tuple[float, float] = (1.0, 3.0)
    mass: tuple[float, float] = (0.05, 0.1)
    central: tuple[tuple[float, float], ...] = ((3.0, 5.0), (7.0, 9.0))

    @property
    def name(self) -> str:
        return f"{self.kind}-{self.n_orbiting + 1}"


def _four(n: int, frames: int, **kw) -> list[Case]:
    return [Case(k, m, n, frames, **kw) for k in ("planetary", "cometary") for m in (1, 2)]


CROSS = dict(radius=(1.0, 5.0), mass=(0.05, 0.15), central=((3.0, 9.0),))
SPLITS: dict[str, list[Case]] = {
    "train": _four(50, 50),
    "val": _four(10, 50),
    "within": _four(50, 150),
    "cross": [Case(k, m, 50, 150, **CROSS) for k in ("planetary", "cometary") for m in (7, 9)],
}
SPLIT_SEEDS = {"train": 0, "val": 1, "within": 2, "cross": 3}


def _from_union(u: np.ndarray, intervals: tuple[tuple[float, float], ...]) -> np.ndarray:
    """Maps u in [0, 1) uniformly onto a union of intervals (by length)."""
    lengths = np.array([b - a for a, b in intervals])
    edges = np.concatenate([[0.0], np.cumsum(lengths) / lengths.sum()])
    out = np.empty_like(u)
    for (a, b), lo, hi, w in zip(intervals, edges[:-1], edges[1:], lengths):
        sel = (u >= lo) & (u < hi) if hi < 1 else (u >= lo)
        out[sel] = a + (u[sel] - lo) / (hi - lo) * w
    return out


def draw_initial_states(case: Case, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Latin-hypercube initial conditions: ``(pos [C, n+1, 3], vel [C, n+1, 3], mass [C, n+1])``."""
    n, C = case.n_orbiting, case.count
    u = qmc.LatinHypercube(d=1 + 4 * n, seed=seed).random(C)  # [C, 1 + 4n]
    central = _from_union(u[:, 0], case.central)
    r = case.radius[0] + u[:, 1::4] * (case.radius[1] - case.radius[0])
    phi = u[:, 2::4] * 2 * math.pi
    theta = (u[:, 3::4] - 0.5) * (math.pi / 3)
    m = case.mass[0] + u[:, 4::4] * (case.mass[1] - case.mass[0])
    radial = np.stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)], -1)
    tangent = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], -1)
    factor = 1.0 if case.kind == "planetary" else 2.0
    speed = np.sqrt(factor * central[:, None] / r)
    pos = np.concatenate([np.zeros((C, 1, 3)), r[..., None] * radial], 1)
    vel = np.concatenate([np.zeros((C, 1, 3)), speed[..., None] * tangent], 1)
    mass = np.concatenate([central[:, None], m], 1)
    return pos, vel, mass


def simulate(pos: np.ndarray, vel: np.ndarray, mass: np.ndarray, frames: int, dt: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """REBOUND ias15 (G = 1) from one initial state ``[n, 3]``; returns pos, vel ``[frames, n, 3]``."""
    import rebound

    sim = rebound.Simulation()
    sim.G = 1.0
    sim.integrator = "ias15"
    for p, v, m in zip(pos, vel, mass):
        sim.add(m=float(m), x=p[0], y=p[1], z=p[2], vx=v[0], vy=v[1], vz=v[2])
    out_p = np.empty((frames, len(mass), 3))
    out_v = np.empty_like(out_p)
    buf = np.empty((len(mass), 3), dtype=np.float64)
    for k in range(frames):
        sim.integrate(k * dt, exact_finish_time=1)
        sim.serialize_particle_data(xyz=buf)
        out_p[k] = buf
        sim.serialize_particle_data(vxvyvz=buf)
        out_v[k] = buf
    return out_p, out_v


def _simulate_job(args: tuple) -> tuple[np.ndarray, np.ndarray]:
    return simulate(*args)


def generate_split(cases: list[Case], seed: int, dt: float = 0.1, workers: int = 1,
                   progress: bool = True, desc: str = "") -> dict[str, np.ndarray]:
    """Simulates every system of ``cases``; arrays in the documented file format (padded to the largest N)."""
    inits, names = [], []
    for ci, case in enumerate(cases):
        p, v, m = draw_initial_states(case, seed=seed * 1000 + ci)
        inits += [(p[j], v[j], m[j], case.frames, dt) for j in range(case.count)]
        names += [case.name] * case.count
    S, T = len(inits), max(c.frames for c in cases)
    N = max(c.n_orbiting + 1 for c in cases)
    pos, vel = np.zeros((S, T, N, 3)), np.zeros((S, T, N, 3))
    mass, nb, ln = np.zeros((S, N)), np.zeros(S, np.int64), np.zeros(S, np.int64)
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            results = ex.map(_simulate_job, inits, chunksize=4)
            results = list(tqdm(results, total=S, disable=not progress, desc=desc or "rebound"))
    else:
        results = [_simulate_job(a) for a in tqdm(inits, disable=not progress, desc=desc or "rebound")]
    for j, ((p, v), init) in enumerate(zip(results, inits)):
        n, f = len(init[2]), init[3]
        pos[j, :f, :n], vel[j, :f, :n], mass[j, :n], nb[j], ln[j] = p, v, init[2], n, f
    return {"pos": pos, "vel": vel, "mass": mass, "n_bodies": nb, "length": ln, "dt": np.array(dt),
            "case": np.array(names)}


def generate(out_dir: str | os.PathLike, splits: list[str] | None = None, workers: int = 2, scale: float = 1.0,
             progress: bool = True, overwrite: bool = False) -> dict[str, Path]:
    """Writes ``<out_dir>/<split>.npz`` for each split (skipping existing files unless ``overwrite``).

    ``scale`` multiplies every case's count (e.g. 0.1 for a quick set); 1.0 is the paper's protocol.
    """
    out_dir = Path(out_dir)
    splits = list(SPLITS) if splits is None else splits
    paths = {}
    for split in splits:
        if split not in SPLITS:
            raise ValueError(f"unknown N-body split {split!r}; valid splits: {list(SPLITS)}")
        path = out_dir / f"{split}.npz"
        paths[split] = path
        if path.exists() and not overwrite:
            continue
        cases = [dataclasses.replace(c, count=max(1, round(c.count * scale))) for c in SPLITS[split]]
        save_npz(path, generate_split(cases, SPLIT_SEEDS[split], workers=workers, progress=progress, desc=split))
    return paths
