"""One call per figure of the paper.

- `plot_parameters`: Figure 3 (linear) / Figures 7, 8 (Duffing): true
  (solid red) and estimated (dashed blue) parameters, with the spans where
  the safety logic held shaded.
- `plot_response`: Figure 4 / 10: position x (solid red) and excitation u
  (dashed blue, own axis).
- `plot_velocity`: Figure 9: true and observed velocity.
- `plot_result`: all of them for one run, in one figure.

Every helper returns a `control.ControlPlot`, as python-control's plotting
functions do: ``.figure``, ``.axes`` (a 2-D array of the panels' Axes, one
column for stacked panels), ``.lines`` (per panel its Line2D list),
``.legend`` and ``.set_plot_title(title)``; save with
``cplt.figure.savefig(path)``.

Results are taken as they come (anything with ``t``, signals by name,
``quantity``, ``parameters``, ``hold_spans``): this module imports no result
or loop module, so that `rtcontrol.loops.results.TrackingResult.plot` can import
it (tests/test_layering.py).
"""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_comparison", "plot_identifiability", "plot_observer", "plot_twomass",
           "plot_parameters", "plot_response", "plot_result", "plot_validation",
           "plot_sweep", "plot_tuning", "plot_velocity"]

_UNITS = {"m": "kg", "d": "Ns/m", "c": "N/m"}
#: The linear loop's signals in SI units (the Duffing loop is normalised:
#: time units, no unit on x, v, u)
_SIGNAL_UNITS = {"x": "m", "v": "m/s", "u": "N", "y": "m"}
#: Legend places outside the axes, so that no legend covers data.
_OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                fontsize="small")


def _control_plot(axes, figure=None):
    """The `control.ControlPlot` of `axes` (one Axes, a column of them, or a
    2-D array), with each panel's lines and legend."""
    import control as ct

    grid = np.empty(np.shape(axes), dtype=object)
    for idx, ax in np.ndenumerate(np.asarray(axes, dtype=object)):
        grid[idx] = ax
    grid = grid.reshape(-1, 1) if grid.ndim < 2 else grid
    lines = np.empty(grid.shape, dtype=object)
    legend = np.empty(grid.shape, dtype=object)
    for idx, ax in np.ndenumerate(grid):
        lines[idx] = list(ax.get_lines())
        legend[idx] = ax.get_legend()
    return ct.ControlPlot(lines, grid, grid[0, 0].figure if figure is None else figure,
                          legend)


def _label(result, name: str) -> str:
    """Axis label of a signal, with its unit in the linear (SI) loop."""
    unit = _SIGNAL_UNITS.get(name) if "m" in tuple(result.parameters) else None
    return f"{name} in {unit}" if unit else name
_TRUE = dict(color="tab:red", lw=1.6, label="real")
_EST = dict(color="tab:blue", ls="--", lw=1.2)


def _time_scale(t):
    return (1e3, "t in ms") if t[-1] < 0.5 else (1.0, "t")


