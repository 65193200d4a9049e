"""Several degrees of freedom (issue 20, Section 5.2.1): the models and the
paper's way of estimating them offline (`rtcontrol.mimo`,
`rtcontrol.estimators.mimo_arx`).

References are independent of the code under test: the two-mass system's
undamped modes from det(K - w**2 M) = 0 in closed form, and the records
from `scipy.signal.cont2discrete` (the estimator inverts with `logm`).
"""

import math

import numpy as np
import pytest
import scipy.signal

from rtcontrol.estimators.mimo_arx import estimate_twomass
from rtcontrol.mimo import (TWOMASS_PARAMETERS, chain_matrices, mechanical_state_space,
                            twomass_matrices, twomass_parameters)

#: around Table 1: 100 and 120 ng, 30 N/m to the walls, a 4 N/m coupling:
#: modes at 16.29e3 and 18.92e3 rad/s (16 % apart), Q 63 and 65
TRUE = {"m1": 100e-9, "m2": 120e-9, "c1": 30.0, "c12": 4.0, "c2": 30.0,
        "d1": 3e-5, "d2": 3e-5}
DT = 3.6e-6


def test_two_mass_matrices_and_their_undamped_modes():
    M, D, K = twomass_matrices(**TRUE)
    np.testing.assert_array_equal(K, [[34.0, -4.0], [-4.0, 34.0]])
    assert twomass_parameters(M, D, K) == pytest.approx(TRUE, rel=1e-15)
    Mc, Dc, Kc = chain_matrices((100e-9, 120e-9), (30.0, 4.0, 30.0), (3e-5, 3e-5))
    np.testing.assert_array_equal(Kc, K)
    # det(K - w2 M) = 0: m1 m2 w2**2 - (m1 k22 + m2 k11) w2 + det K = 0
    m1, m2, k11, k22, k12 = 100e-9, 120e-9, 34.0, 34.0, -4.0
    b, c = -(m1 * k22 + m2 * k11), k11 * k22 - k12 * k12
    w2 = np.sort(np.roots([m1 * m2, b, c]).real)
    A, _, _ = mechanical_state_space(M, np.zeros((2, 2)), K)
    ev = np.sort(np.abs(np.linalg.eigvals(A)))[::2]
    np.testing.assert_allclose(ev, np.sqrt(w2), rtol=1e-12)


def test_chain_refuses_mismatched_lists_and_bad_values():
    with pytest.raises(ValueError, match="a chain of 2 masses needs 3 springs and 2 "
                                         "dampers; got 2 springs, 2 dampers"):
        chain_matrices((1.0, 1.0), (1.0, 1.0), (0.0, 0.0))
    with pytest.raises(ValueError, match=r"^masses must be > 0"):
        chain_matrices((1.0, -1.0), (1.0, 1.0, 1.0), (0.0, 0.0))
    with pytest.raises(ValueError, match=r"^c12 must be positive"):
        twomass_matrices(**{**TRUE, "c12": 0.0})


def _record(n, seed=5):
    """Exact ZOH record of the two-mass system under two independent
    multisines (five tones each between 0.5 and 2 omega_0, random phases),
    from scipy's cont2discrete."""
    A, B, C = mechanical_state_space(*twomass_matrices(**TRUE))
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, C, np.zeros((2, 2))), DT, "zoh")
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    w0 = 17e3
    u = np.zeros((n, 2))
    for j in range(2):
        for f in rng.uniform(0.5, 2.0, 5):
            u[:, j] += 2e-3 * np.sin(f * w0 * t + rng.uniform(0, 2 * math.pi))
    x = np.zeros(4)
    y = np.empty((n, 2))
    for k in range(n):
        y[k] = C @ x
        x = Ad @ x + Bd @ u[k]
    return t, u, y


def test_offline_exact_record_gives_all_seven_parameters_from_sample_2L():
    # issue 20: exact ZOH data, untuned system, two independent multisines:
    # every parameter within 1e-6 from sample 2 L on. The column-scaled
    # regression of a window has cond ~3e2, logm and the final fit add
    # little: rounding leaves ~1e-10 (measured 2e-10 from the first window)
    L = 300
    t, u, y = _record(4 * L)
    est = estimate_twomass(t, u, y, L=L, every=25)
    assert np.all(np.isnan(est["m1_hat"][:L - 1]))
    for p in TWOMASS_PARAMETERS:
        err = np.abs(est[f"{p}_hat"][2 * L:] / TRUE[p] - 1)
        assert np.max(err) < 1e-6, (p, np.max(err))


