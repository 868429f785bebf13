import math

import numpy as np

from nff_vision.domains.nbody.generate import SPLITS, draw_initial_states, simulate


def energy(pos, vel, mass):
    """Total energy (G = 1) of frames ``[T, N, 3]``."""
    ke = 0.5 * (mass[None, :, None] * vel ** 2).sum((1, 2))
    pe = 0.0
    for i in range(len(mass)):
        for j in range(i + 1, len(mass)):
            pe = pe - mass[i] * mass[j] / np.linalg.norm(pos[:, i] - pos[:, j], axis=-1)
    return ke + pe


def test_draws_lie_in_the_paper_ranges_and_cases_do_not_share_draws():
    for case in SPLITS["train"] + SPLITS["cross"]:
        pos, vel, mass = draw_initial_states(case, seed=7)
        r = np.linalg.norm(pos[:, 1:], axis=-1)
        assert case.radius[0] <= r.min() and r.max() <= case.radius[1]
        elev = np.arcsin(pos[:, 1:, 2] / r)
        assert np.abs(elev).max() <= math.pi / 6 + 1e-12
        assert case.mass[0] <= mass[:, 1:].min() and mass[:, 1:].max() <= case.mass[1]
        assert all(any(a <= m <= b for a, b in case.central) for m in mass[:, 0])
        speed = np.linalg.norm(vel[:, 1:], axis=-1)
        factor = 1.0 if case.kind == "planetary" else 2.0
        assert np.allclose(speed, np.sqrt(factor * mass[:, :1] / r))
        assert np.allclose((pos[:, 1:] * vel[:, 1:]).sum(-1), 0)  # tangential
    a, b = (draw_initial_states(c, seed=1000 + i)[0] for i, c in enumerate(SPLITS["train"][:2]))
    assert not np.allclose(np.linalg.norm(a[:, 1], axis=-1), np.linalg.norm(b[:, 1], axis=-1))


def test_rebound_trajectories_conserve_energy_and_follow_kepler():
    case = SPLITS["train"][0]  # planetary, one orbiting body
    pos0, vel0, mass = (x[0] for x in draw_initial_states(case, seed=3))
    pos, vel = simulate(pos0, vel0, mass, frames=150)
    e = energy(pos, vel, mass)
    assert np.abs(e - e[0]).max() < 1e-9 * abs(e[0])
    # relative orbit: nearly circular with the Kepler period 2 pi sqrt(a^3 / (M + m))
    rel = pos[:, 1] - pos[:, 0]
    r = np.linalg.norm(rel, axis=-1)
    r0 = r[0]
    assert r.max() / r.min() < 1.2
    mu = mass.sum()
    vrel = vel0[1] - vel0[0]
    a = 1 / (2 / r0 - (vrel ** 2).sum() / mu)  # vis-viva
    period = 2 * math.pi * math.sqrt(a ** 3 / mu)
    L = np.cross(rel, vel[:, 1] - vel[:, 0])
    assert np.allclose(L, L[0], rtol=1e-8, atol=1e-10)  # angular momentum
    if period < 14.9:  # one full orbit inside the 15 time units: back where it started
        k = int(round(period / 0.1))
        assert np.linalg.norm(rel[k] - rel[0]) < 0.15 * r0
