"""Command-line interface: argument parsing only.

    rtcontrol run linear|duffing [--estimator oe|arx|modulating|ekf|pll] [--noise SIGMA]
                  [--seed N] [--set NAME=VALUE ...] [--out FILE.csv] [--plot FILE.png]
                  [--engine auto|python-control|fast]
    rtcontrol run twomass [--set modes=1|2|1,2] [--estimator oe] [--noise SIGMA]
                  [--seed N] [--set NAME=VALUE ...] [--out FILE.csv] [--se]
                  [--plot FILE.png] [--engine auto|python-control|fast]
    rtcontrol compare linear|duffing [--noise SIGMA]... [--seeds N] [--workers N]
                  [--set NAME=VALUE ...] [--out FILE.csv] [--plot FILE.png]
    rtcontrol analyze observer linear|duffing [--set delta_obs=...] [--plot FILE.png]
    rtcontrol estimate linear|duffing|vanderpol [--estimator oe|arx|modulating]
                  --data IN.csv [--set NAME=VALUE ...] --out OUT.csv
    rtcontrol estimate twomass --data IN.csv [--set L=N] [--set every=N] --out OUT.csv
    rtcontrol track linear|duffing|twomass [--estimator ...] [--set NAME=VALUE ...]
                  [--log FILE.csv] [--checkpoint FILE.json] [--resume FILE.json]
    rtcontrol sweep linear|duffing --grid "NAME=V1;V2;..." [--grid ...]
                  [--noise SIGMA[;SIGMA...]]... [--seeds N] [--estimator ...]
                  [--set NAME=VALUE ...] [--workers N | --scheduler ADDRESS]
                  --out FILE [--plot FILE.png]
    rtcontrol tune linear|duffing [--knob "NAME=LOW;HIGH"]... [--noise SIGMA]
                  [--seeds N] [--budget N] [--objective settle1|settle5]
                  [--steady SECONDS] [--method tpe|de|random] [--set NAME=VALUE ...]
                  [--workers N | --scheduler ADDRESS] [--out FILE.csv]
                  [--plot FILE.png]

Values of --grid and --knob are separated by ``;`` (a step value such as
``m_step=0.5,5e-8`` contains a comma). ``--scheduler ADDRESS`` runs on a
Dask cluster (``pip install rtcontrol[dask]``); ``--scheduler local`` starts a
`LocalCluster` of one process per core.

Bad input (out-of-range or unknown settings, a missing or malformed data
file) exits with status 2 and one line on stderr, ``error: ...``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import types
import typing

import numpy as np

__all__ = ["main"]


from .errors import SimulationError  # noqa: E402
from .loops.registry import ENGINES, LOOPS  # noqa: E402


class UsageError(Exception):
    """Bad command-line input: reported in one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(message)


def _field_types(cls) -> dict:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _convert(name: str, text: str, kind, flag: str = "set"):
    """Convert the text of ``--set name=text`` (or of another `flag`) to the
    field's type."""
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
        what = {int: "an integer", tuple: "FRACTION,VALUE"}.get(kind, "a number")
        raise UsageError(
            f"--{flag} {name} must be {what}{' or none' if optional else ''}; "
            f"got {name}={text!r}") from None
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


#: what `run`, `compare` and `analyze` run: the loops of the registry
RUN_ESTIMATORS = {k: kind.estimators for k, kind in LOOPS.items()}


def _loops(command: str) -> list:
    """The loops a command takes (`rtcontrol.loops.registry.LoopKind.commands`)."""
    return [k for k, kind in LOOPS.items() if command in kind.commands]
#: The built-in models of ``estimate`` (the loops' and Van der Pol's): their
#: estimators (the first is the default), the model the modulating fit takes
#: (``'module:function'``, keywords offset and the ``--set`` names after it),
#: and whether the CSV ends with the windows' valid column (the linear
#: contract: scripts read the columns before it by place).
ESTIMATE_MODELS = {
    "linear": (("oe", "arx", "modulating"), ("models:linear_model",), True),
    "duffing": (("modulating",), ("models:duffing_model", "D", "eps"), False),
    "vanderpol": (("modulating",), ("models:vanderpol_model",), False),
    "twomass": (("oe", "arx"), (), False),
}
ESTIMATE_ESTIMATORS = {k: v[0] for k, v in ESTIMATE_MODELS.items()}


@dataclasses.dataclass(frozen=True)
class ModulatingSettings:
    """``--set`` names of ``estimate ... --estimator modulating``."""

    M: int = 200
    N_rts: int = 2
    r: float = 0.8
    n_w: int = 2
    quadrature: str = "simpson"
    D: float = 0.1
    eps: float = 0.01
    offset: int = 0


#: One line per estimator, for the help texts.
ESTIMATOR_HELP = {
    "oe": "windowed output error: the linear default, robust to sensor noise",
    "arx": "the paper's ARX fit with fading memory, eqs. (4)-(5)",
    "modulating": "modulating functions, eqs. (7)-(9): the Duffing default",
    "ekf": "extended Kalman filter on state and parameters (filterpy): the baseline",
    "pll": "phase-locked loop with amplitude control: the instrument makers' baseline",
}


def _estimator_help(table: dict) -> str:
    """The ``--estimator`` help: each estimator with its line and the loops
    that run it (the first is a loop's default)."""
    names = dict.fromkeys(e for v in table.values() for e in v)
    return "; ".join(f"{e}: {ESTIMATOR_HELP[e]}" for e in names
                     if e in ESTIMATOR_HELP) + " (default: the loop's first)"


