"""Figures of merit of one run, shared by the studies over many runs.

`run_metrics` (settling per step, steady-state errors, resonance band) is
what `rtcontrol.compare` aggregates and `rtcontrol.sweep` writes per row;
`estimator_cost` times one estimator sample on a run's recorded signals;
`observer_merit` the observer's error after the steps (the delta_obs
study); `allan_deviation` the frequency stability of an estimate (next
to `rtcontrol.design.bounds.allan_bound`). See `rtcontrol.studies.comparison`
for the columns.
"""

from __future__ import annotations

import time

import numpy as np

from ..loops.results import relative_error, settling_time, steady_state_error
from ..loops.registry import loop_kind, resolve

__all__ = ["allan_deviation", "estimator_cost", "observer_merit", "run_metrics"]


def allan_deviation(y, dt: float, taus) -> np.ndarray:
    """Overlapping Allan deviation of the fractional frequency `y`.

    sigma(tau)**2 = sum_i (x_(i+2n) - 2 x_(i+n) + x_i)**2 / (2 tau**2 (N + 1 - 2n))
    with x the integral of y (x_i = dt sum_(j<i) y_j, N + 1 phase points
    for N samples), n = tau / dt rounded, the sum over its N + 1 - 2n terms:
    half the mean square difference of consecutive tau-averages, over every
    start sample. White frequency noise of
    per-sample deviation s gives s sqrt(dt / tau); a drift a t gives
    a tau / sqrt(2).

    Parameters
    ----------
    y : array_like
        Fractional frequency (e.g. w_hat / omega_0 - 1), uniformly sampled,
        finite.
    dt : float
    taus : array_like
        Averaging times in s, each at least dt.

    Returns
    -------
    ndarray
        The deviation at each tau (NaN where the record is shorter than
        2 tau).
    """
    from .._validation import check_finite_array, check_positive

    y = check_finite_array("y", y)
    check_positive("dt", dt)
    x = np.concatenate([[0.0], np.cumsum(y) * dt])
    N = x.size - 1
    taus = np.atleast_1d(np.asarray(taus, float))
    if not np.all(taus >= dt):
        raise ValueError(f"taus must be at least dt = {dt:g} s; got taus={taus.tolist()!r}")
    out = []
    for tau in taus:
        n = int(round(tau / dt))
        if N - 2 * n < 1:
            out.append(np.nan)
            continue
        d2 = x[2 * n:] - 2 * x[n:-n] + x[:-2 * n]
        out.append(np.sqrt(np.mean(d2 * d2) / 2) / (n * dt))
    return np.array(out)


def run_metrics(result, tracked, reported, band, steady=None) -> dict:
    """Figures of merit of one run (`rtcontrol.studies.comparison` lists them).

    `steady`: the steady-state window in s (default the result's
    ``steady_window`` of each segment); the resonance figure reads the
    result's ``peak_ratios``.
    """
    t = result.t
    segs = result.segments()
    errs = {q: relative_error(result.quantity(q, "_f"), result.quantity(q, ""))
            for q in set(tracked) | set(reported)}
    worst = np.fmax.reduce([errs[q] for q in tracked])
    out = {}
    for tol, key in ((0.01, "settle1"), (0.05, "settle5")):
        out[key] = [settling_time(t, worst, a, b, tol) for a, b in segs[1:]]
    out["ss"] = {q: max(steady_state_error(t, errs[q], b, result.steady_window(a, b)
                                           if steady is None else steady)
                        for a, b in segs) for q in reported}
    ratios = result.peak_ratios()
    out["resonance"] = bool(ratios.min() >= band[0] and ratios.max() <= band[1])
    return out


