"""Windowed output-error estimator (issue 6): kernel, block, offline path.

References are independent of rtcontrol: `scipy.signal.cont2discrete` +
`dlsim` for exact ZOH data, a brute-force least squares over the initial
state for the residual, and the paper's eq. (5) through scipy.
"""

import math

import numpy as np
import pytest
import reference
import scipy.signal

from rtcontrol.estimators.output_error import (
    estimate_output_error,
    oe_estimator,
    oe_residual,
    oe_step,
)

DT = 3.6e-6
TRUE = (100e-9, 3.0e-5, 30.0)
NOMINAL = (80e-9, 1.91e-5, 25.0)


def zoh_system(m, d, c):
    return reference.zoh_system(m, d, c, DT)


def zoh_data(m, d, c, n, x0=(2e-2, 0.0), offset=0.0):
    """Exact ZOH response to a two-tone held input (scipy only)."""
    t = np.arange(n) * DT
    w0 = math.sqrt(c / m)
    u = 1e-2 * np.sin(w0 * t) + 3e-3 * np.sin(0.6 * w0 * t + 1.0)
    _, y, _ = scipy.signal.dlsim(zoh_system(m, d, c), u, x0=list(x0))
    return t, u, y[:, 0] + offset


def test_residual_is_zero_at_the_truth_for_any_initial_state():
    _, u, y = zoh_data(*TRUE, 200, x0=(1e-2, -50.0))
    r = oe_residual(np.log(TRUE), y, u, DT)
    assert np.max(np.abs(r)) < 1e-12 * np.max(np.abs(y))


def test_residual_equals_brute_force_projection():
    # wrong parameters: residual = y - best response over (x0, v0), by lstsq
    _, u, y = zoh_data(*TRUE, 120)
    theta = (105e-9, 2.5e-5, 31.0)
    m, d, c = theta
    A = np.array([[0, 1], [-c / m, -d / m]])
    sysd = scipy.signal.cont2discrete((A, np.array([[0], [1 / m]]),
                                       np.array([[1.0, 0]]), np.zeros((1, 1))),
                                      DT, "zoh")
    sys = sysd[:4] + (DT,)
    forced = scipy.signal.dlsim(sys, u)[1][:, 0]
    free = np.column_stack([scipy.signal.dlsim(sys, 0 * u, x0=x0)[1][:, 0]
                            for x0 in ([1.0, 0.0], [0.0, 1.0])])
    coef = np.linalg.lstsq(free, y - forced, rcond=None)[0]
    expected = y - forced - free @ coef
    np.testing.assert_allclose(oe_residual(np.log(theta), y, u, DT), expected,
                               atol=1e-9 * np.max(np.abs(y)))


def test_offset_is_eliminated_when_switched_on():
    _, u, y = zoh_data(*TRUE, 200, offset=1e-3)
    assert np.max(np.abs(oe_residual(np.log(TRUE), y, u, DT))) > 1e-5
    r = oe_residual(np.log(TRUE), y, u, DT, offset=True)
    assert np.max(np.abs(r)) < 1e-12


def test_gauss_newton_converges_from_the_nominal_parameters():
    _, u, y = zoh_data(*TRUE, 200)
    lt = np.log(NOMINAL)
    for _ in range(30):
        lt, rms, cond = oe_step(lt, y, u, DT, mu=1e-14)
    np.testing.assert_allclose(np.exp(lt), TRUE, rtol=1e-9)
    assert math.isfinite(cond) and cond > 1


def test_damping_holds_what_the_window_does_not_identify():
    # steady state at resonance (one frequency): only omega_0 and d are seen
    m, d, c = TRUE
    t = np.arange(300) * DT
    w0 = math.sqrt(c / m)
    x = 0.02 * np.cos(w0 * t)
    u = d * w0 * 0.02 * np.cos(w0 * t + math.pi / 2)  # u = d v
    start = np.log([1.1 * m, d, 1.1 * c])  # right omega_0, m and c 10 % off
    lt, _, cond = oe_step(start, x, u, DT, mu=1e-3)
    assert cond > 1e3  # m and c are not separately identified
    np.testing.assert_allclose(np.exp(lt[[0, 2]]), [1.1 * m, 1.1 * c], rtol=1e-3)
    np.testing.assert_allclose(np.exp(lt[1]), d, rtol=1e-3)