@pytest.mark.parametrize("kw, message", [
    ({"L": 10}, r"^L must be an integer >= 20; got L=10$"),
    ({"L": 20, "every": 0}, r"^every must be an integer >= 1; got every=0$"),
], ids=["L", "every"])
def test_offline_settings_are_checked(kw, message):
    t, u, y = _record(100)
    with pytest.raises(ValueError, match=message):
        estimate_twomass(t, u, y, **kw)


def test_offline_refuses_bad_records():
    t, u, y = _record(100)
    with pytest.raises(ValueError, match=r"two columns"):
        estimate_twomass(t, u[:, 0], y)
    with pytest.raises(ValueError, match=r"equal lengths; got len\(t\)=100, len\(u\)=99"):
        estimate_twomass(t, u[:-1], y, L=20)
    y = y.copy()
    y[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"^y2 must be finite"):
        estimate_twomass(t, u, y, L=20)


def test_cli_estimate_twomass_reads_and_writes_the_contract(tmp_path):
    from rtcontrol.cli import main

    L = 200
    t, u, y = _record(3 * L)
    data = tmp_path / "in.csv"
    with open(data, "w") as f:
        f.write("t,u1,u2,y1,y2\n")
        for k in range(t.size):
            f.write(",".join(repr(float(v)) for v in (t[k], *u[k], *y[k])) + "\n")
    out = tmp_path / "out.csv"
    assert main(["estimate", "twomass", "--data", str(data), "--out", str(out),
                 "--set", f"L={L}", "--set", "every=50"]) == 0
    table = np.genfromtxt(out, delimiter=",", names=True)
    assert list(table.dtype.names) == ["t"] + [f"{p}_hat" for p in TWOMASS_PARAMETERS]
    np.testing.assert_allclose(table["t"], t, rtol=1e-15)
    for p in TWOMASS_PARAMETERS:
        np.testing.assert_allclose(table[f"{p}_hat"][2 * L:], TRUE[p], rtol=1e-6)
    # bad input: exit 2 with the setting named, a missing column named
    assert main(["estimate", "twomass", "--data", str(data), "--out", str(out),
                 "--set", "L=5"]) == 2
    (tmp_path / "bad.csv").write_text("t,u1,y1,y2\n0,0,0,0\n")
    assert main(["estimate", "twomass", "--data", str(tmp_path / "bad.csv"),
                 "--out", str(out)]) == 2


# -- output error: what measures better under noise (issue 20, item 3) --------

NOMINAL = {k: v * (1.03 if i % 2 else 0.97) for i, (k, v) in enumerate(TRUE.items())}


def test_output_error_fits_an_exact_record_from_a_start_3_percent_off():
    from rtcontrol.estimators.mimo_oe import estimate_twomass_oe

    L = 300
    t, u, y = _record(4 * L)
    est = estimate_twomass_oe(t, u, y, nominal=NOMINAL, L=L, every=L)
    for p in TWOMASS_PARAMETERS:  # measured <= 1e-13 (Gauss-Newton to rounding)
        np.testing.assert_allclose(est[f"{p}_hat"][2 * L:], TRUE[p], rtol=1e-9)


def _crlb(y, u, sigma):
    """Cramer-Rao bound (relative, per parameter) of one window of the
    output-error model at the truth: sigma**2 (J^T J)^-1 with J the
    sensitivity of the projected residual to the log-parameters by central
    differences (the initial state eliminated, as the estimator does)."""
    from rtcontrol.estimators.mimo_oe import oe_window_residual

    lt = np.log([TRUE[p] for p in TWOMASS_PARAMETERS])
    J = np.empty((y.size, lt.size))
    for j in range(lt.size):
        h = np.zeros(lt.size)
        h[j] = 1e-6
        J[:, j] = (oe_window_residual(lt + h, y, u, DT)
                   - oe_window_residual(lt - h, y, u, DT)) / 2e-6
    return sigma * np.sqrt(np.diag(np.linalg.inv(J.T @ J)))


