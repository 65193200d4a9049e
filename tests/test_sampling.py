"""Tests of `rtcontrol.sampling`: a continuous plant as a discrete ZOH block.

Conventions checked here:

- state (x, v); ``oscillator_zoh`` returns ``Phi`` of shape (2, 2) and
  ``Gamma`` of shape (2,), ``x[k+1] = Phi x[k] + Gamma u[k]``;
- ``sampled_plant`` keeps the plant's signal names (states ``['x', 'v']``,
  input ``['u']``, outputs ``['x', 'v', 'm', 'd', 'c']``) and has ``dt``;
- u[k] is held over [t_k, t_{k+1}); the output at sample k is the plant
  output at t_k; time-varying parameters are those in force at the interval
  midpoint t_k + dt/2, so a step at t_s acts from the sample nearest t_s.

References are independent of the code under test: ``scipy.linalg.expm`` via
``scipy.signal.cont2discrete(..., method='zoh')`` and ``solve_ivp`` (DOP853)
of eq. (1), integrated interval by interval with the input held.
"""

import math

import control as ct
import numpy as np
import pytest
import scipy.signal
from scipy.integrate import solve_ivp

from rtcontrol.plants import spring_mass_damper
from rtcontrol.sampling import oscillator_zoh, sampled_plant, zoh_matrices
from rtcontrol.scenarios import LinearScenario, StepSchedule

# Table 1, mid-range oscillator
M1, D1, C1, DT1 = 1e-7, 3e-5, 30.0, 3.6e-6
W0_1 = math.sqrt(C1 / M1)
D_CRIT1 = 2.0 * math.sqrt(M1 * C1)  # critical damping of (M1, C1)


def _ab(m, d, c):
    """Continuous state-space (A, B) of eq. (1) for the state (x, v)."""
    return np.array([[0.0, 1.0], [-c / m, -d / m]]), np.array([[0.0], [1.0 / m]])


def _ivp_staircase(t, u, x0, params_of_k):
    """States at t_k of eq. (1) with u[k] held on [t_k, t_{k+1}).

    `params_of_k(k)` gives (m, d, c) in force on interval k. Each interval is
    integrated separately by DOP853, so the held input and a parameter step
    at a grid point are represented exactly.
    """
    x = np.asarray(x0, dtype=float)
    out = [x]
    for k in range(len(t) - 1):
        m, d, c = params_of_k(k)

        def f(s, z, uk=u[k], m=m, d=d, c=c):
            return [z[1], (uk - d * z[1] - c * z[0]) / m]

        sol = solve_ivp(f, (t[k], t[k + 1]), x, method="DOP853",
                        rtol=1e-11, atol=[1e-16, 1e-12])
        assert sol.success, sol.message
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out).T


def _staircase_input(t):
    """A held input with an off-resonant harmonic and a DC part (in N)."""
    return 0.5 * np.cos(0.9 * W0_1 * t) + 0.1


def _rel_max_err(actual, desired):
    """Max error of each state row, relative to that row's max magnitude."""
    return np.max(np.abs(actual - desired), axis=1) / np.max(np.abs(desired), axis=1)


# ---------------------------------------------------------------------------
# oscillator_zoh: closed form vs matrix exponential
# ---------------------------------------------------------------------------
ZOH_CASES = [
    #  m      d                       c     dt
    (M1,    D1,                      C1,   DT1),
    (M1,    D_CRIT1 * (1 + 1e-7),    C1,   DT1),
    (M1,    D_CRIT1 * (1 - 1e-7),    C1,   DT1),
    (M1,    D_CRIT1,                 C1,   DT1),
    (M1,    5 * D_CRIT1,             C1,   DT1),
    (1.0,   0.2,                     1.0,  0.042),
    (1.0,   10.0,                    1.0,  0.042),
    (1.0,   2.0,                     1.0,  0.042),   # omega_d^2 == 0.0 exactly in float
]
ZOH_IDS = ["underdamped-table1", "critical-plus", "critical-minus", "critical",
           "overdamped-5x", "underdamped-table2", "overdamped-table2", "critical-exact"]