class _Help(argparse.RawDescriptionHelpFormatter):
    """Defaults shown (where there is one to show), examples kept as written."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" not in text and action.default not in (None, False, [])
                and action.default is not argparse.SUPPRESS and action.option_strings):
            text += " (default: %(default)s)"
        return text


def _command(sub, name: str, text: str, example: str):
    return sub.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".",
                          epilog="example:\n  " + example, formatter_class=_Help)


def _build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = _Parser(prog="rtcontrol", description="Resonance tracking by adaptive control: "
                "keep a vibrating system at resonance and measure its parameters.",
                epilog="'rtcontrol COMMAND --help' for a command's options; "
                "'rtcontrol settings linear' for the --set names.")
    p.add_argument("--version", action="version", version=f"rtcontrol {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    run = _command(sub, "run", "simulate a resonance-tracking loop",
                   "rtcontrol run linear --estimator arx --noise 2e-9 --plot linear.png")
    run.add_argument("model", choices=list(RUN_ESTIMATORS))
    run.add_argument("--estimator", default=None, help=_estimator_help(RUN_ESTIMATORS),
                     choices=sorted({e for v in RUN_ESTIMATORS.values() for e in v}))
    run.add_argument("--noise", type=float, default=0.0, metavar="SIGMA",
                     help="std. dev. of Gaussian sensor noise on y, in y's units")
    run.add_argument("--seed", type=int, default=None, metavar="N",
                     help="seed of the sensor noise (default: a fresh one)")
    run.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     dest="settings", help="scenario or tuning setting (table names)")
    run.add_argument("--out", metavar="FILE.csv")
    run.add_argument("--se", action="store_true",
                     help="add the standard errors of the raw estimates to the CSV "
                          "(last columns: m_se,d_se,c_se,w0_se[,offset_se] or a2_se,a3_se; "
                          "twomass: "
                          "every extra column after the contract's)")
    run.add_argument("--plot", metavar="FILE.png")
    run.add_argument("--quiet", action="store_true", help="no summary, no progress")
    run.add_argument("--engine", default="auto",
                     choices=list(ENGINES),
                     help="simulator: python-control, or the compiled driver "
                     "(linear oe, arx and pll, Duffing modulating, two-mass oe loops; "
                     "auto: fast where it applies; same results)")

    cmp = _command(sub, "compare", "compare every estimator in the same loop",
                   "rtcontrol compare linear --noise 0 --noise 2e-9 --plot compare.png")
    cmp.add_argument("model", choices=_loops("compare"))
    cmp.add_argument("--noise", type=float, action="append", default=None,
                     metavar="SIGMA", help="noise level (repeat for several)")
    cmp.add_argument("--seeds", type=int, default=5, metavar="N")
    cmp.add_argument("--workers", type=int, default=1, metavar="N",
                     help="local worker processes (default 1: this process)")
    cmp.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     dest="settings")
    cmp.add_argument("--out", metavar="FILE.csv")
    cmp.add_argument("--plot", metavar="FILE.png")
    cmp.add_argument("--quiet", action="store_true")

    ana = _command(sub, "analyze", "analyse the observer: poles, noise gain, Bode plots",
                   "rtcontrol analyze observer linear --set obs_ratio=0.5 --plot obs.png")
    ana.add_argument("what", choices=["observer"])
    ana.add_argument("model", choices=_loops("analyze"))
    ana.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     dest="settings")
    ana.add_argument("--plot", metavar="FILE.png")

    trk = _command(sub, "track", "the loop without its plant: sensed positions on "
                   "stdin, forces on stdout, one sample per line (twomass: y1 y2 in, "
                   "u1 u2 out)",
                   "my_daq | rtcontrol track linear --log log.csv --checkpoint ck.json")
    trk.add_argument("model", choices=_loops("track"))
    trk.add_argument("--estimator", default=None, help=_estimator_help(RUN_ESTIMATORS),
                     choices=sorted({e for v in RUN_ESTIMATORS.values() for e in v}))
    trk.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     dest="settings", help="scenario or tuning setting (table names)")
    trk.add_argument("--log", metavar="FILE.csv", dest="out",
                     help="write the Tracker's rows at the end of input")
    trk.add_argument("--checkpoint", metavar="FILE.json",
                     help="write the Tracker's state at the end of input")
    trk.add_argument("--resume", metavar="FILE.json",
                     help="start from a checkpoint (its loop and settings; "
                     "--estimator and --set must not be given)")

    for name, text, example in (
            ("sweep", "run a loop over a grid of settings, noises, seeds",
             'rtcontrol sweep linear --grid "N_exc=25;50" --noise "0;2e-9" --out s.csv'),
            ("tune", "auto-tune settings for the fastest settling",
             'rtcontrol tune linear --knob "obs_ratio=0.05;2" --budget 40 --out t.csv')):
        sw = _command(sub, name, text, example)
        sw.add_argument("model", choices=_loops(name))
        if name == "sweep":
            sw.add_argument("--grid", action="append", default=[],
                            metavar='"NAME=V1;V2;..."', help="one axis of the grid")
            sw.add_argument("--noise", action="append", default=None,
                            metavar="SIGMA[;SIGMA...]")
        else:
            sw.add_argument("--knob", action="append", default=[],
                            metavar='"NAME=LOW;HIGH"', help="a setting to tune")
            sw.add_argument("--noise", type=float, default=0.0, metavar="SIGMA")
            sw.add_argument("--budget", type=int, default=60, metavar="N")
            sw.add_argument("--objective", choices=["settle1", "settle5"],
                            default="settle1")
            sw.add_argument("--steady", type=float, default=None, metavar="SECONDS")
            sw.add_argument("--method", choices=["tpe", "de", "random"], default="tpe")
        sw.add_argument("--seeds", type=int, default=5, metavar="N",
                        help="seeds 1..N" + ("" if name == "sweep" else
                                             "; reported on N+1..2N"))
        sw.add_argument("--estimator", default=None, help=_estimator_help(RUN_ESTIMATORS))
        sw.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        dest="settings")
        where = sw.add_mutually_exclusive_group()
        where.add_argument("--workers", type=int, default=None, metavar="N")
        where.add_argument("--scheduler", metavar="ADDRESS")
        sw.add_argument("--out", metavar="FILE", required=name == "sweep")
        sw.add_argument("--plot", metavar="FILE.png")
        sw.add_argument("--quiet", action="store_true")

    est = _command(sub, "estimate", "estimate parameters from a recording",
                   'rtcontrol estimate --model "m*ddx + d*dx + c*x = u" --batch --data '
                   'rec.csv')
    est.add_argument("model", nargs="?", choices=list(ESTIMATE_ESTIMATORS))
    est.add_argument("--model", dest="model_text", metavar='"EQUATION"',
                     help='user model, e.g. "m*ddx + d*dx + k1*x + k3*x^3 + p0 = u"')
    est.add_argument("--estimator", default=None,
                     help=_estimator_help(ESTIMATE_ESTIMATORS),
                     choices=sorted({e for v in ESTIMATE_ESTIMATORS.values()
                                     for e in v}))
    est.add_argument("--data", required=True, action="append", metavar="FILE",
                     help="the recording (with --model, several: one fit)")
    est.add_argument("--columns", metavar="T,U,Y", help="columns / .mat variables")
    est.add_argument("--fs", type=float, metavar="HZ", help="sample rate (no t column)")
    est.add_argument("--batch", action="store_true", help="one estimate from all data")
    est.add_argument("--refine", action="store_true",
                     help="refine the batch estimate by its simulation error "
                          "(output error; implies --batch)")
    est.add_argument("--validate", metavar="FILE2", action="append",
                     help="validate on another recording (may be repeated)")
    est.add_argument("--input", choices=["interpolate", "zoh"], default=None)
    est.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     dest="settings")
    est.add_argument("--out", metavar="OUT.csv")
    est.add_argument("--se", action="store_true",
                     help="add the standard errors of the estimates (last columns)")
    est.add_argument("--plot", metavar="FILE.png")

    st = _command(sub, "settings", "list a loop's settings (the --set names) with their "
                  "defaults and meaning", "rtcontrol settings linear")
    st.add_argument("model", choices=list(LOOPS))
    return p


def _settings(args) -> int:
    from ._settings import default_text, describe

    rows = [(n, default_text(d), u, a, m)
            for n, d, u, a, m in describe(LOOPS[args.model].scenario_class)]
    widths = [min(cap, max(len(r[i]) for r in rows))
              for i, cap in enumerate((14, 20, 16, 30))]
    head = ("setting", "default", "unit", "allowed", "meaning")
    for row in (head, *rows):
        print("  ".join(f"{v:<{w}}" for v, w in zip(row, widths)) + "  " + row[4])
    return 0


@dataclasses.dataclass(frozen=True)
class RecordingSettings:
    """``--set`` names of ``estimate --model``; other names are known values."""

    M: int | None = None
    n_w: int = 5
    weights: str = "smooth"
    quadrature: str = "trapezoid"
    N_rts: int = 1
    r: float = 0.8
    segment: int | None = None


def _check_writable(flag: str, path: str) -> None:
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path) or not os.path.isdir(folder) or not os.access(
            folder, os.W_OK):
        raise UsageError(f"--{flag} must be a file in a writable directory; got "
                         f"--{flag}={path!r}")


def _check_outputs(args) -> None:
    """Refuse unwritable --out / --plot paths and unknown plot formats before
    anything runs (so that a refusal writes no file): an empty path, an
    output that is one of the inputs, a folder that is not writable."""
    inputs = {os.path.realpath(p) for p in _inputs(args)}
    written = [(f, getattr(args, f, None)) for f in ("out", "plot", "checkpoint")]
    for flag, path in written:
        if path is None:
            continue
        name = "log" if args.command == "track" and flag == "out" else flag
        if not str(path).strip():
            raise UsageError(f"--{name} must name a file; got --{name}=''")
        resumed = flag == "checkpoint" and os.path.realpath(path) == os.path.realpath(
            getattr(args, "resume", None) or "")  # resume and checkpoint one file
        if os.path.realpath(path) in inputs and not resumed:
            raise UsageError(f"--{name} must not be an input file (it would be "
                             f"overwritten); got --{name}={path!r}")
        _check_writable(name, path)
    paths = [os.path.realpath(p) for _, p in written if p]
    if len(set(paths)) != len(paths):
        raise UsageError("the output files must differ; got "
                         + ", ".join(f"--{f}={p!r}" for f, p in written if p))
    if getattr(args, "plot", None):
        from matplotlib.backend_bases import FigureCanvasBase
        formats = sorted(FigureCanvasBase.get_supported_filetypes())
        ext = os.path.splitext(args.plot)[1].lstrip(".").lower()
        if ext not in formats:
            raise UsageError(f"--plot format must be one of {', '.join(formats)} (the "
                             f"file's extension); got --plot={args.plot!r}")


def _inputs(args) -> list:
    """The files a command reads (--data, --validate, --resume)."""
    out = []
    for flag in ("data", "validate", "resume"):
        value = getattr(args, flag, None)
        out += value if isinstance(value, list) else [value] if value else []
    return out


def _estimator(model: str, estimator, table: dict) -> str:
    allowed = table[model]
    if estimator is None:
        return allowed[0]
    if estimator not in allowed:
        raise UsageError(
            f"estimator {estimator!r} does not apply to the {model} model; "
            f"use one of {', '.join(allowed)}")
    return estimator


def _run(args) -> int:
    estimator = _estimator(args.model, args.estimator, RUN_ESTIMATORS)
    cls = LOOPS[args.model].scenario_class
    scenario = cls(**parse_settings(args.settings, cls))
    if args.se and hasattr(scenario, "online_se"):  # the estimators compute them
        scenario = scenario.replace(se=1)
    from .loops.compiled import simulate_run
    result = simulate_run(scenario, estimator=estimator, engine=args.engine,
                          noise=args.noise, seed=args.seed,
                          progress=None if not args.quiet else False)
    if args.out:
        result.to_csv(args.out, se=args.se)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        _save_figure(result.plot(), args.plot)
    if not args.quiet:
        head = f"rtcontrol run {args.model} --estimator {result.estimator}: "
        print(head + result.summary())
        for path in (args.out, args.plot):
            if path:
                print(f"  wrote {path}")
    return 0


class _Stop(Exception):
    """A signal arrived while `track` waited for its next line."""


def _read_sample(text: str, channels: int) -> tuple:
    """The sensed positions of one input line: one number, or for two
    channels two separated by commas or whitespace; a field that is not a
    finite number (or is missing) is NaN, a lost sample of that channel. A
    line with more fields than channels is lost on every channel."""
    if channels == 1:
        fields = [text]
    else:
        fields = [f.strip() for f in text.split(",")] if "," in text else text.split()
    if len(fields) > channels:
        return (float("nan"),) * channels
    values = []
    for i in range(channels):
        try:
            values.append(float(fields[i]))
        except (IndexError, ValueError):
            values.append(float("nan"))
    return tuple(values)


def _track(args) -> int:
    """One sensed position per line on stdin -> one force per line on stdout
    (the two-mass loop: y1 y2 in, u1 u2 out, space-separated).

    Flushed per sample. A line that is not a finite number is a lost sample
    (reported on stderr, rate-limited: `rtcontrol.reporter.Reporter`; the
    force continues); with two channels each is lost on its own. A fault the
    loop's health block raises (a stuck sensor, an amplitude collapse, a
    distortion: `rtcontrol.blocks.health`) is reported the same way where it
    starts or changes. End of input, or a reader that closed stdout, writes
    the log (17 significant digits) and the checkpoint and exits 0; SIGINT or
    SIGTERM finishes the sample in hand, writes them too, says so in one line
    and exits 130 or 143.
    """
    import json
    import signal

    from .loops.tracker import Tracker
    from .blocks.health import fault_text
    from .reporter import Reporter

    if args.checkpoint:
        _check_writable("checkpoint", args.checkpoint)
    if args.resume:
        if args.estimator or args.settings:
            raise UsageError("--resume takes the loop's estimator and settings from "
                             "the checkpoint; do not give --estimator or --set")
        try:
            with open(args.resume, encoding="utf-8") as f:
                state = json.load(f)
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            why = "nested too deep" if isinstance(exc, RecursionError) else exc
            raise UsageError(f"--resume must be a checkpoint (JSON); got "
                             f"--resume={args.resume!r}: {why}") from None
        try:
            tr = Tracker.restore(state)
        except ValueError as exc:
            raise UsageError(f"--resume={args.resume!r}: {exc}") from None
        if tr.kind.name != args.model:
            raise UsageError(f"--resume holds a {tr.kind.name} loop; got model "
                             f"{args.model!r}")
    else:
        estimator = _estimator(args.model, args.estimator, RUN_ESTIMATORS)
        cls = LOOPS[args.model].scenario_class
        tr = Tracker(cls(**parse_settings(args.settings, cls)), estimator=estimator)
    rows = [] if args.out else None
    out, report = sys.stdout, Reporter(sys.stderr)
    stop = {"signal": None, "reading": False}

    def on_signal(signum, frame):
        stop["signal"] = signum
        if stop["reading"]:  # waiting for a line: stop now
            raise _Stop

    handlers = {sig: signal.signal(sig, on_signal)
                for sig in (signal.SIGINT, signal.SIGTERM)}
    n, previous_fault = 0, 0
    try:
        while stop["signal"] is None:
            stop["reading"] = True
            try:
                line = sys.stdin.readline()
            except _Stop:
                break
            finally:
                stop["reading"] = False
            if not line:
                break
            n += 1
            text = line.strip()
            ys = _read_sample(text, len(tr.channels))
            for c, y in zip(tr.channels, ys):
                if not np.isfinite(y):
                    which = f"channel {c} " if c else ""
                    report.report("lost-sample", f"line {n}: lost sample {which}"
                                  f"({text[:40]!r} gives no finite number there)")
            u = tr.step(ys if len(ys) > 1 else ys[0])
            fault = int(tr.fault)
            if fault != previous_fault:
                if fault:
                    report.report("fault", f"line {n}: fault {fault} ({fault_text(fault)})")
                previous_fault = fault
            try:
                out.write(" ".join(f"{v:.17g}" for v in np.atleast_1d(u)) + "\n")
                out.flush()
            except BrokenPipeError:  # the reader is gone: end as at end of input
                _silence_stdout()
                break
            if rows is not None:
                rows.append(list(tr.row.values()))
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)
    report.close()
    if rows is not None:
        with _atomic(args.out) as f:
            f.write(",".join(tr.columns) + "\n")
            for r in rows:
                f.write(",".join(f"{v:.17g}" for v in r) + "\n")
    if args.checkpoint:
        with _atomic(args.checkpoint) as f:
            json.dump(tr.checkpoint(), f)
    if stop["signal"] is not None:
        name = signal.Signals(stop["signal"]).name
        wrote = [p for p in (args.out, args.checkpoint) if p]
        sys.stderr.write(f"rtcontrol track: stopped by {name} after {tr.k} samples"
                         + (f"; wrote {', '.join(wrote)}" if wrote else "") + "\n")
        return 128 + stop["signal"]
    return 0


def _silence_stdout() -> None:
    """After a reader closed stdout: point it at /dev/null, so that the
    interpreter's own flush at exit does not fail again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def _atomic(path, **kwargs):
    """`rtcontrol.io.atomic_write`: the file appears whole or not at all."""
    from .io import atomic_write

    return atomic_write(path, **kwargs)


