"""One call per figure of the paper.

- `plot_parameters`: Figure 3 (linear) / Figures 7, 8 (Duffing): true
  (solid red) and estimated (dashed blue) parameters, with the spans where
  the safety logic held shaded.
- `plot_response`: Figure 4 / 10: position x (solid red) and excitation u
  (dashed blue, own axis).
- `plot_velocity`: Figure 9: true and observed velocity.
- `plot_result`: all of them for one run, in one figure.
"""

from __future__ import annotations


import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_comparison", "plot_parameters", "plot_response", "plot_result",
           "plot_velocity"]

_UNITS = {"m": "kg", "d": "Ns/m", "c": "N/m"}
_TRUE = dict(color="tab:red", lw=1.6, label="real")
_EST = dict(color="tab:blue", ls="--", lw=1.2)


def _time_scale(t):
    return (1e3, "t in ms") if t[-1] < 0.5 else (1.0, "t")


def plot_parameters(result, axes=None, *, which: str = "_f", raw: bool = False,
                    names=None):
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
    """
    names = result.parameters if names is None else tuple(names)
    if axes is None:
        _, axes = plt.subplots(len(names), 1, sharex=True,
                               figsize=(7, 2.0 * len(names)))
    s, xlabel = _time_scale(result.t)
    for ax, k in zip(axes, names):
        ax.plot(result.t * s, result[k], **_TRUE)
        if raw:
            ax.plot(result.t * s, result[k + "_hat"], color="0.6", lw=0.6,
                    label="raw estimate")
        ax.plot(result.t * s, result[k + which], label="estimated", **_EST)
        for a, b in result.hold_spans():
            ax.axvspan(a * s, b * s, color="0.85", lw=0, zorder=0)
        ax.set_ylabel(f"{k} in {_UNITS[k]}" if k in _UNITS else k)
        est = result[k + which]
        lo = min(result[k].min(), np.nanmin(est))
        hi = max(result[k].max(), np.nanmax(est))
        pad = 0.1 * (hi - lo) if hi > lo else 0.2 * abs(hi)
        ax.set_ylim(lo - pad, hi + pad)  # the whole excursion, overshoots too
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper left", fontsize="small")
    axes[-1].set_xlabel(xlabel)
    return axes


def plot_response(result, ax=None):
    """Figure 4: position x (solid red) and excitation u (dashed blue)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 2.5))
    s, xlabel = _time_scale(result.t)
    ax.plot(result.t * s, result["x"], color="tab:red", lw=1.0, label="x")
    ax.set_ylabel("x")
    ax2 = ax.twinx()
    ax2.plot(result.t * s, result["u"], color="tab:blue", ls="--", lw=0.8, label="u")
    ax2.set_ylabel("u")
    ax.set_xlabel(xlabel)
    ax.grid(True, alpha=0.3)
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="upper right",
              fontsize="small")
    return ax


def plot_velocity(result, ax=None):
    """Figure 9: real (solid red) and observed (dashed blue) velocity."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 2.5))
    s, xlabel = _time_scale(result.t)
    ax.plot(result.t * s, result["v"], **_TRUE)
    ax.plot(result.t * s, result["vhat"], label="observed", **_EST)
    ax.set_ylabel("v")
    ax.set_xlabel(xlabel)
    ax.legend(loc="upper right", fontsize="small")
    ax.grid(True, alpha=0.3)
    return ax


def plot_result(result, *, raw: bool = True):
    """All figures of one run: parameters, velocity, position and excitation."""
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
    return fig


def plot_comparison(comparison):
    """Estimates of all methods over time (seed 1) and error versus noise.

    Parameters
    ----------
    comparison : rtcontrol.compare.ComparisonResult
    """
    from .compare import MODELS, _quantity

    tracked, reported = MODELS[comparison.model][3], MODELS[comparison.model][4]
    fig, axes = plt.subplots(len(tracked) + 1, 1, figsize=(8, 2.4 * (len(tracked) + 1)),
                             constrained_layout=True)
    first = next(iter(comparison.examples.values()))
    s, xlabel = _time_scale(first.t)
    for ax, q in zip(axes, tracked):
        ax.plot(first.t * s, _quantity(first, q, ""), **_TRUE)
        for m, res in comparison.examples.items():
            ax.plot(res.t * s, _quantity(res, q, "_f"), lw=1.0, ls="--", label=m)
        ax.set_ylabel("omega_0" if q == "w0" else q)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel(xlabel)
    axes[0].legend(loc="upper left", fontsize="small")
    axes[0].set_title(f"estimates used by the controller, noise {first.noise:g}, seed 1")
    ax = axes[-1]
    noises = sorted({r["noise"] for r in comparison.rows})
    floor = min([n for n in noises if n > 0], default=1.0) / 10
    for m in dict.fromkeys(r["method"] for r in comparison.rows):
        for q, ls in zip(reported, ("-", "--", ":", "-.")):
            pts = [(max(r["noise"], floor), r[f"ss_{q}"]) for r in comparison.rows
                   if r["method"] == m]
            ax.loglog(*zip(*pts), ls=ls, marker="o", label=f"{m}: {q}")
    ax.set_xlabel(f"sensor noise (0 plotted at {floor:g})")
    ax.set_ylabel("steady-state error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="x-small", ncol=2)
    return fig
