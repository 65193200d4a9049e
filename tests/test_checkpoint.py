"""Tracker checkpoints: a damaged or tampered file is refused naming the field,
or restores a Tracker whose answers are finite and bounded.

Every case starts from a valid checkpoint of a Tracker that ran 300 samples
of a cosine at the amplitude (windows full, estimates in use); the edits are
the ones an instrument's file system or a hand editor produces: a key
deleted, a type changed, a non-finite or huge value, a list cut short, the
JSON nested too deep.
"""

import copy
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rtcontrol as rt
from rtcontrol.loops.checkpoint import CHECKPOINT_VERSION, KEYS, checksum


def _fed(estimator="arx", scenario=None, n=300):
    tr = rt.Tracker(scenario, estimator=estimator)
    a = tr.scenario.amplitude
    for k in range(n):
        tr.step(a * math.cos(0.11 * k) if k % 37 != 5 else math.nan)  # some lost
    return tr


@pytest.fixture(scope="module")
def state():
    return _fed().checkpoint()


def _at(block, label):
    """Index of a state slot of the Table 1 arx Tracker's block."""
    return rt.Tracker(estimator="arx").parts.settings[block].state_labels().index(label)


def _resealed(state):
    """`state` with its checksum recomputed: an edit the checksum does not
    catch, so that the field's own check is what refuses it."""
    state = copy.deepcopy(state)
    state["checksum"] = checksum(state)
    return state


def test_a_checkpoint_round_trips_through_json_bit_identically(state):
    tr = rt.Tracker.restore(json.loads(json.dumps(state)))
    ref = _fed()
    a = ref.scenario.amplitude
    for k in range(300, 400):
        y = a * math.cos(0.11 * k)
        assert tr.step(y) == ref.step(y)


@pytest.mark.parametrize("key", KEYS)
def test_a_missing_key_is_named(state, key):
    bad = {k: v for k, v in state.items() if k != key}
    with pytest.raises(ValueError, match=key if key != "version" else "version must be"):
        rt.Tracker.restore(bad)