def _save_figure(cplt, path) -> None:
    """The figure of `cplt` (a `control.ControlPlot`) written to `path` in the
    format its extension names, whole or not at all."""
    with _atomic(path, mode="wb") as f:
        cplt.figure.savefig(f, dpi=120, format=os.path.splitext(path)[1][1:].lower())


def _compare(args) -> int:
    from .studies.comparison import compare

    cls = LOOPS[args.model].scenario_class
    scenario = cls(**parse_settings(args.settings, cls))
    noises = tuple(args.noise) if args.noise else (0.0,)
    result = compare(args.model, noises=noises, seeds=args.seeds, scenario=scenario,
                     progress=None if not args.quiet else False, workers=args.workers)
    if args.out:
        result.to_csv(args.out)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        _save_figure(result.plot(), args.plot)
    if not args.quiet:
        print(result.table())
    for line in result.unsettled():  # a figure the user should not trust
        print(f"note: {line}", file=sys.stderr)
    return 0


def _values(flag: str, item: str, cls) -> tuple:
    """``NAME=V1;V2;...`` -> (name, [values]) typed as the setting."""
    name, sep, text = item.partition("=")
    name = name.strip()
    if not sep or not text.strip():
        raise UsageError(f"--{flag} takes NAME=V1;V2;...; got {item!r}")
    if name == "estimator":
        return name, [v.strip() for v in text.split(";")]
    kinds = _field_types(cls)
    if name not in kinds:
        raise UsageError(f"unknown setting {name!r}; known settings are "
                         f"{', '.join(kinds)}")
    values = [_convert(name, v.strip(), kinds[name], flag) for v in text.split(";")]
    if flag == "grid":
        twice = [v for i, v in enumerate(values) if v in values[:i]]
        if twice:
            raise UsageError(f"--grid {name} holds {twice[0]!r} twice; got {item!r}")
    return name, values