def test_offline_path_is_exact_on_exact_data_and_matches_the_block():
    t, u, y = zoh_data(*TRUE, 500)
    est = estimate_output_error(t, u, y, nominal=NOMINAL, L=150)
    # the start is a re-acquisition: the first fit on n_min = L/5 samples
    assert np.all(np.isnan(est["m_hat"][:29])) and est["valid"][29] == 1
    for name, truth in zip(("m_hat", "d_hat", "c_hat"), TRUE):
        # 60 samples: cond ~1e4 of the scaled Jacobian x the 1e-6 forward
        # difference step's truncation (~1e-12) -> ~1e-8 (measured 2e-11)
        np.testing.assert_allclose(est[name][60:], truth, rtol=1e-8)
    assert np.all(est["valid"][29:] == 1)
    block = oe_estimator(DT, NOMINAL, L=150)
    x = np.zeros(block.nstates)
    outs = []
    for k in range(t.size):
        x = block.updfcn(t[k], x, np.array([y[k], u[k]]), {})
        outs.append(block.outfcn(t[k], x, np.array([0.0, 0.0]), {}))
    outs = np.array(outs)
    # block output after sample k equals the offline row k (same kernel)
    np.testing.assert_allclose(outs[29:, :3], np.column_stack(
        [est[n][29:] for n in ("m_hat", "d_hat", "c_hat")]), rtol=1e-12)
    assert np.all(outs[:29, :3] == 0)  # no estimate yet: zeros, never NaN


def test_a_step_is_held_back_then_reacquired_exactly():
    # m steps 100 -> 120 ng at sample 450, the state continuous, same input
    n, k_step, new = 900, 450, (120e-9, 3.0e-5, 30.0)
    t, u, y = zoh_data(*TRUE, n)
    _, x, _ = scipy.signal.dlsim(zoh_system(*TRUE), u, x0=[2e-2, 0.0])
    _, y2, _ = scipy.signal.dlsim(zoh_system(*new), u[k_step:],
                                  x0=scipy.signal.dlsim(zoh_system(*TRUE),
                                                        u[:k_step + 1],
                                                        x0=[2e-2, 0.0])[2][-1])
    y = np.concatenate([y[:k_step], y2[:, 0]])
    est = estimate_output_error(t, u, y, nominal=NOMINAL, L=150)
    valid = est["valid"] == 1
    assert np.all(valid[400:k_step])
    first_bad = k_step + int(np.argmax(~valid[k_step:]))
    assert first_bad <= k_step + 3  # the straddling window is not trusted
    back = first_bad + int(np.argmax(valid[first_bad:]))
    # re-acquired on the post-step samples alone, from n_min = 30 samples
    # after the failure (measured 31), not after the step has left the window
    assert 30 <= back - k_step <= 40
    for name, truth in zip(("m_hat", "d_hat", "c_hat"), new):
        # windows of 40-150 samples: cond up to ~1e4 x the forward-difference
        # truncation ~1e-12 -> 1e-8 (measured 1.6e-9); from L samples on as
        # tight as a full window
        np.testing.assert_allclose(est[name][back + 10:], truth, rtol=1e-8)
        np.testing.assert_allclose(est[name][k_step + 160:], truth, rtol=1e-9)
    assert np.all(valid[back:])


@pytest.mark.parametrize(
    "kw, message",
    [({"L": 5}, r"L must be an integer >= 10; got L=5"),
     ({"mu": 0}, r"mu must be positive"),
     ({"kappa": -1}, r"kappa must be positive"),
     ({"ratio": 1.0}, r"ratio must be > 1; got ratio=1.0"),
     ({"nominal": (0.0, 1.0, 1.0)}, r"m_nom must be positive")],
    ids=["L", "mu", "kappa", "ratio", "nominal"])
def test_bad_settings_raise_value_error_naming_them(kw, message):
    args = {"nominal": NOMINAL, **kw}
    with pytest.raises(ValueError, match=message):
        oe_estimator(DT, args.pop("nominal"), **args)