@pytest.mark.parametrize("m, d, c, dt", ZOH_CASES, ids=ZOH_IDS)
def test_oscillator_zoh_matches_expm(m, d, c, dt):
    Phi, Gamma = oscillator_zoh(m, d, c, dt)
    assert Phi.shape == (2, 2) and Gamma.shape == (2,)
    A, B = _ab(m, d, c)
    Phi_ref, Gamma_ref = zoh_matrices(A, B, dt)
    # algebraic identity in float64 (closed form vs expm): rtol 1e-12
    np.testing.assert_allclose(Phi, Phi_ref, rtol=1e-12, atol=0)
    np.testing.assert_allclose(Gamma, Gamma_ref.ravel(), rtol=1e-12, atol=0)


@pytest.mark.parametrize("m, d, c, dt", ZOH_CASES, ids=ZOH_IDS)
def test_oscillator_zoh_matches_cont2discrete(m, d, c, dt):
    A, B = _ab(m, d, c)
    Ad, Bd, _, _, _ = scipy.signal.cont2discrete(
        (A, B, np.eye(2), np.zeros((2, 1))), dt, method="zoh")
    Phi, Gamma = oscillator_zoh(m, d, c, dt)
    # algebraic identity in float64 (closed form vs scipy's ZOH): rtol 1e-12
    np.testing.assert_allclose(Phi, Ad, rtol=1e-12, atol=0)
    np.testing.assert_allclose(Gamma, Bd.ravel(), rtol=1e-12, atol=0)


def _sylvester_zoh(m, d, c, dt):
    """ZOH of an overdamped oscillator by Sylvester's formula (reference).

    Distinct real poles l1 > l2 (the stable quadratic roots): expm(A dt) =
    (e1 (A - l2 I) - e2 (A - l1 I)) / (l1 - l2), and Gamma from the same
    formula with (e - 1)/l = expm1(l dt)/l: no cancellation anywhere.
    """
    root = math.sqrt(d * d - 4 * m * c)
    l1, l2 = -2 * c / (d + root), -(d + root) / (2 * m)
    e1, e2 = math.exp(l1 * dt), math.exp(l2 * dt)
    k = 1 / (l1 - l2)
    Phi = k * np.array([[-l2 * e1 + l1 * e2, e1 - e2],
                        [-c / m * (e1 - e2), l1 * e1 - l2 * e2]])
    g1, g2 = math.expm1(l1 * dt), math.expm1(l2 * dt)
    Gamma = k / m * np.array([g1 / l1 - g2 / l2, g1 - g2])
    return Phi, Gamma


@pytest.mark.parametrize("d", [4.5, 45.0, 4.5e3, D_CRIT1 * 30],
                         ids=["delta-dt-81", "delta-dt-810", "delta-dt-8e4", "w-dt-19"])
def test_oscillator_zoh_strongly_damped_is_finite_and_exact(d):
    # cosh(w dt) overflows past w dt = 710 (d = 45: delta dt = 810) while
    # exp(-delta dt) underflows; the product is the slow pole's exp(l1 dt)
    Phi, Gamma = oscillator_zoh(M1, d, C1, DT1)
    Phi_ref, Gamma_ref = _sylvester_zoh(M1, d, C1, DT1)
    assert np.all(np.isfinite(Phi)) and np.all(np.isfinite(Gamma))
    if d > 1:  # pole form (w dt >= 20): each entry is e1 times a factor
        # plus a negligible e2 term (no cancellation), e1 an exp of an
        # argument <= 1 in size: a few eps, rtol 1e-13
        np.testing.assert_allclose(Phi, Phi_ref, rtol=1e-13, atol=1e-300)
    else:  # cosh form: C - delta S cancels to ~e^(-w dt); bound in norm
        atol = 10 * np.finfo(float).eps * np.abs(Phi_ref).max()
        np.testing.assert_allclose(Phi, Phi_ref, rtol=0, atol=atol)
    # Gamma[0] = (1 - Phi[0, 0]) / c cancels: its relative error is about
    # eps / (1 - Phi[0, 0]) (1 - Phi00 = 2.4e-6 at d = 45: ~1e-10); x10 margin
    rtol0 = 10 * np.finfo(float).eps / (1 - Phi_ref[0, 0])
    np.testing.assert_allclose(Gamma[0], Gamma_ref[0], rtol=rtol0)
    np.testing.assert_allclose(Gamma[1], Gamma_ref[1], rtol=1e-13, atol=1e-300)