class _Dask:
    """The executor of ``--scheduler``: a client of ADDRESS, or of a
    LocalCluster for ``local``."""

    def __init__(self, address: str):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise UsageError("--scheduler needs dask.distributed: pip install "
                             "'rtcontrol[dask]'") from None
        self.cluster = None
        if address == "local":
            self.cluster = LocalCluster(n_workers=os.cpu_count() or 1,
                                        threads_per_worker=1, processes=True,
                                        dashboard_address=":0")
            address = self.cluster
        self.client = Client(address)

    def __enter__(self):
        return self.client.get_executor()

    def __exit__(self, *exc):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _where(args):
    import contextlib

    if args.scheduler:
        return _Dask(args.scheduler)
    return contextlib.nullcontext(None)


def _study(args):
    """Estimator, scenario class and base scenario of `sweep` / `tune`."""
    estimator = _estimator(args.model, args.estimator, RUN_ESTIMATORS)
    cls = LOOPS[args.model].scenario_class
    return estimator, cls, cls(**parse_settings(args.settings, cls))


def _finish_study(args, result, lines) -> int:
    """Write the plot of a sweep / tuning and print its summary lines."""
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        _save_figure(result.plot(), args.plot)
    if not args.quiet:
        print("\n".join(lines))
    return 0