def test_an_edit_breaks_the_checksum(state):
    bad = copy.deepcopy(state)
    bad["scenario"]["dt"] *= 2
    with pytest.raises(ValueError, match="checksum does not match"):
        rt.Tracker.restore(bad)
    cut = copy.deepcopy(state)
    cut["states"]["estimator"] = cut["states"]["estimator"][:-1]
    with pytest.raises(ValueError, match="checksum does not match"):
        rt.Tracker.restore(cut)


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.update(version=3.5), "version must be 7"),
    (lambda s: s.update(version=True), "version must be 7"),
    (lambda s: s.update(loop="vanderpol"), "loop must be one of linear, duffing, twomass"),
    (lambda s: s.update(loop=["linear"]), "loop must be one of"),
    (lambda s: s.update(estimator="modulating"), "estimator must be one the linear"),
    (lambda s: s.update(noise=-1.0), "noise must be >= 0"),
    (lambda s: s.update(noise=math.nan), "noise must be finite"),
    (lambda s: s.update(noise="0"), "noise must be a number"),
    (lambda s: s.update(scenario=[1, 2]), "scenario must be an object"),
    (lambda s: s.update(scenario={}), "scenario must hold exactly the LinearScenario fields"),
    (lambda s: s["scenario"].update(dt=-1.0), "checkpoint scenario: dt must be"),
    (lambda s: s["scenario"].update(bogus=1), "unknown bogus"),
    (lambda s: s.update(k=-5), "k must be an integer in"),
    (lambda s: s.update(k=2.5), "k must be an integer in"),
    (lambda s: s.update(k=True), "k must be an integer in"),
    (lambda s: s.update(k=1e300), "k must be an integer in"),
    (lambda s: s.update(last=[0.0, 0.0, 1.0]), r"last must be a list of \d+ numbers"),
    (lambda s: s["last"].__setitem__(4, math.inf), r"last\[4\] must be finite or NaN"),
    (lambda s: s["states"].pop("observer"), "states.observer must be a list"),
    (lambda s: s["states"].update(extra=[0.0]), "unknown blocks extra"),
    (lambda s: s["states"].update(observer=[math.nan, 0.0]),
     r"states.observer\[0\] \(xhat\) must be finite"),
    (lambda s: s["states"].update(observer=[1e308, 0.0]),
     r"states.observer\[0\] \(xhat\) must be in"),
    (lambda s: s["states"].update(controller=[math.inf] * 5),
     r"states.controller\[0\] \(F_re\) must be finite"),
    (lambda s: s["states"]["gate"].__setitem__(0, -1.0), r"states.gate\[0\] \(s2\) must be in"),
    (lambda s: s["states"]["safety"].__setitem__(_at("safety", "count"), math.nan),
     r"states.safety\[\d+\] \(count\) must be finite"),
    (lambda s: s["states"]["estimator"].__setitem__(30, math.inf),
     r"states.estimator\[30\] \(R2z\[1\]\[0\]\) must be finite"),
    (lambda s: s["states"]["estimator"].__setitem__(30, "x"),
     r"states.estimator\[30\] .* must be a number"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_a_damaged_field_is_named(state, edit, message):
    bad = copy.deepcopy(state)
    edit(bad)
    with pytest.raises(ValueError, match=message):
        rt.Tracker.restore(_resealed(bad))


def test_a_window_may_hold_the_lost_sample_mark(state):
    ok = copy.deepcopy(state)
    i = rt.Tracker(estimator="arx").parts.settings["safety"].state_labels().index("y_win[3]")
    ok["states"]["safety"][i] = math.nan
    assert np.isfinite(rt.Tracker.restore(_resealed(ok)).step(1e-3))


def test_a_version_4_checkpoint_resumes_with_the_settings_added_since(state):
    """Version 4 had no ``se`` setting: such a file resumes with its default
    (the state layouts it holds are unchanged), sealed as it was."""
    old = copy.deepcopy(state)
    del old["scenario"]["se"]
    old["version"] = 4
    old = _resealed(old)
    tr = rt.Tracker.restore(old)
    assert tr.scenario.se == 0 and tr.checkpoint()["version"] == CHECKPOINT_VERSION
    same = rt.Tracker.restore(state)
    for y in (1e-3, -2e-3, 5e-4):
        assert tr.step(y) == same.step(y)
    del old["scenario"]["dt"]  # a setting version 4 had is still required
    with pytest.raises(ValueError, match="misses dt"):
        rt.Tracker.restore(_resealed(old))


def _version_5(new: dict, tracker) -> dict:
    """`new` (a checkpoint of `tracker`) as version 5 wrote it: no health
    block, two gate slots per channel, the output-error estimator without its
    slow offset, no offset_hat, offset_se, fault in the last row."""
    from rtcontrol.estimators.output_error import N_MEMORY, OESettings

    old = copy.deepcopy(new)
    st = tracker.parts.settings
    old["states"].pop("health", None)
    g = old["states"]["gate"]
    old["states"]["gate"] = [v for c in range(len(st["gate"].channels))
                             for v in g[4 * c:4 * c + 2]]
    est = st.get("estimator")
    if isinstance(est, OESettings):
        x = old["states"]["estimator"]
        i = est.memory.start + N_MEMORY - 2
        old["states"]["estimator"] = x[:i] + x[i + 2:-2]
    n = 1 + len(tracker.channels)
    keep = [k for k, name in enumerate(tracker._index)
            if name not in ("offset_hat", "offset_se", "fault")]
    old["last"] = old["last"][:n] + [old["last"][n + k] for k in keep]
    old["version"] = 5
    return _resealed(old)


@pytest.mark.parametrize("scenario, estimator", [
    (rt.LinearScenario(offset=0), "oe"), (rt.LinearScenario(), "arx"),
    (rt.DuffingScenario(), "modulating"), (rt.TwoMassScenario(), "oe")],
    ids=["linear-oe", "linear-arx", "duffing", "twomass"])
def test_a_version_5_checkpoint_resumes(scenario, estimator):
    """Version 5 had no stuck test in the gate, no health block and no slow
    sensor offset: such a state resumes with them not known yet (the gate's
    run and the offset at 0, the health block at its start), and the loop
    (offset estimation off, as the scenarios of version 5 stored it)
    continues with the same forces."""
    tr = rt.Tracker(scenario, estimator=estimator)
    a = tr.scenario.amplitude
    ys = [(a * math.cos(0.11 * k),) * len(tr.channels) for k in range(400)]
    for y in ys:
        tr.step(y if len(y) > 1 else y[0])
    new = tr.checkpoint()
    old = _version_5(new, tr)
    resumed = rt.Tracker.restore(old)
    kept = [b for b in new["states"] if b not in ("gate", "health")]
    assert {b: resumed.checkpoint()["states"][b] for b in kept} == \
        {b: new["states"][b] for b in kept}
    same = rt.Tracker.restore(new)
    for k in range(5):
        y = (a * math.cos(0.11 * (400 + k)),) * len(tr.channels)
        y = y if len(y) > 1 else y[0]
        assert resumed.step(y) == same.step(y)
    old["last"] = old["last"][:-1]  # anything else of the old layout is still refused
    with pytest.raises(ValueError, match="last"):
        rt.Tracker.restore(_resealed(old))


def test_a_version_6_duffing_checkpoint_resumes_with_its_health_block():
    """Version 6 had no health block in the Duffing loop (and stored
    offset=0, the Duffing default then): it resumes with the block at its
    start and ``fault`` 0, and continues with the same forces."""
    tr = rt.Tracker(rt.DuffingScenario(offset=0))
    for k in range(400):
        tr.step(math.cos(0.11 * k))
    new = tr.checkpoint()
    old = copy.deepcopy(new)
    old["states"].pop("health")
    i = 1 + len(tr.channels) + list(tr._index).index("fault")
    old["last"] = old["last"][:i] + old["last"][i + 1:]
    old["version"] = 6
    resumed, same = rt.Tracker.restore(_resealed(old)), rt.Tracker.restore(new)
    states = resumed.checkpoint()["states"]
    assert states["health"] == [0.5, 0.0, 0.0]  # at its start: x0**2 / 2, no flags
    assert {b: x for b, x in states.items() if b != "health"} == \
        {b: x for b, x in new["states"].items() if b != "health"}
    for k in range(400, 405):
        assert resumed.step(math.cos(0.11 * k)) == same.step(math.cos(0.11 * k))


def test_a_version_3_checkpoint_without_checksum_is_read(state):
    old = {k: v for k, v in copy.deepcopy(state).items() if k != "checksum"}
    old["version"] = 3
    tr = rt.Tracker.restore(old)
    assert tr.checkpoint()["version"] == CHECKPOINT_VERSION


def test_the_cli_refuses_a_deep_or_damaged_checkpoint_in_one_line(tmp_path, state):
    import subprocess
    import sys

    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**state, "k": "x"}))
    for path, message in ((deep, "--resume must be a checkpoint (JSON)"),
                          (bad, "checksum does not match")):
        run = subprocess.run([sys.executable, "-m", "rtcontrol", "track", "linear",
                              "--resume", str(path)], input="1e-3\n",
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 2, run.stderr
        assert run.stderr.count("\n") == 1 and message in run.stderr, run.stderr
        assert run.stdout == ""


# -- a campaign over every field --------------------------------------------------

_VALUES = st.one_of(st.none(), st.booleans(), st.text(max_size=3),
                    st.floats(allow_nan=True, allow_infinity=True),
                    st.integers(-10**20, 10**20), st.lists(st.floats(), max_size=3),
                    st.just({}))


def _paths(state):
    """Every (container, key) of the checkpoint's JSON tree."""
    out = []

    def walk(node):
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for key, value in items:
            out.append((node, key))
            if isinstance(value, (dict, list)) and len(value) < 2000:
                walk(value)

    walk(state)
    return out


@pytest.fixture(scope="module")
def states():
    return {est: _fed(est).checkpoint() for est in ("arx", "oe", "ekf", "pll")} | {
        "modulating": _fed("modulating", rt.DuffingScenario()).checkpoint()}


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(est=st.sampled_from(["arx", "oe", "ekf", "pll", "modulating"]),
       pick=st.integers(0, 10**9), action=st.sampled_from(["delete", "replace"]),
       value=_VALUES, reseal=st.booleans())
def test_campaign_checkpoint_edits_are_refused_or_answer_finite(states, est, pick,
                                                                 action, value, reseal):
    bad = copy.deepcopy(states[est])
    paths = _paths(bad)
    node, key = paths[pick % len(paths)]
    if action == "delete":
        if isinstance(node, dict):
            del node[key]
        else:
            node.pop(key)
    else:
        node[key] = value
    if reseal and "checksum" in bad:
        bad["checksum"] = checksum(bad)
    try:
        tr = rt.Tracker.restore(bad)
    except ValueError:
        return
    a = tr.scenario.amplitude
    u_max = tr.parts.settings["actuator"].u_max
    for k in range(50):
        u = tr.step(a * math.cos(0.11 * k))
        assert math.isfinite(u) and abs(u) <= u_max
        assert all(math.isfinite(v) or math.isnan(v) for v in tr.row.values())