def test_zoh_matrices_double_integrator():
    # analytic small case (python-control discrete_test.py::test_sample_ss):
    # Ad = I + hA, Bd = hB + h^2/2 AB for A nilpotent
    h = 0.1
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Phi, Gamma = zoh_matrices(A, B, h)
    # exact in exact arithmetic; float64 rounding only
    np.testing.assert_allclose(Phi, np.eye(2) + h * A, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(Gamma, h * B + h**2 / 2 * A @ B, rtol=1e-14, atol=1e-15)


# ---------------------------------------------------------------------------
# sampled_plant vs solve_ivp of eq. (1) with a ZOH staircase
# ---------------------------------------------------------------------------
N_STEPS = 200  # ~2 periods of the Table 1 oscillator: short but several cycles
T_GRID = np.arange(N_STEPS + 1) * DT1
X0 = np.array([0.02, 0.0])  # Table 1 initial state


@pytest.fixture(scope="module")
def ivp_reference():
    u = _staircase_input(T_GRID)
    return u, _ivp_staircase(T_GRID, u, X0, lambda k: (M1, D1, C1))


def test_sampled_plant_signal_names():
    sys = sampled_plant(spring_mass_damper(m=M1, d=D1, c=C1), DT1)
    assert sys.dt == DT1
    assert sys.state_labels == ["x", "v"]
    assert sys.input_labels == ["u"]
    assert sys.output_labels == ["x", "v", "m", "d", "c"]
    assert sys.name == "plant"


def test_sampled_plant_exact_path_matches_solve_ivp(ivp_reference):
    u, X_ref = ivp_reference
    sys = sampled_plant(spring_mass_damper(m=M1, d=D1, c=C1), DT1)
    resp = ct.input_output_response(sys, T_GRID, u, X0)
    # exact ZOH map vs DOP853 at rtol 1e-11 over 200 intervals: ~1e-8 leaves
    # room for the integrator's accumulated error (measured ~1e-14)
    assert np.all(_rel_max_err(resp.states, X_ref) < 1e-8)
    # output x at sample k is the state at t_k (no feedthrough, no delay)
    np.testing.assert_allclose(resp.outputs[0], X_ref[0], rtol=0,
                               atol=1e-8 * np.max(np.abs(X_ref[0])))  # as above
    # parameters are passed through, not computed
    P_ref = np.tile([[M1], [D1], [C1]], N_STEPS + 1)
    np.testing.assert_allclose(resp.outputs[2:], P_ref, rtol=1e-15)


def _rk4_bound(m, d, c, dt, substeps, n_intervals):
    """Relative bound on the RK4 global error for the linear oscillator.

    For x' = A x + B u with u held, RK4 reproduces the interval's constant
    equilibrium exactly (it is affine-equivariant) and applies
    R(hA) = I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24 to the deviation from it
    instead of exp(hA); per sub-step |R(z) - e^z| = |z|^5/120 + O(|z|^6) with
    z = h lambda, |lambda| = omega_0. Accumulated over all sub-steps and
    doubled for the higher-order terms and the state's mixed x/v scales:
    error <= 2 n_sub (omega_0 h)^5 / 120 relative to the state amplitude,
    i.e. O(h^4) for a fixed horizon.
    """
    h = dt / substeps
    lam = math.sqrt(c / m)
    return 2.0 * n_intervals * substeps * (lam * h) ** 5 / 120.0


@pytest.mark.parametrize("substeps", [1, 2, 4], ids=["rk4x1", "rk4x2", "rk4x4"])
def test_sampled_plant_rk4_path_within_error_bound(ivp_reference, substeps):
    u, X_ref = ivp_reference
    sys = sampled_plant(spring_mass_damper(m=M1, d=D1, c=C1), DT1, substeps=substeps)
    resp = ct.input_output_response(sys, T_GRID, u, X0)
    tol = _rk4_bound(M1, D1, C1, DT1, substeps, N_STEPS)
    err = _rel_max_err(resp.states, X_ref)
    # tolerance = the O(h^4) bound of _rk4_bound (reference error ~1e-14 is negligible)
    assert np.all(err < tol), (err, tol)
    # and the bound is not vacuous: the RK4 error is really of that order
    assert np.all(err > tol / 20), (err, tol)


def test_sampled_plant_rk4_error_falls_16x_per_halving(ivp_reference):
    u, X_ref = ivp_reference
    errs = []
    for substeps in (1, 2, 4):
        plant = spring_mass_damper(m=M1, d=D1, c=C1)
        sys = sampled_plant(plant, DT1, substeps=substeps)
        resp = ct.input_output_response(sys, T_GRID, u, X0)
        errs.append(_rel_max_err(resp.states, X_ref))
    errs = np.array(errs)
    ratios = errs[:-1] / errs[1:]
    # global error O(h^4): halving h divides it by 2^4 = 16; 10 % covers the
    # O(h^5) remainder (omega_0 h <= 0.06 here); measured 15.8-15.9
    np.testing.assert_allclose(ratios, 16.0, rtol=0.1)


def test_sampled_plant_generic_nlsys_uses_rk4(ivp_reference):
    # a plant without a `model` attribute: RK4 on its own updfcn, 20 sub-steps
    u, X_ref = ivp_reference

    def updfcn(t, x, u, params):
        return [x[1], (u[0] - params["d"] * x[1] - params["c"] * x[0]) / params["m"]]

    plant = ct.nlsys(updfcn, lambda t, x, u, params: x[0], dt=0, name="generic",
                     inputs=["u"], outputs=["x"], states=["x", "v"],
                     params={"m": M1, "d": D1, "c": C1})
    sys = sampled_plant(plant, DT1)
    assert sys.dt == DT1 and sys.name == "generic"
    resp = ct.input_output_response(sys, T_GRID, u, X0)
    # RK4 bound for 20 sub-steps (~1e-11) plus headroom for the reference error
    tol = max(_rk4_bound(M1, D1, C1, DT1, 20, N_STEPS), 1e-10)
    assert np.all(_rel_max_err(resp.states, X_ref) < tol)


# ---------------------------------------------------------------------------
# Time-varying parameters (StepSchedule) frozen at interval midpoints
# ---------------------------------------------------------------------------
def test_step_schedule_applied_at_interval_midpoints():
    # m steps exactly on a grid point, d and c between grid points
    schedule = StepSchedule(
        {"m": M1, "d": D1, "c": C1},
        ((60 * DT1, "m", 120e-9), (120.3 * DT1, "d", 4e-5), (150.7 * DT1, "c", 25.0)),
    )
    # a step at t_s acts from the sample nearest to t_s: m from k = 60,
    # d from k = 120 (120.3 rounds down), c from k = 151 (150.7 rounds up)
    def params_of_k(k):
        return (120e-9 if k >= 60 else M1, 4e-5 if k >= 120 else D1,
                25.0 if k >= 151 else C1)

    u = _staircase_input(T_GRID)
    X_ref = _ivp_staircase(T_GRID, u, X0, params_of_k)
    sys = sampled_plant(spring_mass_damper(schedule, m=M1, d=D1, c=C1), DT1)
    resp = ct.input_output_response(sys, T_GRID, u, X0)
    # same reasoning as the constant-parameter case: integrator error ~1e-14
    assert np.all(_rel_max_err(resp.states, X_ref) < 1e-8)
    # output parameters at sample k are those in force on [t_k, t_{k+1})
    P_ref = np.array([params_of_k(k) for k in range(N_STEPS + 1)]).T
    # values passed through
    np.testing.assert_allclose(resp.outputs[2:], P_ref, rtol=1e-15)


def test_table1_schedule_steps_at_exact_samples():
    # fractions of t_sim: t_s = 0.25 t_sim need not equal 250 * dt in float;
    # the midpoint rule must still switch exactly at samples 250, 500, 750
    sc = LinearScenario()
    sys = sampled_plant(spring_mass_damper(sc.schedule, m=sc.m, d=sc.d, c=sc.c), sc.dt)
    t = sc.timepts
    resp = ct.input_output_response(sys, t, np.zeros_like(t), [0.0, 0.0])
    k = np.arange(t.size)
    expected = np.array([np.where(k >= 250, 120e-9, 100e-9),
                         np.where(k >= 500, 4.0e-5, 3.0e-5),
                         np.where(k >= 750, 25.0, 30.0)])
    # values passed through
    np.testing.assert_allclose(resp.outputs[2:], expected, rtol=1e-15)


def test_sampled_plant_has_no_hidden_state():
    schedule = StepSchedule({"m": M1, "d": D1, "c": C1}, ((50 * DT1, "c", 25.0),))
    sys = sampled_plant(spring_mass_damper(schedule, m=M1, d=D1, c=C1), DT1)
    t = T_GRID[:101]
    u = _staircase_input(t)
    first = ct.input_output_response(sys, t, u, X0)
    ct.input_output_response(sys, t, -3 * u, [0.01, 5.0])  # a different run in between
    second = ct.input_output_response(sys, t, u, X0)
    # same inputs, same system object: bit-identical results (deterministic map)
    np.testing.assert_array_equal(first.states, second.states)
    np.testing.assert_array_equal(first.outputs, second.outputs)


# ---------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [0.0, -3.6e-6, math.nan, math.inf],
                         ids=["zero", "negative", "nan", "inf"])