def _sweep(args) -> int:
    from .studies.sweeps import sweep

    estimator, cls, scenario = _study(args)
    grid = {}
    for item in args.grid:
        name, values = _values("grid", item, cls)
        if name in grid:
            raise UsageError(f"--grid {name} given twice; give its values once, "
                             f"separated by ';'")
        grid[name] = values
    noises = []
    for item in args.noise or ["0"]:
        for v in item.split(";"):
            try:
                noises.append(float(v))
            except ValueError:
                raise UsageError(f"--noise must be numbers separated by ';'; got "
                                 f"--noise={item!r}") from None
    with _where(args) as executor:
        result = sweep(args.model, grid, noises=noises, seeds=args.seeds,
                       scenario=scenario, estimator=estimator, executor=executor,
                       workers=args.workers, out=args.out,
                       progress=None if not args.quiet else False)
    for line in result.unsettled():  # a figure the user should not trust
        print(f"note: {line}", file=sys.stderr)
    return _finish_study(args, result, [
        result.table(), f"  wrote {args.out}" + (f", {args.plot}" if args.plot else "")])


def _tune(args) -> int:
    from .studies.autotune import autotune

    estimator, cls, scenario = _study(args)
    knobs = {}
    for item in args.knob:
        name, values = _values("knob", item, cls)
        if len(values) != 2 or not all(isinstance(v, (int, float)) for v in values):
            raise UsageError(f"--knob takes NAME=LOW;HIGH (two numbers); got {item!r}")
        if name in knobs:
            raise UsageError(f"--knob {name} given twice; got {item!r}")
        knobs[name] = tuple(values)
    from ._validation import MAX_SEEDS, check_integer

    n = check_integer("seeds", args.seeds, 1, MAX_SEEDS, "seeds per study")
    with _where(args) as executor:
        result = autotune(scenario, knobs or None, objective=args.objective,
                          noise=args.noise, seeds=range(1, n + 1),
                          report_seeds=range(n + 1, 2 * n + 1), budget=args.budget,
                          estimator=estimator, method=args.method, steady=args.steady,
                          executor=executor, workers=args.workers,
                          progress=None if not args.quiet else False)
    if args.out:
        result.to_csv(args.out)
    return _finish_study(args, result, [
        f"rtcontrol tune {args.model}: {result.evaluations} candidates on seeds "
        f"1-{n}, {result.wall_s:.0f} s; report on seeds {n + 1}-{2 * n}",
        result.table(),
        "  best: " + " ".join(f"--set {k}={v!r}" for k, v in result.best.items())])


