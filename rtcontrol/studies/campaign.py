"""The fault campaign: each fault of a real sensor and actuator alone, on
the paper's linear scenario at 60 dB (docs/faults.md, "Faults").

`fault_campaign` runs Table 1 (``t_sim`` 36 ms: steps of m, d, c at 9, 18,
27 ms) with each fault of `linear_faults` for every estimator and seed and
reports, per (fault, estimator), the worst over seeds of `fault_metrics`;
`twomass_fault_campaign` runs the two-mass loop with each of `twomass_faults`;
`health_campaign` measures the health block's flags.
"""

from __future__ import annotations

import math

import numpy as np

from ..loops.results import relative_error

__all__ = ["AFTER_STEP", "FAULT_T_SIM", "amplitude_settled", "fault_campaign",
           "fault_metrics", "frozen_sensor_run", "health_campaign", "linear_faults",
           "outside_steps", "resonant_force", "twomass_fault_campaign", "twomass_faults",
           "twomass_steady_force"]

#: Run length of the campaign (s): 10 000 samples of Table 1.
FAULT_T_SIM = 0.036
#: Steady state: the last 2 ms of each segment.
STEADY = 2e-3


def resonant_force(s) -> float:
    """The force amplitude that holds the initial plant of `s` at x0 at
    resonance: d omega_0 x0 (eq. (2), Omega = omega_0)."""
    return s.d * math.sqrt(s.c / s.m) * s.amplitude


def linear_faults(s) -> dict:
    """The faults of the campaign at their target levels, by name -> settings:
    5 % lost samples, spikes of 100 x0 at 0.1 %, an offset of 1 % x0 (also
    without the estimator's offset estimation, ``offset=0``) and of 10 % x0,
    a drift to 1 % x0 over the run (also with ``offset=0``), a 10-bit ADC
    (+-2 x0), and a known / a hidden force limit at 50 % of
    `resonant_force`."""
    f = 0.5 * resonant_force(s)
    return {"none": {}, "y_dropout": {"y_dropout": 0.05},
            "y_outlier": {"y_outlier": (0.001, 100.0)},
            "y_offset": {"y_offset": 0.01 * s.x0},
            "y_offset, offset=0": {"y_offset": 0.01 * s.x0, "offset": 0},
            "y_offset 10 %": {"y_offset": 0.1 * s.x0},
            "y_drift": {"y_drift": 0.01 * s.x0 / s.t_sim},
            "y_drift, offset=0": {"y_drift": 0.01 * s.x0 / s.t_sim, "offset": 0},
            "y_bits": {"y_bits": 10},
            "u_max": {"u_max": f}, "u_hidden_max": {"u_hidden_max": f}}


def fault_metrics(result, steady: float = STEADY) -> dict:
    """Figures of one linear run, from the signals its CSV holds.

    Returns
    -------
    dict
        ``w0``, ``d``: worst over the segments of the median relative error
        of the used estimates over the last `steady` s of each segment;
        ``amp_min``, ``amp_max``: extremes over the segments of the peak
        |x| / x0 there; ``force``: max |u| over the run relative to the
        segment's resonant force d omega_0 x0 (true parameters); ``held``,
        ``sat``: share of samples held / force-limited; ``finite``: u finite.
    """
    t, sc = result.t, result.scenario
    w0 = relative_error(result.quantity("w0", "_f"), result.quantity("w0"))
    d = relative_error(result["d_f"], result["d"])
    x, u = result["x"], result["u"]
    need = result["d"] * result.quantity("w0") * sc.amplitude
    out = {"w0": 0.0, "d": 0.0, "amp_min": math.inf, "amp_max": 0.0}
    for a, b in result.segments():
        sel = (t >= b - steady - 1e-12) & (t < b - 1e-12)
        out["w0"] = max(out["w0"], float(np.median(w0[sel])))
        out["d"] = max(out["d"], float(np.median(d[sel])))
        peak = float(np.max(np.abs(x[sel]))) / sc.amplitude
        out["amp_min"], out["amp_max"] = min(out["amp_min"], peak), max(out["amp_max"],
                                                                        peak)
    out["force"] = float(np.max(np.abs(u) / need))
    out["held"] = float(np.mean(result["held"] > 0.5))
    out["sat"] = float(np.mean(result["sat"] > 0.5))
    out["finite"] = bool(np.all(np.isfinite(u)))
    return out


