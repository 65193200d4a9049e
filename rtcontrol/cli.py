"""Command-line interface: argument parsing only.

    rtcontrol run linear [--estimator arx] [--noise SIGMA] [--seed N]
                         [--set NAME=VALUE ...] [--out FILE.csv] [--plot FILE.png]
    rtcontrol estimate linear --data IN.csv [--set NAME=VALUE ...] --out OUT.csv

Bad input (out-of-range or unknown settings, a missing or malformed data
file) exits with status 2 and one line on stderr, ``error: ...``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import types
import typing

import numpy as np

__all__ = ["main"]


class UsageError(Exception):
    """Bad command-line input: reported in one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(message)


def _field_types(cls) -> dict:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _convert(name: str, text: str, kind):
    """Convert the text of ``--set name=text`` to the field's type."""
    optional = False
    if isinstance(kind, types.UnionType) or typing.get_origin(kind) is typing.Union:
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        optional, kind = True, args[0]
    if optional and text.strip().lower() in ("none", ""):
        return None
    try:
        if kind is int:
            value = float(text)
            if not value.is_integer():
                raise ValueError
            return int(value)
        if kind is float:
            return float(text)
        if kind is tuple:
            return tuple(float(p) for p in text.split(","))
    except ValueError:
        raise UsageError(
            f"--set {name} must be {'an integer' if kind is int else 'a number'}"
            f"{' or none' if optional else ''}; got {name}={text!r}") from None
    return text


def parse_settings(items, cls, allowed=None) -> dict:
    """Parse ``NAME=VALUE`` items for the dataclass `cls`."""
    kinds = _field_types(cls)
    names = tuple(kinds) if allowed is None else tuple(allowed)
    settings = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep:
            raise UsageError(f"--set takes NAME=VALUE; got {item!r}")
        if name not in names:
            raise UsageError(
                f"unknown setting {name!r}; known settings are {', '.join(names)}")
        settings[name] = _convert(name, text.strip(), kinds[name])
    return settings


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="rtcontrol", description="Resonance tracking by adaptive control.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="simulate a resonance-tracking loop")
    run.add_argument("model", choices=["linear"])
    run.add_argument("--estimator", default="arx", choices=["arx"])
    run.add_argument("--noise", type=float, default=0.0, metavar="SIGMA",
                     help="std. dev. of Gaussian sensor noise on y, in y's units")
    run.add_argument("--seed", type=int, default=None, metavar="N")
    run.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     dest="settings", help="scenario or tuning setting (Table 1 names)")
    run.add_argument("--out", metavar="FILE.csv")
    run.add_argument("--plot", metavar="FILE.png")
    run.add_argument("--quiet", action="store_true", help="no summary, no progress")

    est = sub.add_parser("estimate", help="estimate parameters from a recording")
    est.add_argument("model", choices=["linear"])
    est.add_argument("--estimator", default="arx", choices=["arx"])
    est.add_argument("--data", required=True, metavar="IN.csv")
    est.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     dest="settings")
    est.add_argument("--out", required=True, metavar="OUT.csv")
    return p


def _summary(result) -> str:
    lines = [f"rtcontrol run linear --estimator {result.estimator}: "
             f"{result.t.size} samples, noise {result.noise:g}"]
    for tol in (0.01, 0.05):
        for which in ("_hat", "_f"):
            st = result.settling_times(tol, which)
            lines.append(f"  settling to {tol:.0%} ({which[1:]}): "
                         + ", ".join(f"{1e3 * s:.3f} ms" for s in st))
    window = min(1e-4, 0.25 * result.segments()[0][1])
    for i, e in enumerate(result.steady_state_errors(window, "_f")):
        lines.append(f"  segment {i + 1} steady-state error (f): "
                     + ", ".join(f"{k} {v:.2e}" for k, v in e.items()))
    pr = result.peak_ratios()
    lines.append(f"  peak |x| / x0 per 100 samples: {pr.min():.3f} ... {pr.max():.3f}")
    lines.append(f"  held: {100 * np.mean(result['held']):.1f} % of samples")
    return "\n".join(lines)


def _run(args) -> int:
    from .loops import simulate_linear
    from .scenarios import LinearScenario

    settings = parse_settings(args.settings, LinearScenario)
    scenario = LinearScenario(**settings)
    if not (np.isfinite(args.noise) and args.noise >= 0):
        raise ValueError(f"noise must be >= 0 and finite; got noise={args.noise!r}")
    result = simulate_linear(scenario, estimator=args.estimator, noise=args.noise,
                             seed=args.seed, progress=None if not args.quiet else False)
    if args.out:
        result.to_csv(args.out)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        fig = result.plot()
        fig.savefig(args.plot, dpi=120)
    if not args.quiet:
        print(_summary(result))
        for path in (args.out, args.plot):
            if path:
                print(f"  wrote {path}")
    return 0


def _estimate(args) -> int:
    from .estimators.arx import estimate_linear
    from .io import read_recording, write_columns
    from .scenarios import LinearScenario

    settings = parse_settings(args.settings, LinearScenario,
                              allowed=("r", "tau", "conversion"))
    defaults = LinearScenario()
    kw = {k: settings.get(k, getattr(defaults, k)) for k in ("r", "tau", "conversion")}
    data = read_recording(args.data, ("t", "u", "y"))
    est = estimate_linear(data["t"], data["u"], data["y"], **kw)
    write_columns(args.out, {k: est[k] for k in ("t", "m_hat", "d_hat", "c_hat")})
    return 0


def main(argv=None) -> int:
    """Run the CLI; return the exit status (2 for bad input)."""
    try:
        args = _build_parser().parse_args(argv)
        return _run(args) if args.command == "run" else _estimate(args)
    except (UsageError, ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: {exc.strerror or exc}: {exc.filename!r}", file=sys.stderr)
        return 2