def _analyze(args) -> int:
    from .design.observer_tuning import observer_report

    cls = LOOPS[args.model].scenario_class
    s = cls(**parse_settings(args.settings, cls))
    r = observer_report(s)
    pc, pd = r["poly_continuous"], r["poly_discrete"]
    cont = ", ".join(f"{p:.6g}" for p in r["poles_continuous"].real)
    disc = ", ".join(f"{p:.8g}" for p in r["poles_discrete"].real)
    print(f"observer of the {r['model']} model (m={r['m']:g}, d={r['d']:g}, "
          f"c={r['c']:g}): delta_obs = {r['delta_obs']:.6g} ({r['rule']}), "
          f"omega_0 = {r['omega_0']:.6g}")
    print(f"  continuous poles: {cont}  (s^2 + {pc[1]:.6g} s + {pc[2]:.6g})")
    print(f"  discrete poles (dt={s.dt:g}): {disc}  (z^2 + {pd[1]:.8g} z + "
          f"{pd[2]:.8g}; exp(-delta_obs dt) = {np.exp(-r['delta_obs'] * s.dt):.8g})")
    s1, s2 = r["gain_continuous"]
    print(f"  continuous gain s1 = {s1:.6g}, s2 = {s2:.6g}")
    print(f"  noise gain (H2 norm y -> vhat, discrete): {r['noise_gain']:.6g}")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        from .plotting import plot_observer
        _save_figure(plot_observer(r["m"], r["d"], r["c"], r["delta_obs"], s.dt),
                     args.plot)
        print(f"  wrote {args.plot}")
    return 0


def _estimate_model(args) -> int:
    from .design.identification import auto_window, batch_estimate, validate
    from .design.refine import refine
    from .io import load_recording
    from .model_parser import names_in, parse_model

    names = [f.name for f in dataclasses.fields(RecordingSettings)]
    if args.estimator is not None:
        raise UsageError("--estimator goes with the built-in models; --model always "
                         "uses the modulating-function estimator")
    batch = args.batch or args.refine or args.validate is not None
    if args.plot and not batch:
        raise UsageError("--plot shows the validation of a batch estimate: add --batch")
    mine = [i for i in args.settings if i.partition("=")[0].strip() in names]
    known = {}
    for item in args.settings:
        if item in mine:
            continue
        name, sep, text = item.partition("=")
        try:
            known[name.strip()] = float(text)
        except ValueError:
            raise UsageError(f"--set {name.strip()} must be a number (a known "
                             f"coefficient); got {item!r}") from None
    s = RecordingSettings(**parse_settings(mine, RecordingSettings))
    model = parse_model(args.model_text, known=known or None)
    written = set(names_in(args.model_text))
    clash = sorted(written & set(names))
    if clash:
        raise UsageError(f"{clash[0]!r} is both a setting of estimate --model and a "
                         "coefficient name in the model; rename the coefficient")
    given = {i.partition("=")[0].strip() for i in mine}
    if batch and given & {"N_rts", "r"}:
        raise UsageError("N_rts and r set the sliding estimate; --batch uses every "
                         "window once")
    if "segment" in given and not args.refine:
        raise UsageError("segment sets the refinement's segments: add --refine")
    if s.segment is not None:
        from ._validation import check_integer
        check_integer("segment", s.segment, 16)
    if len(args.data) > 1 and not batch:
        raise UsageError(f"{len(args.data)} --data recordings are fitted together by "
                         "one batch estimate: add --batch")
    unused = sorted(set(known) - written)
    if unused:
        raise UsageError(f"unknown setting {unused[0]!r}: neither a setting "
                         f"({', '.join(names)}) nor a name in the model")
    simulated = any(term.order == 2 for term in model.terms)
    if batch and not simulated and (args.validate or args.plot or args.refine):
        raise UsageError("--refine, --validate and --plot need a model with a ddx term")
    input_mode = args.input or "interpolate"
    recs = [_informative(load_recording(f, columns=args.columns, fs=args.fs), f)
            for f in args.data]
    others = [(f, load_recording(f, columns=args.columns, fs=args.fs))
              for f in args.validate or []]  # fail early on a bad file
    if not batch:
        return _estimate_sliding(args, model, recs[0], s, input_mode)
    t, u, y = ([r[k] for r in recs] for k in ("t", "u", "y"))
    M = s.M if s.M is not None else auto_window(t[0], y[0])
    est = batch_estimate(model, t, u, y, M=M, n_w=s.n_w, weights=s.weights,
                         quadrature=s.quadrature, input=input_mode)
    fits = [("equation-error fit (modulating functions)", est)]
    if args.refine:
        fits.append(("refined by simulation error", refine(
            model, t, u, y, start=est, segment=s.segment, input=input_mode)))
    for label, e in fits:
        if args.refine:
            print(label + ":")
        print(e.table())
    final = fits[-1][1]
    if args.out:
        import csv
        with _atomic(args.out, newline="") as f:
            w = csv.writer(f)
            w.writerow(["name", "value", "stderr"])
            for n in model.unknowns:
                w.writerow([n, repr(final.params_[n]), repr(final.stderr_[n])])
    if not simulated:
        print("no ddx term: the model is not simulated (no validation)")
        return 0
    checks = [(f"data recording {f!r}" if len(recs) > 1 else "data recording", r)
              for f, r in zip(args.data, recs)]
    checks += [(f"validation recording {f!r}" if len(others) > 1
                else "validation recording", r) for f, r in others]
    shown = []  # (recording, simulation of the final fit) per recording
    for label, rec in checks:
        vals = []
        for _, e in fits:
            theta = [e.params_[n] for n in model.unknowns]
            with np.errstate(all="ignore"):
                vals.append(validate(model, theta, rec["t"], rec["u"], rec["y"],
                                     input=input_mode))
        shown.append((rec, vals[-1]))
        print(f"simulated on the {label}: "
              + _rms_text(vals, rec["t"], bool(args.refine)))
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        from .plotting import plot_validation
        rec, val = shown[len(recs)] if others else shown[0]
        what = "validation" if others else "data"
        _save_figure(plot_validation(rec["t"], rec["y"], val["x_sim"],
                                     title=f"{args.model_text} ({what} recording)"),
                     args.plot)
    return 0