def fault_campaign(estimators=("oe",), seeds=range(1, 6), *, noise: float = 2e-5,
                   faults=None, scenario=None, engine: str = "auto") -> list:
    """Run every fault alone for every estimator and seed.

    Parameters
    ----------
    estimators : sequence of str
    seeds : iterable of int
    noise : float
        Sensor noise standard deviation (2e-5: 60 dB below x0).
    faults : iterable of str, optional
        Names of `linear_faults` (default: all).
    scenario : LinearScenario, optional
        Default: Table 1 with ``t_sim = FAULT_T_SIM``.

    Returns
    -------
    list of dict
        One row per (fault, estimator): ``fault``, ``estimator`` and the
        worst over seeds of each `fault_metrics` figure (smallest
        ``amp_min``, ``finite`` of all seeds).
    """
    from ..loops.compiled import simulate_run
    from ..loops.scenarios import LinearScenario

    base = LinearScenario(t_sim=FAULT_T_SIM) if scenario is None else scenario
    table = linear_faults(base)
    names = list(table) if faults is None else list(faults)
    rows = []
    for name in names:
        sc = base.replace(**table[name])
        for est in estimators:
            runs = [fault_metrics(simulate_run(sc, estimator=est, engine=engine,
                                               noise=noise, seed=seed, progress=False))
                    for seed in seeds]
            row = {"fault": name, "estimator": est}
            for key in runs[0]:
                values = [r[key] for r in runs]
                row[key] = (min(values) if key == "amp_min" else all(values)
                            if key == "finite" else max(values))
            rows.append(row)
    return rows


def twomass_faults(s, steady_force: float) -> dict:
    """The two-mass loop's faults, on both channels, by name -> settings: 5 %
    lost samples, an offset of 1 % x0 (estimated: ``offset`` is on by
    default) and without its estimation, and a known force limit at 1.5x
    `steady_force` (the largest force of a fault-free run in its second half,
    `twomass_steady_force`)."""
    return {"none": {}, "y_dropout": {"y_dropout": 0.05},
            "y_offset": {"y_offset": 0.01 * s.x0},
            "y_offset, offset=0": {"y_offset": 0.01 * s.x0, "offset": 0},
            "u_max": {"u_max": 1.5 * steady_force}}


def twomass_steady_force(result) -> float:
    """The largest |u1|, |u2| over the second half of a two-mass run: the
    force the loop needs at resonance once the start is over."""
    half = result.t.size // 2
    return float(max(np.max(np.abs(result["u1"][half:])),
                     np.max(np.abs(result["u2"][half:]))))


def twomass_fault_campaign(seeds=(1, 2, 3), *, noise: float = 2e-5, scenario=None,
                           faults=None, engine: str = "auto") -> list:
    """Each fault of `twomass_faults` alone on the two-mass loop at `noise`
    (2e-5: 60 dB below x0), for every seed: per fault the worst over seeds
    and tracked modes of the steady-state errors of the used modal frequency
    and damping ratio (median over the last fifth of each segment, worst
    segment, `TwoMassResult.steady_state_errors`), and the shares of samples
    held and force-limited.

    Returns
    -------
    list of dict
        ``fault``, ``w``, ``zeta``, ``held``, ``sat``, ``finite``.
    """
    from ..loops.compiled import simulate_run
    from ..loops.scenarios import TwoMassScenario

    base = TwoMassScenario() if scenario is None else scenario
    clean = simulate_run(base, engine=engine, noise=noise, seed=min(seeds), progress=False)
    cases = twomass_faults(base, twomass_steady_force(clean))
    rows = []
    for name in (cases if faults is None else faults):
        row = {"fault": name, "w": 0.0, "zeta": 0.0, "held": 0.0, "sat": 0.0, "finite": True}
        for seed in seeds:
            r = simulate_run(base.replace(**cases[name]), engine=engine, noise=noise,
                             seed=seed, progress=False)
            for err in r.steady_state_errors():
                for i in base.tracked_modes:
                    row["w"] = max(row["w"], err[f"w{i + 1}"])
                    row["zeta"] = max(row["zeta"], err[f"zeta{i + 1}"])
            row["held"] = max(row["held"], float(np.mean(r["held"] > 0.5)))
            row["sat"] = max(row["sat"], float(np.mean((r["sat1"] > 0.5) | (r["sat2"] > 0.5))))
            row["finite"] &= bool(np.all(np.isfinite(r["u1"])) and np.all(np.isfinite(r["u2"])))
        rows.append(row)
    return rows


# -- health: a stuck sensor, a hidden force limit, false flags -------------------

#: Samples after a parameter step not counted as false flags (the transient).
AFTER_STEP = 1000


def outside_steps(result, n: int = AFTER_STEP) -> np.ndarray:
    """True for the samples of a linear run not within `n` after a step."""
    keep = np.ones(result.t.size, bool)
    for a, _ in result.segments()[1:]:
        k = int(np.searchsorted(result.t, a - 1e-12))
        keep[k:k + n] = False
    return keep


def _plant_step(plant, timepts, dt: float):
    """The sampled plant of `plant` (its settings; its own kernels) as a
    step x, u, k -> the state at sample k + 1: the linear oscillator's ZOH,
    the Duffing oscillator's RK4 (`rtcontrol.blocks.plants.duffing_rk4`)."""
    from ..blocks.plants import duffing_rk4
    from ..sampling import oscillator_zoh, zoh_step

    series = plant.true_series(timepts)
    if plant.kind == "duffing":
        args = plant.args()

        def rk4(x, u, k):
            return duffing_rk4(x, u, *args[:2], series[0][k], series[1][k], *args[2:])
        return rk4

    def step(x, u, k):
        Phi, Gamma = oscillator_zoh(*(v[k] for v in series), dt)
        return zoh_step(Phi, Gamma, x, u)
    return step