def plot_parameters(result, axes=None, *, which: str = "_f", raw: bool = False,
                    names=None, band: bool = False):
    """Figure 3: real and estimated parameters over time.

    Parameters
    ----------
    result : TrackingResult
    axes : sequence of matplotlib Axes, optional
        One per parameter; created if None.
    which : {'_f', '_hat'}
        Plot the estimates the controller uses (default) or the raw ones.
    raw : bool
        Also draw the raw estimates (thin, grey).
    names : sequence of str, optional
        Parameters to plot (default: all), e.g. ``['a3']`` for Figure 8.
    band : bool
        Shade the raw estimate +- 2 standard errors (``<p>_se``),
        where the estimator gives a finite one; implies `raw`. The axis
        limits follow the truth and the estimates, not the band (an
        unidentified m or c has a band wider than the plot).

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    names = result.parameters if names is None else tuple(names)
    if axes is None:
        _, axes = plt.subplots(len(names), 1, sharex=True,
                               figsize=(7, 2.0 * len(names)))
    s, xlabel = _time_scale(result.t)
    for ax, k in zip(axes, names):
        ax.plot(result.t * s, result[k], **_TRUE)
        if raw or band:
            ax.plot(result.t * s, result[k + "_hat"], color="0.6", lw=0.6,
                    label="raw estimate")
        if band and k + "_se" in result.response.output_labels:
            hat, se = result[k + "_hat"], result[k + "_se"]
            ok = np.isfinite(hat) & np.isfinite(se)
            ax.fill_between(result.t * s, np.where(ok, hat - 2 * se, np.nan),
                            np.where(ok, hat + 2 * se, np.nan), where=ok,
                            color="tab:blue", alpha=0.2, lw=0, label="raw +- 2 SE")
        ax.plot(result.t * s, result[k + which], label="estimated", **_EST)
        for i, (a, b) in enumerate(result.hold_spans()):
            ax.axvspan(a * s, b * s, color="0.85", lw=0, zorder=0,
                       label="held (safety logic)" if i == 0 else None)
        ax.set_ylabel(f"{k} in {_UNITS[k]}" if k in _UNITS else k)
        est = result[k + which]
        lo = min(result[k].min(), np.nanmin(est))
        hi = max(result[k].max(), np.nanmax(est))
        pad = 0.1 * (hi - lo) if hi > lo else 0.2 * abs(hi)
        ax.set_ylim(lo - pad, hi + pad)  # the whole excursion, overshoots too
        ax.grid(True, alpha=0.3)
    axes[0].legend(**_OUTSIDE)
    axes[-1].set_xlabel(xlabel)
    return _control_plot(list(axes))


def plot_response(result, ax=None):
    """Figure 4: position x (solid red) and excitation u (dashed blue).

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 2.5))
    s, xlabel = _time_scale(result.t)
    ax.plot(result.t * s, result["x"], color="tab:red", lw=1.0, label="x")
    ax.set_ylabel(_label(result, "x"))
    ax2 = ax.twinx()
    ax2.plot(result.t * s, result["u"], color="tab:blue", ls="--", lw=0.8, label="u")
    ax2.set_ylabel(_label(result, "u"))
    ax.set_xlabel(xlabel)
    ax.grid(True, alpha=0.3)
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines],
              **{**_OUTSIDE, "bbox_to_anchor": (1.08, 1.0)})  # beside the right axis
    return _control_plot([ax])


def plot_velocity(result, ax=None):
    """Figure 9: real (solid red) and observed (dashed blue) velocity.

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 2.5))
    s, xlabel = _time_scale(result.t)
    ax.plot(result.t * s, result["v"], **_TRUE)
    ax.plot(result.t * s, result["vhat"], label="observed", **_EST)
    ax.set_ylabel(_label(result, "v"))
    ax.set_xlabel(xlabel)
    ax.legend(**_OUTSIDE)
    ax.grid(True, alpha=0.3)
    return _control_plot([ax])


def plot_result(result, *, raw: bool = True):
    """All figures of one run: parameters, velocity, position and excitation.

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    n = len(result.parameters)
    fig, axes = plt.subplots(n + 2, 1, sharex=True, figsize=(8, 2.0 * (n + 2)),
                             constrained_layout=True)
    plot_parameters(result, axes[:n], raw=raw)
    plot_velocity(result, axes[n])
    plot_response(result, axes[n + 1])
    for ax in axes[:-1]:
        ax.set_xlabel("")
    title = f"{result.estimator}, noise {result.noise:g}"
    fig.suptitle(f"Resonance tracking ({title})")
    return _control_plot(axes, fig)