def _rms_text(vals, t, refined: bool) -> str:
    """The simulation RMS of each fit on one recording, and the refinement's
    gain (the equation-error fit's RMS over the refined one's)."""
    out = []
    for val in vals:
        if not np.all(np.isfinite(val["x_sim"])):
            first = int(np.flatnonzero(~np.isfinite(val["x_sim"]))[0])
            out.append(f"diverges at t={t[first]:.6g}")
        else:
            out.append(f"RMS error {val['rms']:.4g} = {100 * val['rel_rms']:.3g} % of "
                       "RMS(y)")
    if not refined:
        return out[0]
    text = f"equation-error fit {out[0]}; refined {out[1]}"
    if all(math.isfinite(v["rms"]) for v in vals) and vals[1]["rms"] > 0:
        text += f" (the refinement's gain: {vals[0]['rms'] / vals[1]['rms']:.3g}x)"
    return text


def _estimate_sliding(args, model, data, s, input_mode) -> int:
    """``estimate --model`` without --batch: the sliding estimate's columns."""
    from .estimators.modulating import estimate_modulating
    from .design.identification import auto_window
    from .io import write_columns

    t, u, y = data["t"], data["u"], data["y"]
    M = s.M if s.M is not None else auto_window(t, y)
    est = estimate_modulating(model, t, u, y, M=M, N_rts=s.N_rts, r=s.r,
                              n_w=s.n_w, quadrature=s.quadrature, input=input_mode,
                              weights=s.weights)
    if args.out:
        write_columns(args.out, {k: est[k] for k in ["t"] + [
            c for c in est if c.endswith("_hat")] + _se_columns(args, est)})
    last = {k: v[np.isfinite(v)][-1] if np.isfinite(v).any() else np.nan
            for k, v in est.items() if k.endswith("_hat")}
    print("last sliding estimate: "
          + ", ".join(f"{k} {v:.6g}" for k, v in last.items()))
    return 0


def _estimate(args) -> int:
    if args.model_text is not None:
        if args.model is not None:
            raise UsageError("give either a built-in model (linear, duffing, "
                             "vanderpol) or --model, not both")
        return _estimate_model(args)
    if args.model is None:
        raise UsageError("estimate needs a model: linear, duffing, vanderpol, "
                         'or --model "EQUATION"')
    for flag in ("batch", "refine", "validate", "columns", "fs", "plot", "input"):
        if getattr(args, flag) not in (None, False):
            raise UsageError(f"--{flag} goes with --model; the built-in models read "
                             "t,u,y with the input held over each sample")
    if len(args.data) > 1:
        raise UsageError(f"--data is one recording for a built-in model; got "
                         f"{len(args.data)} (several are fitted together with "
                         "--model ... --batch)")
    args.data = args.data[0]
    if args.out is None:
        raise UsageError("estimate with a built-in model needs --out OUT.csv")
    return _estimate_builtin(args)


def _informative(data: dict, path: str) -> dict:
    """`data` (t, u, y); raise UsageError if it cannot identify a model driven
    by u: y constant (a stuck sensor) or u zero everywhere (u fixes the
    model's scale)."""
    if np.ptp(data["y"]) == 0:
        raise UsageError(f"--data={path!r}: y is constant ({data['y'][0]:g}: a stuck "
                         "sensor?); a record without motion identifies nothing")
    if not np.any(data["u"]):
        raise UsageError(f"--data={path!r}: u is zero everywhere; the force fixes "
                         "the model's scale, so nothing is identified")
    return data


def _offline_arx(args) -> tuple:
    """(record, estimates) of ``estimate --estimator arx`` (eqs. (4)-(5))."""
    from .estimators.arx import estimate_linear
    from .estimators._fading import window_rows
    from .io import read_recording
    from .loops.scenarios import LinearScenario

    names = ("r", "tau", "conversion")
    settings = parse_settings(args.settings, LinearScenario, allowed=names)
    defaults = LinearScenario()
    kw = {k: settings.get(k, getattr(defaults, k)) for k in names}
    data = _informative(read_recording(args.data, ("t", "u", "y")), args.data)
    with np.errstate(over="ignore"):  # a huge sample: rows read NaN, valid 0
        est = estimate_linear(data["t"], data["u"], data["y"], **kw)
    return data, est, window_rows(kw["r"], kw["tau"]) + 2


def _offline_oe(args) -> tuple:
    """(record, estimates) of ``estimate --estimator oe`` (windowed output error)."""
    from .estimators.output_error import estimate_output_error
    from .io import read_recording
    from .loops.scenarios import LinearScenario

    names = ("L", "L_max", "mu", "kappa", "m_nom", "d_nom", "c_nom", "trust_ratio")
    sc = LinearScenario(**parse_settings(args.settings, LinearScenario, allowed=names))
    nom = sc.nominal
    data = _informative(read_recording(args.data, ("t", "u", "y")), args.data)
    return data, estimate_output_error(data["t"], data["u"], data["y"],
                                       nominal=(nom["m"], nom["d"], nom["c"]), L=sc.L,
                                       L_max=sc.L_max, mu=sc.mu, kappa=sc.kappa,
                                       ratio=sc.trust_ratio), sc.oe_window


def _offline_modulating(args) -> tuple:
    """(record, estimates) of ``estimate --estimator modulating`` (eqs. (7)-(9))
    on the model's equation of `ESTIMATE_MODELS`."""
    from .estimators.modulating import estimate_modulating
    from .io import read_recording
    from .loops.registry import resolve

    ref, *model_names = ESTIMATE_MODELS[args.model][1]
    allowed = ["M", "N_rts", "r", "n_w", "quadrature", "offset", *model_names]
    s = ModulatingSettings(**parse_settings(args.settings, ModulatingSettings,
                                            allowed=allowed))
    if s.offset not in (0, 1):
        raise ValueError(f"offset must be 0 or 1; got offset={s.offset!r}")
    model = resolve(ref)(*(getattr(s, k) for k in model_names), offset=bool(s.offset))
    data = _informative(read_recording(args.data, ("t", "u", "y")), args.data)
    return data, estimate_modulating(model, data["t"], data["u"], data["y"], M=s.M,
                                     N_rts=s.N_rts, r=s.r, n_w=s.n_w,
                                     quadrature=s.quadrature), s.M * s.N_rts