def test_offline_rejects_short_or_nan_data():
    t, u, y = zoh_data(*TRUE, 100)
    with pytest.raises(ValueError, match=r"at least L = 150 samples; got 100"):
        estimate_output_error(t, u, y, nominal=NOMINAL)
    y[5] = np.nan
    with pytest.raises(ValueError, match=r"y must be finite"):
        estimate_output_error(t, u, y, nominal=NOMINAL, L=50)


# -- the two forms of each window kernel (loops for numba, NumPy interpreted) --
# They do the same math in a different order, so they agree to rounding
# amplified by the problem's conditioning: the AR(2) recursions have poles
# at |z| ~ 1 (error growth ~ n eps per step: 300 samples -> ~1e-13 of the
# response), the residual projects on two columns of condition ~10-100 by
# normal equations (cond**2 eps ~ 1e-12 of y), the damped step solves the
# scaled Jacobian of condition <= ~1e4 (cond eps ~ 1e-12, x 100 margin).

from rtcontrol.estimators import _oe_fit  # noqa: E402


def _window(n=300, offset=0.0):
    _, u, y = zoh_data(*TRUE, n, x0=(1e-2, -30.0), offset=offset)
    noise = np.random.default_rng(3).standard_normal(n) * 1e-5
    return np.ascontiguousarray(y + noise), np.ascontiguousarray(u)


@pytest.mark.parametrize("offset", [False, True])
@pytest.mark.parametrize("n0, n", [(0, 300), (270, 30), (150, 150)])
def test_window_kernels_agree_in_both_forms(offset, n0, n):
    y, u = _window()
    lt = np.log((105e-9, 2.5e-5, 31.0))
    out = {}
    for form in ("loops", "numpy"):
        resp = getattr(_oe_fit, f"responses_{form}")
        res = getattr(_oe_fit, f"residual_{form}")
        z, X, r = np.empty(300), np.zeros((300, 3)), np.empty(300)
        resp(*lt, u, n0, n, DT, offset, z, X)
        zz, XX = z[:n].copy(), X[:n].copy()
        ss = res(*lt, y, u, n0, n, DT, offset, z, X, r)
        out[form] = zz, XX, r[:n].copy(), ss
    (z1, X1, r1, s1), (z2, X2, r2, s2) = out["loops"], out["numpy"]
    np.testing.assert_allclose(z1, z2, rtol=0, atol=1e-12 * np.max(np.abs(z2)))
    np.testing.assert_allclose(X1, X2, rtol=0, atol=1e-12 * np.max(np.abs(X2)))
    np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-10 * np.max(np.abs(y)))
    assert s1 == pytest.approx(s2, rel=1e-8)
    # and both are the residual of the brute-force projection
    np.testing.assert_allclose(r2, oe_residual(lt, y[n0:n0 + n], u[n0:n0 + n], DT,
                                               offset), atol=1e-10 * np.max(np.abs(y)))


@pytest.mark.parametrize("mu", [1e-14, 1e-3, 10.0])
def test_damped_step_agrees_in_both_forms(mu):
    rng = np.random.default_rng(5)
    n = 200
    # columns of very different information (singular values 1 ... 1e-4)
    Q, _ = np.linalg.qr(rng.standard_normal((n, 3)))
    V, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    J = Q @ np.diag([1.0, 1e-2, 1e-4]) @ V.T
    J = np.ascontiguousarray(J / np.linalg.norm(J, axis=0))  # as gauss_newton
    b = rng.standard_normal(n)
    dz1, s1, V1 = _oe_fit.damped_step_loops(J.copy(), b.copy(), n, mu)
    dz2, s2, V2 = _oe_fit.damped_step_numpy(J.copy(), b.copy(), n, mu)
    np.testing.assert_allclose(np.sort(s1), np.sort(s2), rtol=1e-12)
    # the step of the smallest direction is amplified by 1/s = 1e4
    np.testing.assert_allclose(dz1, dz2, rtol=0, atol=1e-12 * 1e4 * np.max(np.abs(dz2)))