def estimator_cost(model: str, method: str, result, n: int = 200) -> float:
    """Median cost in µs of one estimator sample on the run's signals (the
    PLL: its outputs and update, which include observer and controller); the
    probe of each estimator is the one its loop's registry entry names
    (`rtcontrol.loops.registry.LoopKind.costs`); NaN for an estimator without one."""
    probe = loop_kind(model).costs.get(method)
    if probe is None:
        return float("nan")
    return 1e6 * float(np.median(resolve(probe)(result, n)))


def _timed(step, ks) -> list:
    """Seconds `step(k)` takes for each k of `ks`."""
    times = []
    for k in ks:
        t0 = time.perf_counter()
        step(k)
        times.append(time.perf_counter() - t0)
    return times


def arx_cost(result, n: int) -> list:
    """Seconds per sample of the ARX window solve (`_physical_estimate`)."""
    from ..estimators import window_rows
    from ..estimators.arx import _physical_estimate

    sc, y, u = result.scenario, result["y"], result["u"]
    L = window_rows(sc.r, sc.tau) + 2
    return _timed(lambda k: _physical_estimate(y[k - L:k], u[k - L:k], sc.r, sc.dt,
                                               sc.conversion), range(L, min(L + n, y.size)))


def oe_cost(result, n: int) -> list:
    """Seconds per sample of `oe_update` over full windows."""
    from ..estimators.output_error import OESettings, oe_update

    sc, y, u = result.scenario, result["y"], result["u"]
    st = OESettings.from_scenario(sc)
    x, args = [st.initial_state()], st.args()

    def step(k):
        x[0] = oe_update(x[0], y[k], u[k], *args)

    _timed(step, range(min(st.window, y.size)))  # fill the window first
    return _timed(step, range(st.window, min(st.window + n, y.size)))


def pll_cost(result, n: int) -> list:
    """Seconds per sample of the whole PLL: its outputs and update (a lost
    sample: the lock-in coasts)."""
    from ..blocks.pll import PLL_SIGNALS, PLLSettings, pll_signals, pll_update

    y = result["y"]
    st = PLLSettings.from_scenario(result.scenario)
    x, args, out_args = [st.initial_state()], st.args(), st.output_args()
    out = np.empty(len(PLL_SIGNALS))

    def step(k):
        pll_signals(x[0], out, *out_args)
        x[0] = pll_update(x[0], y[k], 1.0 if np.isfinite(y[k]) else 0.0, *args)

    return _timed(step, range(min(n, y.size)))


def modulating_cost(result, n: int) -> list:
    """Seconds per sample of the modulating-function window solve."""
    from ..estimators.modulating import _estimate, modulating_plan
    from ..models import duffing_model

    sc, y, u = result.scenario, result["y"], result["u"]
    plan = modulating_plan(duffing_model(sc.D, sc.eps), sc.dt, **sc.estimator_settings)
    L = plan.window
    return _timed(lambda k: _estimate(y[k - L:k], u[k - L:k], plan),
                  range(L, min(L + n, y.size)))


def ekf_cost(result, n: int) -> list:
    """Seconds per sample of the EKF block's update."""
    from ..loops.assembly import ekf_block

    sc, y, u = result.scenario, result["y"], result["u"]
    block, x0 = ekf_block(loop_kind(sc), sc, result.noise)
    x = [x0]

    def step(k):
        x[0] = block.updfcn(0.0, x[0], np.array([y[k], u[k]]), block.params)

    return _timed(step, range(min(n, y.size)))


def observer_merit(result, duration: float) -> dict:
    """Peak and RMS position error of the observed state after each step.

    Relative to the amplitude: max and RMS of |xhat - x| / x0 over the first
    `duration` after each parameter step (all steps pooled).
    """
    t, err = result.t, np.abs(result["xhat"] - result["x"]) / result.scenario.amplitude
    sel = np.zeros(t.size, bool)
    for t_step in result.scenario.schedule.step_times:
        sel |= (t >= t_step) & (t < t_step + duration)
    rms = float(np.sqrt(np.mean(err[sel] ** 2)))
    return {"peak": float(err[sel].max()), "rms": rms}