def plot_comparison(comparison):
    """Estimates of all methods over time (seed 1) and error versus noise.

    Parameters
    ----------
    comparison : rtcontrol.studies.comparison.ComparisonResult

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    tracked, reported = comparison.tracked, comparison.reported
    fig, axes = plt.subplots(len(tracked) + 1, 1, figsize=(8, 2.4 * (len(tracked) + 1)),
                             constrained_layout=True)
    first = next(iter(comparison.examples.values()))
    s, xlabel = _time_scale(first.t)
    for ax, q in zip(axes, tracked):
        ax.plot(first.t * s, first.quantity(q, ""), **_TRUE)
        for m, res in comparison.examples.items():
            try:  # a two-mass run tracking one mode has that mode's only
                used = res.quantity(q, "_f")
            except KeyError:
                continue
            ax.plot(res.t * s, used, lw=1.0, ls="--", label=m)
        ax.set_ylabel("omega_0" if q == "w0" else q)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel(xlabel)
    axes[0].legend(**_OUTSIDE)
    axes[0].set_title(
        f"estimates used by the controller, noise {first.noise:g}, seed 1")
    ax = axes[-1]
    noises = sorted({r["noise"] for r in comparison.rows})
    floor = min([n for n in noises if n > 0], default=1.0) / 10
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, m in enumerate(dict.fromkeys(r["method"] for r in comparison.rows)):
        for q, ls in zip(reported, ("-", "--", ":", "-.")):
            pts = [(max(r["noise"], floor), r[f"ss_{q}"]) for r in comparison.rows
                   if r["method"] == m]
            ax.loglog(*zip(*pts), ls=ls, marker="o", color=colours[i % len(colours)],
                      label=f"{m}: {q}")
    ax.set_xlabel(f"sensor noise (0 plotted at {floor:g})")
    ax.set_ylabel("steady-state error (colour: method, line: quantity)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(**{**_OUTSIDE, "fontsize": "x-small"})
    return _control_plot(axes, fig)


def plot_sweep(result, x: str | None = None, y=None):
    """Medians over seeds of sweep metrics against one setting.

    One line per combination of the other settings, estimator and noise,
    with the 25-75 % band over seeds; a log axis where the values span more
    than a decade.

    Parameters
    ----------
    result : rtcontrol.studies.sweeps.SweepResult
    x : str, optional
        Setting on the horizontal axis (default: the first swept one, else
        the noise).
    y : sequence of str, optional
        Metrics, one panel each (default: ``settle1`` and ``ss_<q>`` of each
        tracked quantity).

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    rows = result.rows
    x = (result.settings[0] if result.settings else "noise") if x is None else x
    if y is None:
        y = ["settle1"] + [f"ss_{q}" for q in result.tracked]
    y = [y] if isinstance(y, str) else list(y)
    others = [c for c in (*result.settings, "estimator", "noise") if c != x]
    groups: dict = {}
    for r in rows:
        label = ", ".join(f"{c}={r[c]:g}" if isinstance(r[c], float) else f"{c}={r[c]}"
                          for c in others if len({str(q[c]) for q in rows}) > 1)
        groups.setdefault(label, {}).setdefault(r[x], []).append(r)
    fig, axes = plt.subplots(len(y), 1, figsize=(7, 2.4 * len(y)), squeeze=False,
                             constrained_layout=True)
    values = list(dict.fromkeys(r[x] for r in rows))
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool)
                  for v in values)
    # None or tuples (a step) are categories, in the sweep's order
    pos = {v: v for v in values} if numeric else {v: i for i, v in enumerate(values)}
    for ax, q in zip(axes[:, 0], y):
        for label, by_x in groups.items():
            keys = sorted(by_x, key=pos.__getitem__)
            xs = [pos[v] for v in keys]
            vals = [np.array([r[q] for r in by_x[v]], float) for v in keys]
            med = [np.median(v) for v in vals]
            ax.plot(xs, med, marker="o", label=label or None)
            ax.fill_between(xs, [np.percentile(v, 25, method="nearest") for v in vals],
                            [np.percentile(v, 75, method="nearest") for v in vals],
                            alpha=0.2)
        finite = np.array([r[q] for r in rows], float)
        finite = finite[np.isfinite(finite) & (finite > 0)]
        if finite.size and finite.max() > 10 * finite.min():
            ax.set_yscale("log")
        ax.set_ylabel(q)
        ax.grid(True, which="both", alpha=0.3)
    axes[-1, 0].set_xlabel(x)
    if not numeric:
        for ax in axes[:, 0]:
            ax.set_xticks(range(len(values)))
            ax.set_xticklabels(["none" if v is None else ",".join(f"{e:g}" for e in v)
                                if isinstance(v, tuple) else str(v) for v in values])
    if any(groups):
        axes[0, 0].legend(fontsize="x-small")
    axes[0, 0].set_title(f"{result.model} sweep: median over seeds, 25-75 % band")
    return _control_plot(axes, fig)