def test_sampled_plant_rejects_nonpositive_dt(dt):
    with pytest.raises(ValueError, match=r"dt must be positive and finite; got dt="):
        sampled_plant(spring_mass_damper(), dt)


@pytest.mark.parametrize("substeps, message", [
    (0, r"substeps must be an integer >= 1; got substeps=0"),
    (1e9, r"substeps must be an integer in \[1, 1000\]; got substeps=1000000000.0"),
], ids=["zero", "1e9"])
def test_sampled_plant_rejects_substeps_outside_1_1000(substeps, message):
    with pytest.raises(ValueError, match=message):
        sampled_plant(spring_mass_damper(), DT1, substeps=substeps)


@pytest.mark.parametrize("plant_dt", [1e-6, True, None],
                         ids=["dt=1e-6", "dt=True", "dt=None"])
def test_sampled_plant_rejects_non_continuous_plant(plant_dt):
    plant = ct.nlsys(lambda t, x, u, params: x, lambda t, x, u, params: x[0],
                     dt=plant_dt, inputs=["u"], outputs=["x"], states=["x", "v"])
    message = r"plant must be continuous-time \(dt=0\); got dt="
    with pytest.raises(ValueError, match=message):
        sampled_plant(plant, DT1)


def test_rk4_is_written_once_duffing_kernel_equals_rk4_step():
    # the compiled plant kernel and the generic RK4 both run rk4_pair: the
    # same operations in the same order, so equal to the last bit
    from rtcontrol.models import duffing_force
    from rtcontrol.plants import duffing_rk4
    from rtcontrol.sampling import rk4_step

    D, eps, a2, a3, u, dt = 0.1, 0.01, 1.0, 1.5, 0.2, 0.042

    def rhs(t, z):
        return np.array([z[1], u - 2.0 * D * z[1] - z[0]
                         - duffing_force(z[0], a2, a3, eps)])

    x = np.array([0.7, -0.3])
    for substeps in (1, 20):
        np.testing.assert_array_equal(
            duffing_rk4(x, u, D, eps, a2, a3, dt, substeps),
            rk4_step(rhs, 0.0, x, dt, substeps))
