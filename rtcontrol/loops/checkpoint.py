"""Checkpoints of a `rtcontrol.loops.tracker.Tracker`: their format and their check.

A checkpoint is a plain JSON object: ``version``, ``loop``, ``estimator``,
``noise``, ``scenario`` (every field of the loop's scenario), ``k`` (samples
taken), ``last`` (the last row's t, y and the sample kernel's outputs),
``states`` (every block's state by block name) and ``checksum``, the SHA-256
of the rest in a canonical form. The checksum detects a file edited or cut
short (corruption, not an adversary: anyone can recompute it).

`check_checkpoint` validates all of it before a Tracker is rebuilt, and
raises ValueError naming the field: the version, the loop and an estimator
it runs, every scenario field (through the scenario's own checks, as
``--set``), ``k`` a non-negative integer, ``last`` of the row's length, every
block state present and of its exact length, and per state slot what it may
hold: NaN only where a block's settings declare it (``lost_slots``: a
window of the sensed position, where NaN is the lost-sample mark, or a
quantity that may be undefined), inf only where they declare that
(``inf_slots``: a standard error no data bound yet), elsewhere a finite
number within the block's declared ``state_bounds``. Older versions
still resume: version 6 (without the Duffing loop's health block, which
version 7 added; `upgrade` inserts it), version 5 (without what version 6
added: the gate's run of equal samples, the health block, the output-error
estimator's slow sensor offset; `upgrade` inserts them, not known yet),
version 4 (no ``se`` setting: its default), version 3 (no checksum either).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from numbers import Integral, Real

from .registry import LOOPS

__all__ = ["CHECKPOINT_VERSION", "KEYS", "check_checkpoint", "checksum", "upgrade"]

#: Version of the checkpoint format (7: the Duffing loop's health block; 6:
#: the gate's stuck test, the health block, the output-error estimator's slow
#: sensor offset; 4: the checksum; 3: without it; all read).
CHECKPOINT_VERSION = 7

#: Scenario settings each version added: an older checkpoint holds no value
#: for them and resumes with their defaults (version 5: ``se``).
ADDED = {5: ("se",)}
#: The keys of a checkpoint, in the order `Tracker.checkpoint` writes them.
KEYS = ("version", "loop", "estimator", "noise", "scenario", "k", "last", "states",
        "checksum")


def checksum(state: dict) -> str:
    """SHA-256 (hex) of `state` without its ``checksum``, as canonical JSON
    (sorted keys, no spaces; floats as Python writes them, which read back
    to the same floats)."""
    body = {k: v for k, v in state.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _fail(field: str, what: str, value=None) -> ValueError:
    shown = "" if value is None else f"; got {field}={_short(value)}"
    return ValueError(f"checkpoint {field} must be {what}{shown}")


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _real(field: str, v, *, nan: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, Real):
        raise _fail(field, "a number", v)
    v = float(v)
    if math.isnan(v) and nan:
        return v
    if not math.isfinite(v):
        raise _fail(field, "finite" + (" or NaN" if nan else ""), v)
    return v


def check_checkpoint(state) -> dict:
    """Validate a checkpoint (see the module) and return it with the
    scenario built: ``{..., 'scenario': <scenario>, 'kind': <LoopKind>}``.

    Raises
    ------
    ValueError
        Naming the first field that is missing, of the wrong type, out of
        range or edited (checksum).
    """
    if not isinstance(state, dict):
        raise ValueError(f"checkpoint must be a JSON object; got {type(state).__name__}")
    version = state.get("version")
    if isinstance(version, bool) or version not in (CHECKPOINT_VERSION, 6, 5, 4, 3):
        raise ValueError(f"checkpoint version must be {CHECKPOINT_VERSION}; "
                         f"got version={_short(version)}")
    keys = KEYS if version >= 4 else KEYS[:-1]  # version 3 had no checksum
    missing = [k for k in keys if k not in state]
    if missing:
        raise ValueError(f"checkpoint misses {', '.join(missing)}")
    extra = sorted(set(state) - set(keys))
    if extra:
        raise ValueError(f"checkpoint has unknown fields {', '.join(map(str, extra))}")
    if version >= 4 and state["checksum"] != checksum(state):
        raise ValueError("checkpoint checksum does not match its contents (the file "
                         "was edited or cut short)")
    loop = state["loop"]
    if not isinstance(loop, str) or loop not in LOOPS or "track" not in LOOPS[loop].commands:
        tracked = [k for k, v in LOOPS.items() if "track" in v.commands]
        raise _fail("loop", f"one of {', '.join(tracked)}", loop)
    kind = LOOPS[loop]
    if not isinstance(state["estimator"], str) or state["estimator"] not in kind.estimators:
        raise _fail("estimator", f"one the {loop} loop runs ({', '.join(kind.estimators)})",
                    state["estimator"])
    noise = _real("noise", state["noise"])
    if noise < 0:
        raise _fail("noise", ">= 0", noise)
    scenario = _scenario(kind, state["scenario"], version)
    k = state["k"]
    if isinstance(k, bool) or not isinstance(k, Integral) or not 0 <= k <= 2 ** 53:
        raise _fail("k", "an integer in [0, 2**53] (samples taken)", k)
    return {**state, "kind": kind, "scenario": scenario, "noise": noise, "k": int(k)}


def _tuples(value):
    """JSON gives lists where a scenario holds tuples (steps): back to tuples."""
    return tuple(map(_tuples, value)) if isinstance(value, list) else value


def _scenario(kind, fields, version: int = CHECKPOINT_VERSION):
    """The scenario of `fields` (every field of the loop's scenario class
    but those added after `version`, checked as ``--set`` checks them)."""
    cls = kind.scenario_class
    if not isinstance(fields, dict):
        raise _fail("scenario", f"an object of the {cls.__name__} fields", fields)
    later = {n for v, added in ADDED.items() if v > version for n in added}
    names = [f.name for f in dataclasses.fields(cls)]
    missing = [n for n in names if n not in fields and n not in later]
    extra = sorted(set(fields) - set(names))
    if missing or extra:
        raise ValueError(f"checkpoint scenario must hold exactly the {cls.__name__} "
                         f"fields; " + ("misses " + ", ".join(missing[:5]) if missing
                                        else "unknown " + ", ".join(extra[:5])))
    try:
        return cls(**{k: _tuples(v) for k, v in fields.items()})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"checkpoint scenario: {exc}") from None


def check_states(states, names, settings, sizes, scenario) -> list:
    """The block states of a checkpoint as lists of floats, each checked
    against its block: present, of its size, and each slot NaN only in the
    block's ``lost_slots``, else finite and within its ``state_bounds``."""
    if not isinstance(states, dict):
        raise _fail("states", "an object of block states", states)
    extra = sorted(set(states) - set(names))
    if extra:
        raise ValueError(f"checkpoint states has unknown blocks {', '.join(extra)}")
    out = []
    for name, size in zip(names, sizes):
        field = f"states.{name}"
        x = states.get(name)
        if not isinstance(x, list) or len(x) != size:
            n = len(x) if isinstance(x, list) else None
            raise _fail(field, f"a list of {size} numbers",
                        f"<{n} values>" if n is not None else x)
        st = settings.get(name)
        labels = st.state_labels() if st is not None else [f"x{i}" for i in range(size)]
        lost = getattr(st, "lost_slots", ())
        unbounded = getattr(st, "inf_slots", ())
        bounds = st.state_bounds(scenario) if hasattr(st, "state_bounds") else {}
        values = []
        for i, (label, v) in enumerate(zip(labels, x)):
            prefix = label.split("[")[0]
            f = f"{field}[{i}] ({label})"
            if prefix in unbounded and isinstance(v, Real) and not isinstance(v, bool) \
                    and math.isinf(v):
                values.append(float(v))  # a standard error no data bound yet
                continue
            v = _real(f, v, nan=prefix in lost)
            lo, hi = bounds.get(prefix, (-math.inf, math.inf))
            if not (math.isnan(v) or lo <= v <= hi):
                raise _fail(f, f"in [{lo:g}, {hi:g}]", v)
            values.append(v)
        out.append(values)
    return out