def test_output_error_beats_the_arx_under_sensor_noise():
    # 60 dB of the record's amplitude, seed 1: the ARX's equation error makes
    # the noise a regressor error (measured: d 9x off, c12 130 %); the output
    # error stays within 4 of its window's Cramer-Rao standard deviations
    # (the bound of d from 300 samples is 0.5-0.9 %, d2 4 % in the first
    # window: 4 sigma fails with probability 6e-5 per parameter)
    from rtcontrol.estimators.mimo_oe import estimate_twomass_oe

    L = 300
    t, u, y = _record(3 * L)
    sigma = 1e-3 * np.max(np.abs(y))
    yn = y + sigma * np.random.default_rng(1).standard_normal(y.shape)
    oe = estimate_twomass_oe(t, u, yn, nominal=NOMINAL, L=L, every=L)
    arx = estimate_twomass(t, u, yn, L=L, every=L)
    for k in (2 * L - 1, 3 * L - 1):  # the windows fitted from sample 2 L on
        bound = _crlb(y[k - L + 1:k + 1], u[k - L + 1:k + 1], sigma)
        err = np.array([oe[f"{p}_hat"][k] / TRUE[p] - 1 for p in TWOMASS_PARAMETERS])
        assert np.all(np.abs(err) <= 4 * bound), (k, err / bound)
    d_err = {name: np.max(np.abs(e["d1_hat"][2 * L:] / TRUE["d1"] - 1)) for name, e in
             (("oe", oe), ("arx", arx))}
    assert d_err["arx"] > 10 * d_err["oe"]


# -- what the estimators refuse (review of session 8) ---------------------------

@pytest.mark.parametrize("forces", ["constant", "equal"])
def test_forces_that_do_not_excite_both_masses_are_refused(forces, tmp_path):
    from rtcontrol.cli import main

    t, u, y = _record(400)
    u = np.full_like(u, 1e-3) if forces == "constant" else np.column_stack([u[:, 0]] * 2)
    A, B, C = mechanical_state_space(*twomass_matrices(**TRUE))
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, C, np.zeros((2, 2))), DT, "zoh")
    x = np.zeros(4)
    for k in range(t.size):
        y[k] = C @ x
        x = Ad @ x + Bd @ u[k]
    with pytest.raises(ValueError, match=r"no window of L = 100 samples identifies the "
                                         r"two masses"):
        estimate_twomass(t, u, y, L=100)
    data, out = tmp_path / "in.csv", tmp_path / "out.csv"
    with open(data, "w") as f:
        f.write("t,u1,u2,y1,y2\n")
        for k in range(t.size):
            f.write(",".join(repr(float(v)) for v in (t[k], *u[k], *y[k])) + "\n")
    assert main(["estimate", "twomass", "--data", str(data), "--out", str(out),
                 "--set", "L=100"]) == 2
    assert not out.exists()


def test_a_short_record_or_one_with_a_gap_is_refused():
    t, u, y = _record(400)
    with pytest.raises(ValueError, match=r"^t must be a uniform grid"):
        estimate_twomass(np.delete(t, 200), np.delete(u, 200, 0), np.delete(y, 200, 0),
                         L=100)
    with pytest.raises(ValueError, match=r"^data must have at least L = 300 samples; "
                                         r"got 100$"):
        estimate_twomass(t[:100], u[:100], y[:100])


def test_output_error_refusals_name_the_setting():
    from rtcontrol.estimators.mimo_oe import estimate_twomass_oe

    t, u, y = _record(100)
    y = y.copy()
    y[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"^y2 must be finite"):
        estimate_twomass_oe(t, u, y, nominal=NOMINAL, L=50)
    with pytest.raises(ValueError, match=r"^nominal m1 must be positive"):
        estimate_twomass_oe(t, u, np.nan_to_num(y), nominal={**NOMINAL, "m1": -1.0}, L=50)


def test_overdamped_modes_and_bad_mode_indices_are_refused():
    from rtcontrol.blocks.modal import modal_excitation
    from rtcontrol.mimo import modal_analysis
    from rtcontrol.scenarios import TwoMassScenario

    M, D, K = twomass_matrices(**{**TRUE, "d1": 1.0})
    with pytest.raises(ValueError, match=r"every mode must oscillate"):
        modal_analysis(M, D, K)
    with pytest.raises(ValueError, match=r"every mode must oscillate .*the plant at t=0"):
        TwoMassScenario(d1=1.0)
    with pytest.raises(ValueError, match=r"^dt must resolve every mode .* got dt=0.0004"):
        TwoMassScenario(dt=4e-4, t_sim=0.2)
    with pytest.raises(ValueError, match=r"^m1_step must be \(FRACTION"):
        TwoMassScenario(m1_step=("a", 1e-7))
    M, D, K = twomass_matrices(**TRUE)
    _, _, phi = modal_analysis(M, D, K)
    with pytest.raises(ValueError, match=r"^mode must be an integer >= 0; got mode=-1"):
        modal_excitation(np.zeros(2), np.zeros(2), M, D, K, phi, -1, 0.02)