#: The offline fit of each estimator of ``estimate`` (single-channel models):
#: (record, estimates, the samples one row's estimate reads).
OFFLINE_FITS = {"arx": _offline_arx, "oe": _offline_oe, "modulating": _offline_modulating}


def _estimate_builtin(args) -> int:
    from .blocks.gate import frozen_windows
    from .io import write_columns

    estimator = _estimator(args.model, args.estimator, ESTIMATE_ESTIMATORS)
    if not ESTIMATE_MODELS[args.model][1]:  # no single-channel model: two-mass
        return _estimate_twomass(args, estimator)
    data, est, window = OFFLINE_FITS[estimator](args)
    # a frozen sensor (the loop's gate's test): a window holding a run of equal
    # samples is not valid
    est["valid"] = np.where(frozen_windows(data["y"], window), 0.0, est["valid"])
    if not np.any(np.asarray(est["valid"]) == 1):
        raise UsageError(f"no window of --data={args.data!r} identifies the model "
                         "(valid is 0 on every row): record more samples, or a "
                         "richer input")
    cols = ["t"] + [k for k in est if k.endswith("_hat")]
    table = {k: est[k] for k in cols}
    if ESTIMATE_MODELS[args.model][2]:  # last: scripts read the columns before it by place
        table["valid"] = (est["valid"] == 1).astype(float)  # 0 before the window
    table.update({k: est[k] for k in _se_columns(args, est)})
    write_columns(args.out, table)
    return 0


@dataclasses.dataclass(frozen=True)
class TwoMassEstimateSettings:
    """``--set`` names of ``estimate twomass``: window `L` in samples, an
    estimate every `every` samples (default: every sample for the ARX, every
    25 for the output error), and the output error's Gauss-Newton steps."""

    L: int = 300
    every: int | None = None
    iters: int = 20


def _estimate_twomass(args, estimator: str) -> int:
    """``estimate twomass``: columns t,u1,u2,y1,y2 in; t and the seven
    parameters' estimates out (the two-mass CSV contract). ``oe`` (default):
    the output-error windows, started from the record's low-passed first
    ARX window (`twomass_start`); ``arx``: the ARX windows alone."""
    from .estimators.mimo_arx import estimate_twomass
    from .estimators.mimo_oe import estimate_twomass_oe, twomass_start
    from .io import read_recording, write_columns
    from .mimo import TWOMASS_PARAMETERS

    if args.se:
        raise UsageError("--se: the two-mass estimators give no standard errors yet")
    s = TwoMassEstimateSettings(**parse_settings(args.settings, TwoMassEstimateSettings))
    data = read_recording(args.data, ("t", "u1", "u2", "y1", "y2"))
    u = np.column_stack([data["u1"], data["u2"]])
    y = np.column_stack([data["y1"], data["y2"]])
    if estimator == "arx":
        est = estimate_twomass(data["t"], u, y, L=s.L, every=s.every or 1)
    else:
        start = twomass_start(data["t"], u, y, L=s.L)
        est = estimate_twomass_oe(data["t"], u, y, nominal=start, L=s.L,
                                  every=s.every or 25, iters=s.iters)
    write_columns(args.out, {"t": est["t"],
                             **{f"{p}_hat": est[f"{p}_hat"] for p in TWOMASS_PARAMETERS}})
    return 0


def _se_columns(args, est) -> list:
    """With ``--se``: the estimate's standard-error columns (they come last)."""
    return [k for k in est if k.endswith("_se")] if args.se else []


class _on_sigterm:
    """While a command runs (in the main thread), SIGTERM ends the process at
    once, its half-written outputs removed (`rtcontrol.io.remove_pending`),
    with one line and exit status 143. (Raising from the handler, as Ctrl-C
    does, could land inside a compilation.)"""

    def __enter__(self):
        import signal
        import threading

        self.old = None
        if threading.current_thread() is threading.main_thread():
            def terminated(signum, frame):
                from .io import remove_pending

                remove_pending()
                sys.stderr.write("rtcontrol: stopped by SIGTERM; no output was left "
                                 "half-written\n")
                sys.stderr.flush()
                os._exit(143)

            self.old = signal.signal(signal.SIGTERM, terminated)
        return self

    def __exit__(self, *exc):
        import signal

        if self.old is not None:
            signal.signal(signal.SIGTERM, self.old)
        return False


def main(argv=None) -> int:
    """Run the CLI; return the exit status (2 for bad input)."""
    try:
        args = _build_parser().parse_args(argv)
        _check_outputs(args)
        if args.command is None:  # a bare rtcontrol: what it does and its commands
            _build_parser().print_help()
            return 0
        command = {"run": _run, "compare": _compare, "estimate": _estimate,
                   "analyze": _analyze, "track": _track, "sweep": _sweep,
                   "tune": _tune, "settings": _settings}[args.command]
        # stderr carries the command's own lines only: every result is checked
        # (finite, or refused in one line), so numpy's warnings add nothing
        import warnings

        with warnings.catch_warnings(), np.errstate(all="ignore"), _on_sigterm():
            warnings.simplefilter("ignore", RuntimeWarning)
            return command(args)
    except (UsageError, ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: the writes in progress cleaned up
        print("rtcontrol: stopped by SIGINT; no output was left half-written",
              file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away
        _silence_stdout()
        print("error: standard output was closed by its reader (broken pipe)",
              file=sys.stderr)
        return 1
    except OSError as exc:
        where = f": {exc.filename!r}" if exc.filename is not None else ""
        print(f"error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except SimulationError as exc:  # not bad input: the run itself failed
        print(f"error: {exc}", file=sys.stderr)
        return 1
