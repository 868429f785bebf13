import math

import pytest
import torch

from nff_vision.core.integrate import FIXED_GRID, IntegratorConfig, odeint



@pytest.fixture(autouse=True)
def float64():
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


def oscillator(t, y):
    """x'' = -x: x = cos t, v = -sin t from (1, 0)."""
    x, v = y
    return v, -x


def final_error(method: str, h: float) -> float:
    t = torch.tensor([0.0, 2.0])
    (x, v), _ = odeint(oscillator, (torch.tensor(1.0), torch.tensor(0.0)), t, method, h)
    return math.hypot(float(x[-1]) - math.cos(2.0), float(v[-1]) + math.sin(2.0))


@pytest.mark.parametrize("method,order", [(m, tb.order) for m, tb in FIXED_GRID.items()] + [("verlet", 2)])
def test_fixed_grid_methods_converge_at_their_order(method, order):
    e1, e2 = final_error(method, 0.02), final_error(method, 0.01)
    observed = math.log2(e1 / e2)
    assert abs(observed - order) < 0.25, f"{method}: observed order {observed:.2f}, expected {order}"


def test_adaptive_meets_tolerance_and_counts_evaluations():
    t = torch.linspace(0, 2.0, 5)
    (x, v), nfe = odeint(oscillator, (torch.tensor(1.0), torch.tensor(0.0)), t, "adaptive", tol=1e-9)
    assert torch.allclose(x, torch.cos(t), atol=1e-7)
    (_, _), nfe_loose = odeint(oscillator, (torch.tensor(1.0), torch.tensor(0.0)), t, "adaptive", tol=1e-4)
    assert 0 < nfe_loose < nfe


@pytest.mark.parametrize("method", ["euler", "rk4", "verlet"])
def test_backward_integration_returns_to_start(method):
    t = torch.linspace(0, 3.0, 31)
    y0 = (torch.tensor([1.0, 0.3]), torch.tensor([0.0, -0.5]))
    (x, v), _ = odeint(oscillator, y0, t, method, 1e-3)
    (xb, vb), _ = odeint(oscillator, (x[-1], v[-1]), t.flip(0), method, 1e-3)
    tol = 1e-2 if method == "euler" else 1e-9
    assert torch.allclose(xb[-1], y0[0], atol=tol) and torch.allclose(vb[-1], y0[1], atol=tol)
    assert torch.allclose(xb.flip(0), x, atol=tol)  # the same path, walked back


def test_substeps_hit_output_times_exactly():
    # x' = 1 from 0: every output time is reached exactly whatever the step size
    t = torch.tensor([0.0, 0.1, 0.25, 0.7])
    (x,), nfe = odeint(lambda t, y: (torch.ones_like(y[0]),), (torch.tensor(0.0),), t, "euler", 0.03)
    assert torch.allclose(x, t)
    assert nfe == 4 + 5 + 15  # ceil(0.1/0.03), ceil(0.15/0.03), ceil(0.45/0.03)


@pytest.mark.parametrize("step,per_frame", [(0.1, 1), (0.05, 2), (0.005, 20)])
def test_float32_frame_times_get_the_nominal_number_of_substeps(step, per_frame):
    # frame times k * 0.1 in float32 differ by 0.1 +- a few ulp; that must not add a substep
    t = torch.arange(150, dtype=torch.float32) * 0.1
    _, nfe = odeint(lambda t, y: (torch.ones_like(y[0]),), (torch.tensor(0.0),), t, "euler", step)
    assert nfe == 149 * per_frame


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="unknown integration method 'rk5'"):
        IntegratorConfig(method="rk5")
    with pytest.raises(ValueError, match="strictly"):
        odeint(oscillator, (torch.tensor(1.0), torch.tensor(0.0)), torch.tensor([0.0, 1.0, 0.5]), "euler", 0.1)
    with pytest.raises(ValueError, match="step_size"):
        odeint(oscillator, (torch.tensor(1.0), torch.tensor(0.0)), torch.tensor([0.0, 1.0]), "rk4")


def test_integrator_specs_parse_and_bad_ones_are_named():
    assert IntegratorConfig.parse("verlet:0.02") == IntegratorConfig("verlet", 0.02)
    assert IntegratorConfig.parse("adaptive").method == "adaptive"
    assert IntegratorConfig.parse("adaptive:1e-7").tol == 1e-7  # the number of an adaptive spec is its tolerance
    with pytest.raises(ValueError, match="'adaptive:0'.*tolerance must be > 0"):
        IntegratorConfig.parse("adaptive:0")
    with pytest.raises(ValueError, match="'verlet:fast'.*form METHOD"):
        IntegratorConfig.parse("verlet:fast")
    with pytest.raises(ValueError, match="'rk5:0.1'.*unknown integration method"):
        IntegratorConfig.parse("rk5:0.1")