def test_sampled_two_mass_plant_is_the_exact_zoh_through_parameter_steps():
    # issue 20, item 1: the continuous plant through the sampled-data
    # wrapper, m1 +10 % at a third and c12 -20 % at two thirds of the run,
    # against scipy's ZOH of each segment (the same exponential by another
    # code path: equal to rounding, 1e-12 of the amplitude)
    import control as ct

    from rtcontrol.blocks.plants import twomass_plant
    from rtcontrol.sampling import sampled_plant

    n = 600
    t1, t2 = 200 * DT, 400 * DT

    def schedule(t):
        return {"m1": TRUE["m1"] * (1.1 if t >= t1 else 1.0),
                "c12": TRUE["c12"] * (0.8 if t >= t2 else 1.0)}

    plant = sampled_plant(twomass_plant(schedule, **TRUE), DT)
    assert plant.input_labels == ["u1", "u2"]
    assert plant.output_labels[:4] == ["x1", "x2", "v1", "v2"]
    t, u, _ = _record(n)
    resp = ct.input_output_response(plant, t, u.T, initial_state=[1e-3, 0, 0, 0])
    x = np.array([1e-3, 0.0, 0.0, 0.0])
    ref = np.empty((n, 2))
    for k in range(n):
        p = {**TRUE, **schedule(t[k] + 0.5 * DT)}
        A, B, C = mechanical_state_space(*twomass_matrices(**p))
        Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, C, np.zeros((2, 2))), DT, "zoh")
        ref[k] = x[:2]
        x = Ad @ x + Bd @ u[k]
    y = resp.outputs[:2].T
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    m1 = resp.outputs[plant.output_labels.index("m1")]
    assert m1[199] == TRUE["m1"] and m1[200] == pytest.approx(1.1 * TRUE["m1"])


def test_modal_analysis_of_proportional_damping_is_the_closed_form():
    # D = a M + b K (Rayleigh): the undamped shapes diagonalise D too, and
    # zeta_i = a / (2 w_i) + b w_i / 2 with w_i the undamped frequency; the
    # damped pair's modulus is w_i itself
    from rtcontrol.mimo import modal_analysis

    M, _, K = twomass_matrices(**TRUE)
    a, b = 200.0, 1e-7
    D = a * M + b * K
    omega, zeta, phi = modal_analysis(M, D, K)
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)
    np.testing.assert_allclose(omega, np.sqrt(w2), rtol=1e-12)
    np.testing.assert_allclose(zeta, a / (2 * omega) + b * omega / 2, rtol=1e-9)
    np.testing.assert_allclose(phi.T @ M @ phi, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(phi.T @ D @ phi, np.diag(2 * zeta * omega), rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(phi.T @ D @ phi)))
    # the default system: the 10-25 % apart, Q of each mode 50-100
    omega, zeta, _ = modal_analysis(*twomass_matrices(**TRUE))
    assert 0.10 <= omega[1] / omega[0] - 1 <= 0.25
    assert np.all((1 / (2 * zeta) >= 50) & (1 / (2 * zeta) <= 100))