def test_small_least_squares_agrees_in_both_forms_and_flags_rank_loss():
    rng = np.random.default_rng(7)
    A = np.ascontiguousarray(rng.standard_normal((120, 4)) * [1.0, 1e3, 1e-4, 1.0])
    b = A @ [1.0, -2e-3, 5e3, 0.5] + 1e-3 * rng.standard_normal(120)
    x1, ok1 = _oe_fit.lstsq_loops(A, b, 120, 4)
    x2, ok2 = _oe_fit.lstsq_numpy(A, b, 120, 4)
    assert ok1 and ok2
    np.testing.assert_allclose(x1, x2, rtol=1e-10)
    np.testing.assert_allclose(x2, np.linalg.lstsq(A, b, rcond=None)[0], rtol=1e-10)
    A[:, 3] = A[:, 0]  # rank 3
    assert not _oe_fit.lstsq_loops(A, b, 120, 4)[1]
    assert not _oe_fit.lstsq_numpy(A, b, 120, 4)[1]


def test_the_estimator_gives_the_same_estimates_with_either_form():
    # interpreted, once with the NumPy forms and once with the loop forms
    # patched in: a run with a start, a step and a re-acquisition
    import subprocess
    import sys
    import textwrap
    code = textwrap.dedent(f"""
        import numpy as np, scipy.signal
        from rtcontrol.estimators import _oe_fit as F
        from rtcontrol.estimators.output_error import estimate_output_error
        def sysd(m, d, c):
            A = np.array([[0, 1], [-c / m, -d / m]])
            return scipy.signal.cont2discrete((A, np.array([[0], [1 / m]]),
                np.array([[1.0, 0]]), np.zeros((1, 1))), {DT!r}, "zoh")[:4] + ({DT!r},)
        n = 400
        t = np.arange(n) * {DT!r}
        u = 1e-2 * np.sin(5.4e5 * t) + 3e-3 * np.sin(3.3e5 * t + 1)
        _, y1, x1 = scipy.signal.dlsim(sysd(100e-9, 3e-5, 30.0), u[:200], x0=[2e-2, 0])
        _, y2, _ = scipy.signal.dlsim(sysd(150e-9, 3e-5, 30.0), u[199:], x0=x1[-1])
        y = np.r_[y1[:199, 0], y2[:, 0]]
        kw = dict(nominal=(80e-9, 1.91e-5, 25.0), L=100)
        noisy = y + np.random.default_rng(1).standard_normal(n) * 1e-6
        a = [estimate_output_error(t, u, v, **kw) for v in (y, noisy)]
        for name in ("responses", "residual", "damped_step", "lstsq",
                     "difference_column", "scale_columns"):
            setattr(F, name, getattr(F, name + "_loops"))
        b = [estimate_output_error(t, u, v, **kw) for v in (y, noisy)]
        rel = lambda p, q: np.max(np.abs(p / q - 1))
        w0 = lambda r: np.sqrt(r["c_hat"] / r["m_hat"])
        for i in (0, 1):
            assert np.array_equal(a[i]["valid"], b[i]["valid"], equal_nan=True)
        ok = a[0]["valid"] == 1
        print(max(rel(a[0][k][ok], b[0][k][ok]) for k in ("m_hat", "d_hat", "c_hat")))
        ok = a[1]["valid"] == 1
        print(rel(w0(a[1])[ok], w0(b[1])[ok]), rel(a[1]["d_hat"][ok], b[1]["d_hat"][ok]))
    """)
    env = {**__import__("os").environ, "RTCONTROL_JIT": "0"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    exact, w0_noisy, d_noisy = map(float, out.stdout.split())
    # noise-free, every direction is identified and both iterations converge
    # to the truth, each to cond ~1e4 x the forward-difference truncation
    # ~1e-12 (as test_offline_path_is_exact_on_exact_data_and_matches_the_block)
    assert exact < 1e-8
    # with noise the damping holds the poorly identified direction (Section 5.1)
    # where the start's rounding left it: omega_0 agrees as tightly, d to a
    # tenth of the standard error a valid estimate must reach (SE_D_MAX)
    assert w0_noisy < 1e-8
    assert d_noisy < 1e-3