def plot_observer(m: float, d: float, c: float, delta_obs: float, dt: float,
                  *, sweep=None):
    """Bode plots of the observer filter and its pole map as delta_obs sweeps.

    Parameters
    ----------
    m, d, c : float
        Model parameters.
    delta_obs : float
        The chosen rate (double pole at -delta_obs), marked on the maps.
    dt : float
        Sample time of the discrete observer.
    sweep : array_like, optional
        Rates for the pole map (default: delta to 3 omega_0, log-spaced).

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    import control as ct

    from .design.observer_tuning import observer_filter, pole_sweep, velocity_noise_gain

    delta, w0 = d / (2 * m), np.sqrt(c / m)
    sweep = np.geomspace(delta, 3 * w0, 40) if sweep is None else np.asarray(sweep)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    omega = np.geomspace(w0 / 100, min(w0 * 100, 0.9 * np.pi / dt), 400)
    for dts, ls in ((None, "-"), (dt, "--")):
        sys = observer_filter(m, d, c, [-delta_obs] * 2, dts)
        H = ct.frequency_response(sys, omega).complex
        for j, (name, color) in enumerate((("y -> vhat", "tab:blue"),
                                           ("u -> vhat", "tab:orange"))):
            h = H[1, j]
            label = f"{name} ({'continuous' if dts is None else 'discrete'})"
            axes[0, 0].loglog(omega, np.abs(h), ls=ls, color=color, label=label)
            axes[1, 0].semilogx(omega, np.degrees(np.unwrap(np.angle(h))), ls=ls,
                                color=color)
    for ax in axes[:, 0]:
        ax.axvline(w0, color="0.6", lw=0.8)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("|H|")
    axes[0, 0].legend(fontsize="x-small")
    axes[0, 0].set_title(f"observer filter, delta_obs = {delta_obs:.4g}")
    axes[1, 0].set_ylabel("phase in deg")
    axes[1, 0].set_xlabel("omega")
    poles = pole_sweep(m, d, c, sweep, dt)
    ax = axes[0, 1]
    ax.plot(poles.real.ravel(), poles.imag.ravel(), ".", color="0.5", ms=3,
            label="sweep delta ... 3 omega_0")
    chosen = pole_sweep(m, d, c, [delta_obs], dt)[0]
    ax.plot(chosen.real, chosen.imag, "x", color="tab:red", ms=9, mew=2,
            label="chosen (aperiodic limit)")
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.8", lw=0.8)
    lo = min(poles.real.min(), np.exp(-3 * w0 * dt)) - 0.01
    ax.set_xlim(lo, 1.01)
    ax.set_ylim(-0.1, 0.1)
    ax.set_title("discrete observer poles")
    ax.legend(fontsize="x-small")
    ax.grid(True, alpha=0.3)
    ax = axes[1, 1]
    gains = [velocity_noise_gain(m, d, c, [-r] * 2, dt) for r in sweep]
    ax.loglog(sweep, gains, color="tab:blue")
    ax.axvline(delta_obs, color="tab:red", lw=1.0, label="chosen")
    ax.axvline(w0, color="0.6", lw=0.8, label="omega_0")
    ax.set_xlabel("delta_obs")
    ax.set_ylabel("H2 norm y -> vhat")
    ax.set_title("noise amplification of the velocity estimate")
    ax.legend(fontsize="x-small")
    ax.grid(True, which="both", alpha=0.3)
    return _control_plot(axes, fig)


def plot_identifiability(result, window: int | None = None):
    """Estimates next to the estimator's condition number and the excitation
    level (Section 5.1), with the spans where the safety logic held shaded.

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    ident = result.identifiability(window)
    n = len(result.parameters)
    fig, axes = plt.subplots(n + 2, 1, sharex=True, figsize=(8, 2.0 * (n + 2)),
                             constrained_layout=True)
    plot_parameters(result, axes[:n], raw=True)
    s, xlabel = _time_scale(result.t)
    for ax, key, label in ((axes[n], "cond", "condition number"),
                           (axes[n + 1], "level", "excitation beyond one harmonic")):
        ax.semilogy(result.t * s, ident[key], color="tab:purple", lw=1.0)
        for a, b in result.hold_spans():
            ax.axvspan(a * s, b * s, color="0.85", lw=0, zorder=0)
        ax.set_ylabel(label, fontsize="small")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[:-1]:
        ax.set_xlabel("")
    axes[-1].set_xlabel(xlabel)
    fig.suptitle("Identifiability over time (shaded: estimate held)")
    return _control_plot(axes, fig)