def check_last(last, size: int, channels: int = 1) -> list:
    """The last row (t, y per channel, the sample's outputs): NaN before the
    first sample (and y where it was lost), else finite; y may be any number."""
    if not isinstance(last, list) or len(last) != size:
        n = len(last) if isinstance(last, list) else None
        raise _fail("last", f"a list of {size} numbers (t, y and the loop's "
                    "sample outputs)", f"<{n} values>" if n is not None else last)
    out = []
    for i, v in enumerate(last):
        if 1 <= i <= channels and isinstance(v, Real) and not isinstance(v, bool):
            out.append(float(v))  # y as it came: a lost one may be inf
        else:
            out.append(_real(f"last[{i}]", v, nan=True))
    return out


def upgrade(ck: dict, tracker) -> dict:
    """`ck` (`check_checkpoint`'s) in this version's layout for `tracker`
    (the Tracker being restored): a checkpoint of version 6 gets the health
    block where the loop has one and the checkpoint not (the Duffing loop's:
    its initial state; ``fault`` 0 in ``last``); one of version 5 or older gets
    what version 6 added, each not known yet: the gate's last sample and its
    run of equal samples per channel (0, 0), the linear loop's health block
    (its initial state), the output-error estimator's slow sensor offset
    (two memory slots after ``n_win``: offset 0, information 0; outputs
    ``offset_hat`` 0, ``offset_se`` unbounded) and, in ``last``, the sample
    outputs ``offset_hat``, ``offset_se``, ``fault`` (0, unbounded, 0).
    Anything not of the old layout is left for `check_states` and
    `check_last` to refuse."""
    from ..estimators._se import SE_UNBOUNDED
    from ..estimators.output_error import N_MEMORY, OESettings

    if ck["version"] >= CHECKPOINT_VERSION or not isinstance(ck["states"], dict):
        return ck
    settings, states = tracker.parts.settings, dict(ck["states"])
    for name in tracker._names:
        x, st = states.get(name), settings.get(name)
        if name == "health" and x is None:
            states[name] = [float(v) for v in st.initial_state(tracker.scenario)]
        elif not isinstance(x, list):
            continue
        elif name == "gate" and len(x) == 2 * len(st.channels):
            states[name] = [v for c in range(len(st.channels))
                            for v in (*x[2 * c:2 * c + 2], 0.0, 0.0)]
        elif isinstance(st, OESettings) and len(x) == st.state_size - 4:
            i = st.memory.start + N_MEMORY - 2
            states[name] = x[:i] + [0.0, 0.0] + x[i:] + [0.0, SE_UNBOUNDED]
    last, n = ck["last"], 1 + len(tracker.channels)
    added = {"offset_hat": 0.0, "offset_se": SE_UNBOUNDED, "fault": 0.0}
    names = list(tracker._index)
    old = [s for s in names if s not in added]
    if isinstance(last, list) and len(last) == n + len(old):
        value = dict(zip(old, last[n:]))
        last = last[:n] + [value.get(s, added.get(s)) for s in names]
    return {**ck, "states": states, "last": last}