def test_the_each_norm_holds_every_batch_member_to_the_tolerance():
    """50 slow oscillators and one fast one in a batch: the RMS over the batch dilutes the fast one's error
    (torchdiffeq's default), the worst member's RMS does not, so only ``each`` keeps it near the tolerance."""
    omega = torch.ones(51, 1, dtype=torch.float64)
    omega[-1] = 20.0

    def field(t, y):
        x, v = y
        return v, -omega ** 2 * x

    x0, v0 = torch.ones(51, 1, dtype=torch.float64), torch.zeros(51, 1, dtype=torch.float64)
    t = torch.linspace(0.0, 2.0, 5, dtype=torch.float64)
    exact = torch.cos(omega[-1] * t)
    err, nfe = {}, {}
    for norm in ("all", "each"):
        (x, _), nfe[norm] = odeint(field, (x0, v0), t, "adaptive", tol=1e-6, norm=norm)
        err[norm] = float((x[:, -1, 0] - exact).abs().max())
    assert err["each"] < 1e-5 < err["all"], err
    assert nfe["each"] > nfe["all"]
    assert IntegratorConfig.parse("adaptive:1e-6:each") == IntegratorConfig("adaptive", tol=1e-6, norm="each")
    with pytest.raises(ValueError, match="'verlet:0.1:each'.*only the adaptive method"):
        IntegratorConfig.parse("verlet:0.1:each")
    with pytest.raises(ValueError, match="unknown error norm 'max'"):
        IntegratorConfig("adaptive", tol=1e-6, norm="max")


def stiff_batch():
    """50 slow oscillators (omega 1) and one fast one (omega 20): ``(field_of, x0, v0, omega)``."""
    omega = torch.ones(51, 1, dtype=torch.float64)
    omega[-1] = 20.0

    def field_of(idx):
        w = omega[idx]
        return lambda t, y: (y[1], -w ** 2 * y[0])

    return field_of, torch.ones(51, 1, dtype=torch.float64), torch.zeros(51, 1, dtype=torch.float64), omega


def test_own_steps_hold_every_member_to_the_tolerance_at_a_fraction_of_the_shared_steps_cost():
    """With a step size per member the fast oscillator no longer sets the slow ones' steps: every member
    still meets the tolerance (like ``each``), for far fewer evaluations per member."""
    field_of, x0, v0, omega = stiff_batch()
    t = torch.linspace(0.0, 2.0, 21, dtype=torch.float64)  # outputs between steps come from the dense output
    exact = torch.cos(omega[:, 0] * t[:, None])  # [T, 51]
    (x, _), nfe = odeint(None, (x0, v0), t, "adaptive", tol=1e-7, norm="own", func_of=field_of)
    (_, _), nfe_each = odeint(field_of(torch.arange(51)), (x0, v0), t, "adaptive", tol=1e-7, norm="each")
    assert float((x[..., 0] - exact).abs().max()) < 1e-5
    assert nfe < nfe_each / 5, (nfe, nfe_each)
    # backward from the end returns to the start
    (xb, vb), _ = odeint(None, (x[-1], torch.stack([-omega[:, 0] * torch.sin(omega[:, 0] * 2.0)], -1)), t.flip(0),
                         "adaptive", tol=1e-9, norm="own", func_of=field_of)
    assert float((xb[-1] - x0).abs().max()) < 1e-4 and float(vb[-1].abs().max()) < 1e-3


def test_own_steps_need_the_field_of_a_subset_and_leave_a_diverged_member_alone():
    field_of, x0, v0, _ = stiff_batch()
    t = torch.linspace(0.0, 1.0, 3, dtype=torch.float64)
    with pytest.raises(ValueError, match="norm 'own'.*needs func_of"):
        odeint(field_of(torch.arange(51)), (x0, v0), t, "adaptive", norm="own")
    x0 = x0.clone()
    x0[3] = float("nan")  # one member diverged: it stays NaN, the others are integrated as before
    (x, _), _ = odeint(None, (x0, v0), t, "adaptive", tol=1e-7, norm="own", func_of=field_of)
    assert torch.isnan(x[:, 3]).all() and torch.isfinite(x[:, :3]).all()
    assert IntegratorConfig.parse("adaptive:1e-6:own") == IntegratorConfig("adaptive", tol=1e-6, norm="own")