def _drive_mode(M, D, K, mode, n=5000, N_exc=50, x_set=0.02):
    """Open-loop run of the exact ZOH plant from mode `mode`'s shape at
    x_set, driven by `modal_excitation` redesigned every N_exc samples from
    the true state; returns (driven mode's amplitude, the other's) over the
    last half, relative to x_set."""
    from rtcontrol.controllers import harmonic_sample
    from rtcontrol.blocks.modal import modal_excitation
    from rtcontrol.mimo import modal_analysis
    from rtcontrol.sampling import zoh_matrices

    A, B, _ = mechanical_state_space(M, D, K)
    Phi, Gam = zoh_matrices(A, B, DT)
    omega, _, phi = modal_analysis(M, D, K)
    x = np.zeros(4)
    x[:2] = x_set * phi[:, mode] / np.max(np.abs(phi[:, mode]))
    amps = np.empty((n, 2))
    for k in range(n):
        if k % N_exc == 0:
            F, Om = modal_excitation(x[:2], x[2:], M, D, K, phi, mode, x_set)
            t_a = k * DT
        u = np.array([harmonic_sample((F[j],), (1,), Om, k * DT - t_a, DT)
                      for j in range(2)])
        x = Phi @ x + Gam @ u
        eta, eta_v = phi.T @ M @ x[:2], phi.T @ M @ x[2:]
        amps[k] = np.hypot(eta, eta_v / omega) * np.max(np.abs(phi), axis=0) / x_set
    return amps[n // 2:, mode], amps[n // 2:, 1 - mode]


@pytest.mark.parametrize("mode", [0, 1])
def test_modal_excitation_holds_its_mode_and_leaves_the_other(mode):
    # proportional damping (D = 300 M): the modes decouple exactly, so the
    # other mode stays at rounding; the default damping (d1 = d2, m1 != m2)
    # couples them through phi_j^T D phi_i: measured 0.38-0.43 % of x_set
    M, _, K = twomass_matrices(**TRUE)
    own, other = _drive_mode(M, 300.0 * M, K, mode)
    np.testing.assert_allclose(own, 1.0, atol=1e-4)
    assert np.max(other) < 1e-9
    own, other = _drive_mode(*twomass_matrices(**TRUE), mode)
    np.testing.assert_allclose(own, 1.0, atol=1e-4)
    assert np.max(other) < 0.01


def test_two_mass_scenario_schedule_and_settings():
    from rtcontrol.mimo import modal_analysis
    from rtcontrol.scenarios import TwoMassScenario

    s = TwoMassScenario()
    sched = s.schedule
    third = s.t_sim / 3
    assert sched(0.0) == {**TRUE}
    assert sched(third + s.dt)["m1"] == pytest.approx(1.1 * TRUE["m1"])
    assert sched(2 * third + s.dt)["c12"] == pytest.approx(0.8 * TRUE["c12"])
    assert s.tracked_modes == (0, 1)
    assert TwoMassScenario(modes="2").tracked_modes == (1,)
    # the ranges: modes 10-25 % apart, Q 50-100, before and after the steps
    for t in (0.0, third + s.dt, 2 * third + s.dt):
        omega, zeta, _ = modal_analysis(*twomass_matrices(**sched(t)))
        assert 0.10 <= omega[1] / omega[0] - 1 <= 0.25
        assert np.all((0.5 / zeta >= 50) & (0.5 / zeta <= 100))


@pytest.mark.parametrize("kw, message", [
    ({"modes": "3"}, r"^modes must be one of"),
    ({"c12": 0.0}, r"^c12 must be positive"),
    ({"m1_step": (0.5, -1.0)}, r"^m1_step must be \(FRACTION >= 0, VALUE > 0\)"),
    ({"L": 5}, r"^L must be an integer >= 20; got L=5$"),
    ({"dt": -1.0}, r"^dt must be positive"),
], ids=["modes", "c12", "step", "L", "dt"])
def test_two_mass_scenario_refuses_bad_settings(kw, message):
    from rtcontrol.scenarios import TwoMassScenario

    with pytest.raises(ValueError, match=message):
        TwoMassScenario(**kw)


def test_estimate_twomass_defaults_to_the_output_error_within_its_bound(tmp_path):
    """``rtcontrol estimate twomass`` on a 60 dB record (seed 1): the default
    output error (started from the first ARX window) has d1 and d2 within 4
    of their windows' Cramer-Rao standard deviations (4 sigma fails with
    probability 6e-5 per parameter); ``--estimator arx`` is the ARX alone,
    several times further off on d."""
    from rtcontrol.cli import main

    L = 300
    t, u, y = _record(3 * L)
    sigma = 1e-3 * np.max(np.abs(y))
    yn = y + sigma * np.random.default_rng(1).standard_normal(y.shape)
    data = tmp_path / "rec.csv"
    with open(data, "w") as f:
        f.write("t,u1,u2,y1,y2\n")
        for k in range(t.size):
            f.write(",".join(repr(float(v)) for v in (t[k], *u[k], *yn[k])) + "\n")
    out = {}
    for est in ("default", "arx"):
        path = tmp_path / f"{est}.csv"
        extra = [] if est == "default" else ["--estimator", "arx"]
        assert main(["estimate", "twomass", "--data", str(data), "--out", str(path),
                     *extra]) == 0
        out[est] = np.genfromtxt(path, delimiter=",", names=True)
    assert out["default"].dtype.names == ("t", *(f"{p}_hat" for p in TWOMASS_PARAMETERS))
    for k in (2 * L - 1, 3 * L - 1):
        bound = _crlb(y[k - L + 1:k + 1], u[k - L + 1:k + 1], sigma)
        for i, p in enumerate(TWOMASS_PARAMETERS):
            if p in ("d1", "d2"):
                err = out["default"][f"{p}_hat"][k] / TRUE[p] - 1
                assert abs(err) <= 4 * bound[i], (k, p, err / bound[i])
    d_oe = np.max(np.abs(out["default"]["d1_hat"][2 * L:] / TRUE["d1"] - 1))
    d_arx = np.max(np.abs(out["arx"]["d1_hat"][2 * L:] / TRUE["d1"] - 1))
    assert d_arx > 5 * d_oe