def frozen_sensor_run(scenario, freeze_at: int, n: int, *, noise: float = 2e-5,
                      seed: int = 1) -> dict:
    """A `rtcontrol.Tracker` fed the scenario's plant (its own kernels; the
    linear or the Duffing loop) at `noise`, the sensor repeating its last
    value from sample `freeze_at` on, for `n` samples. Returns ``delay``
    (samples from the freeze to the stuck flag; None if never), ``standing``
    (the flag holds from there to the end), ``early`` (a stuck flag before
    the freeze), ``force`` (max |u| after over before the freeze) and
    ``moved`` (largest relative change of a used parameter after)."""
    from ..blocks.plants import PlantSettings
    from ..loops.tracker import Tracker

    tr = Tracker(scenario)
    T = scenario.timepts[:n]
    w = np.random.default_rng(seed).standard_normal(T.size) * noise
    step = _plant_step(PlantSettings.from_scenario(scenario), T, scenario.dt)
    names = [f"{q}_f" for q in scenario.parameters]
    x, y = np.array([scenario.x0, scenario.v0], float), 0.0
    u, fault, used = np.empty(T.size), np.empty(T.size), np.empty((T.size, len(names)))
    for k in range(T.size):
        if k < freeze_at:
            y = x[0] + w[k]
        u[k] = tr.step(y)
        row = tr.row
        fault[k], used[k] = tr.fault, [row[q] for q in names]
        x = step(x, u[k], k)
    flagged = np.flatnonzero(fault.astype(int) & 1)
    return {"delay": int(flagged[0] - freeze_at) if flagged.size else None,
            "standing": bool(flagged.size and flagged.size == T.size - flagged[0]),
            "early": bool(flagged.size and flagged[0] < freeze_at),
            "force": float(np.max(np.abs(u[freeze_at:])) / np.max(np.abs(u[:freeze_at]))),
            "moved": float(np.max(np.abs(used[freeze_at:] / used[freeze_at - 1] - 1)))}


def amplitude_settled(result, band: float = 0.05, window: int = 100) -> int:
    """The sample from which the peak |x| per `window` samples stays within
    `band` of its value at the end of the run."""
    n = result.t.size // window * window
    peaks = np.abs(result["x"][:n]).reshape(-1, window).max(axis=1)
    off = np.flatnonzero(np.abs(peaks / np.median(peaks[-10:]) - 1) > band)
    return int((off[-1] + 1) * window) if off.size else 0


def health_campaign(seeds=range(1, 6), *, noise: float = 2e-5) -> dict:
    """The health block's figures (`rtcontrol.blocks.health`) on Table 1
    (``t_sim`` 36 ms) at `noise`, worst over `seeds`:

    - ``stuck``: a sensor frozen 50 samples before the m step (1200) and
      mid-segment (6000) of `frozen_sensor_run`: the largest delay to the
      flag, force ratio and move of a used parameter;
    - ``hidden``: a hidden force limit of 5.2e-3 N on the constant plant:
      the latest first flag after the amplitude settled (`amplitude_settled`);
    - ``false``: the largest share of flagged samples outside `AFTER_STEP`
      after each step, over Table 1, the jump grid at `noise` (at mid-run of
      the 36 ms run) and noise-free (at 0.5 and 0.25 of a 7.2 ms / 3.6 ms run).
    """
    from ..loops.compiled import simulate_run
    from ..loops.scenarios import JUMP_GRID, LinearScenario

    base = LinearScenario(t_sim=FAULT_T_SIM)
    stuck = {"delay": 0, "force": 0.0, "moved": 0.0}
    for seed in seeds:
        for at in (1200, 6000):
            r = frozen_sensor_run(base, at, at + 1500, noise=noise, seed=seed)
            stuck["delay"] = max(stuck["delay"], r["delay"] if r["delay"] is not None
                                 else math.inf)
            stuck["force"] = max(stuck["force"], r["force"])
            stuck["moved"] = max(stuck["moved"], r["moved"])
    hidden = base.replace(u_hidden_max=5.2e-3, m_step=(1.0, base.m), d_step=(1.0, base.d),
                          c_step=(1.0, base.c))
    late = -math.inf
    for seed in seeds:
        r = simulate_run(hidden, noise=noise, seed=seed, progress=False)
        flagged = np.flatnonzero(r["fault"].astype(int) & 4)
        late = max(late, (flagged[0] if flagged.size else math.inf) - amplitude_settled(r))
    runs = [(base, noise, seed) for seed in seeds]
    runs += [(base.with_jump(f, 0.5), noise, seed) for f in JUMP_GRID.values()
             for seed in seeds]
    runs += [(LinearScenario(t_sim=t).with_jump(f, at), 0.0, None)
             for f in JUMP_GRID.values() for at, t in ((0.5, 0.0072), (0.25, 0.0036))]
    false = 0.0
    for sc, w, seed in runs:
        r = simulate_run(sc, noise=w, seed=seed, progress=False)
        false = max(false, float(np.mean(r["fault"][outside_steps(r)] > 0)))
    return {"stuck": stuck, "hidden": late, "false": false}