def plot_validation(t, y, x_sim, *, title: str = ""):
    """Measured and simulated output and their difference (model validation).

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 4.5),
                             constrained_layout=True)
    axes[0].plot(t, y, color="tab:red", lw=1.0, label="measured y")
    axes[0].plot(t, x_sim, color="tab:blue", ls="--", lw=1.0, label="simulated")
    axes[0].legend(fontsize="small", loc="upper right")
    axes[0].set_ylabel("y")
    axes[1].plot(t, y - x_sim, color="0.3", lw=0.8)
    axes[1].set_ylabel("difference")
    axes[1].set_xlabel("t")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title, fontsize="small")
    return _control_plot(axes, fig)


def plot_twomass(result, axes=None):
    """The two-mass loop in one figure: per tracked mode the true
    (solid red) and used (dashed blue) modal frequency and damping ratio,
    the modal amplitudes against their set point, and the forces.

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """
    s = result.scenario
    modes = [i + 1 for i in s.tracked_modes]
    if axes is None:
        fig, axes = plt.subplots(2 * len(modes) + 2, 1, sharex=True,
                                 figsize=(8, 2.0 * (2 * len(modes) + 2)))
    fig = axes[0].figure
    k, label = _time_scale(result.t)
    t = k * result.t
    row = 0
    for n in modes:
        for q, unit in ((f"w{n}", "rad/s"), (f"zeta{n}", "")):
            ax = axes[row]
            ax.plot(t, result[q], **_TRUE)
            ax.plot(t, result[f"{q}_f"], label="used", **_EST)
            ax.set_ylabel(f"{q} {unit}".strip())
            row += 1
    axes[0].legend(loc="best", fontsize=8)
    ax = axes[row]
    for n in modes:
        ax.plot(t, result[f"a{n}"] / s.x0, lw=1.0, label=f"mode {n}")
    ax.axhspan(0.9, 1.1, color="0.9", zorder=0)
    ax.set_ylabel("amplitude / x0")
    ax.legend(loc="best", fontsize=8)
    ax = axes[row + 1]
    ax.plot(t, result["u1"], lw=0.6, label="u1")
    ax.plot(t, result["u2"], lw=0.6, label="u2")
    ax.set_ylabel("force in N")
    ax.set_xlabel(label)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _control_plot(list(axes), fig)


def plot_tuning(result, time_unit=("s", 1.0)):
    """Settling time against the error ratio of an auto-tuning: every
    candidate, the Pareto front, the default and the best, on the tuning and
    the report seeds.

    Parameters
    ----------
    result : rtcontrol.studies.autotune.TuneResult
    time_unit : (str, float)
        Unit of the settling axis and seconds -> that unit.

    Returns
    -------
    cplt : control.ControlPlot
        The figure, its Axes (2-D array) and lines.
    """

    fig, ax = plt.subplots(figsize=(6.5, 4.2), constrained_layout=True)
    h = result.history
    ax.scatter([p["error"] for p in h], [p["settle"] for p in h], s=10,
               c=["tab:gray" if p["feasible"] else "tab:pink" for p in h],
               label="candidates (tuning seeds; pink: infeasible)")
    f = result.front
    ax.step([p["error"] for p in f], [p["settle"] for p in f], where="post",
            color="k", lw=1, label="Pareto front (tuning seeds)")
    for which, mk, col in (("default", "s", "tab:blue"), ("best", "*", "tab:red")):
        rs = [r for r in result.report if r["which"] == which]
        ts = [p for p in (h if which == "best" else h[:1]) if
              all(p[k] == (result.best if which == "best" else result.default)[k]
                  for k in result.knobs)][:1]
        for r in rs:
            ax.plot(r["error"], r["settle"], mk, color=col, ms=11,
                    label=f"{which} (report seeds)")
        for p in ts:
            ax.plot(p["error"], p["settle"], mk, mfc="none", color=col, ms=11,
                    label=f"{which} (tuning seeds)")
    rf = [r for r in result.report if r["which"].startswith("front")]
    if rf:
        ax.plot([r["error"] for r in rf], [r["settle"] for r in rf], "x", color="k",
                label="front (report seeds)")
    ax.axvline(1.0, color="tab:blue", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("steady-state error / default's (worst tracked quantity)")
    unit, scale = time_unit  # settling times are in seconds
    ax.yaxis.set_major_formatter(lambda v, _: f"{v * scale:g}")
    ax.set_ylabel(f"{result.objective} settling ({unit or 'time units'}), median over seeds")
    cost = "" if math.isnan(result.wall_s) else f", {result.wall_s:.0f} s"
    ax.set_title(f"{result.model}: {result.method}, {result.evaluations} candidates{cost}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="x-small")
    return _control_plot([ax], fig)
