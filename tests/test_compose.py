"""A loop composed by the user: the README's example, and the initial states
every block declares (`rtcontrol.initial`).

The README's "Compose your own loop" block runs as written: the package's
plant, ARX estimator, safety filter and controller, an observer of the
user's own named ``my_observer``, `ct.interconnect`, `rt.initial_state`,
`ct.input_output_response`. It must track Table 1 noise-free: the ARX is
exact on noise-free data (eq. (5) is the exact ZOH map, KNOWN.md), so each
raw estimate settles within its fading memory (about 3 effective rows of
50 samples, 0.18 ms; 1 % is 1e4 times the rounding of the solve).
"""

import pathlib
import re

import control as ct
import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.estimators import window_rows

README = pathlib.Path(__file__).parents[1] / "README.md"


def _readme_block() -> str:
    text = README.read_text()
    section = text.split("## Compose your own loop", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.fixture(scope="module")
def composed():
    """The README's namespace after its block ran (loop, s, x0, resp)."""
    ns = {}
    exec(compile(_readme_block(), "README.md", "exec"), ns)
    return ns


def test_the_readme_block_is_short_and_names_the_users_observer():
    code = _readme_block()
    assert len(code.strip().splitlines()) <= 35
    assert 'name="my_observer"' in code


def test_the_composed_loop_tracks_table_1(composed):
    s, resp = composed["s"], composed["resp"]
    result = rt.TrackingResult(resp, s, estimator="arx")
    # every raw estimate within 1 % no later than 0.2 ms after each step
    settle = result.settling_times(0.01, "_hat")
    assert len(settle) == 3
    assert max(settle) <= 0.2e-3, settle
    # at resonance, amplitude at its set point, from the first full window on
    first = window_rows(s.r, s.tau) + 2
    x = np.abs(result["x"][first:])
    n = x.size // s.peak_window
    peaks = x[:n * s.peak_window].reshape(n, -1).max(axis=1) / s.amplitude
    assert np.all((peaks >= 0.9) & (peaks <= 1.1)), peaks


def test_the_users_block_starts_where_it_declares(composed):
    loop, s, x0 = composed["loop"], composed["s"], composed["x0"]
    labels = loop.state_labels
    assert x0[labels.index("my_observer_xhat")] == s.x0
    assert x0[labels.index("my_observer_vhat")] == 0.0
    assert x0[labels.index("plant_x")] == s.x0
    # the controller's excitation is designed at t = 0 from (x0, 0) and the
    # nominal parameters: the matching law's closed form
    nom = s.nominal
    F, Omega = rt.matching_excitation(s.x0, 0.0, nom["m"], nom["d"], nom["c"], s.eta)
    assert x0[labels.index("controller_F_re")] == pytest.approx(F.real, rel=1e-12)
    assert x0[labels.index("controller_Omega")] == pytest.approx(Omega, rel=1e-12)


def test_simulate_runs_the_composed_loop_as_one_call(composed):
    loop, s, resp = composed["loop"], composed["s"], composed["resp"]
    result = rt.simulate(loop, s, chunks=3)
    assert isinstance(result, rt.TrackingResult)
    # chunks carry the discrete state: the same floats as one call
    np.testing.assert_array_equal(result["u"], resp.outputs["u"])


def test_simulate_refuses_a_loop_at_rest(composed):
    loop, s = composed["loop"], composed["s"]
    with pytest.raises(ValueError, match=r"starts at rest.*rt\.initial_state"):
        rt.simulate(loop, s, initial_state=np.zeros(loop.nstates))


def test_a_block_that_declares_nothing_starts_at_zero():
    s = rt.LinearScenario()
    plant = rt.sampled_plant(rt.spring_mass_damper(s.schedule), s.dt)
    mine = ct.nlsys(lambda t, z, u, p: z, lambda t, z, u, p: z, inputs=["x"],
                    outputs=["w"], states=3, dt=s.dt, name="anything")
    loop = ct.interconnect([plant, mine], inplist=["u"], inputs=["u"],
                           outlist=["w"], outputs=["w"], check_unused=False)
    x0 = rt.initial_state(loop, s)
    np.testing.assert_array_equal(x0, [s.x0, s.v0, 0.0, 0.0, 0.0])
    # nested interconnections keep their blocks' declarations
    outer = ct.interconnect([loop], inplist=["u"], inputs=["u"], outlist=["w"],
                            outputs=["w"])
    np.testing.assert_array_equal(rt.initial_state(outer, s), x0)


def test_a_declaration_of_the_wrong_size_is_refused():
    block = ct.nlsys(lambda t, z, u, p: z, None, inputs=1, states=2, dt=1e-6,
                     name="mine")
    with pytest.raises(ValueError, match="'mine' must be 2 numbers, none NaN"):
        rt.declare_initial_state(block, [1.0])
    rt.declare_initial_state(block, lambda s: [np.nan, 0.0])
    with pytest.raises(ValueError, match="'mine' must be 2 numbers, none NaN"):
        rt.initial_state(block, rt.LinearScenario())


@pytest.mark.parametrize("model, estimator", [
    ("linear", "oe"), ("linear", "arx"), ("linear", "ekf"), ("linear", "pll"),
    ("duffing", "modulating"), ("duffing", "ekf")])
def test_declared_states_are_the_loop_descriptions(model, estimator):
    """The python-control blocks declare what `loop_parts` gives the compiled
    driver and the Tracker; the estimators' windows start empty (zero) in
    python-control, as their kernels read a zero state (no estimate yet)."""
    kind = rt.registry.LOOPS[model]
    s = kind.scenario_class()
    build = rt.linear_loop if model == "linear" else rt.duffing_loop
    loop = build(s, estimator)
    x0 = rt.initial_state(loop, s)
    parts = rt.loop_parts(s, estimator).initial_states()
    for sub, off in zip(loop.syslist, loop.state_offset):
        if sub.name in parts and sub.name != "estimator":
            np.testing.assert_array_equal(x0[off:off + sub.nstates], parts[sub.name],
                                          err_msg=sub.name)
    assert not rt.initial.at_rest(loop, x0)


def test_every_loop_is_described_by_its_registry_entry():
    """`loop_parts` builds each loop, the two-mass one included, from the
    settings classes its registry entry names; every block has a state
    layout and, if it has a state, an initial state of that size."""
    for kind in rt.registry.LOOPS.values():
        s = kind.scenario_class()
        for est in kind.estimators:
            parts = rt.loop_parts(s, est)
            assert [b for b, _ in kind.blocks_of(est)] == list(parts.settings)
            x = parts.initial_states()
            for name in parts.state_blocks():
                assert x[name].shape == (len(parts.settings[name].state_labels()),)


def test_the_two_mass_loop_starts_where_its_description_says():
    s = rt.TwoMassScenario()
    loop, parts = rt.twomass_loop(s), rt.loop_parts(s)
    x0, want = rt.initial_state(loop, s), parts.initial_states()
    assert [sub.name for sub in loop.syslist if sub.nstates] == parts.state_blocks()
    for sub, off in zip(loop.syslist, loop.state_offset):
        if sub.nstates:
            np.testing.assert_array_equal(x0[off:off + sub.nstates], want[sub.name])
    # one mode tracked: the plant at that mode's nominal shape, largest entry x0
    one = s.replace(modes="2")
    q0 = rt.initial_state(rt.twomass_loop(one), one)[:2]
    assert np.max(np.abs(q0)) == pytest.approx(s.x0, rel=1e-12)


def test_both_results_share_their_methods():
    import inspect

    from rtcontrol.analysis import LoopResult
    for name in ("settling_times", "steady_state_errors", "relative_errors", "columns",
                 "to_csv", "segments", "plot", "quantity"):
        a = inspect.signature(getattr(rt.TrackingResult, name))
        b = inspect.signature(getattr(rt.TwoMassResult, name))
        assert a == b, (name, a, b)
    assert issubclass(rt.TrackingResult, LoopResult)
    assert issubclass(rt.TwoMassResult, LoopResult)


def test_the_trackers_python_path_evaluates_in_the_derived_order():
    """The gate reads the observer's xhat (or the EKF's): it comes after every
    block whose outputs come from its state; the health block reads the
    gate's stuck flag: it comes after the gate; the instrument's
    blocks (plant, actuator, sensor) are not the Tracker's."""
    for s, last in ((rt.LinearScenario(), ["gate", "health"]),
                    (rt.DuffingScenario(), ["gate", "health"])):
        tr = rt.Tracker(s, estimator="ekf")
        assert tr._names[-len(last):] == last
        assert not set(tr._names) & set(rt.assembly.INSTRUMENT)


def _static(name, inputs, outputs):
    """A static pass-through block."""
    return ct.nlsys(None, lambda t, x, u, p: u, inputs=inputs, outputs=outputs, dt=1.0,
                    name=name)


def test_an_algebraic_loop_between_feedthrough_blocks_is_named():
    a, b = _static("a", ["q"], ["p"]), _static("b", ["p"], ["q"])
    with pytest.raises(ValueError, match="algebraic loop between blocks a, b"):
        rt.assembly.evaluation_order([a, b], {"a", "b"})
    assert [x.name for x in rt.assembly.evaluation_order([b, a], {"b"})] == ["a", "b"]


def _python_control_wiring(loop) -> dict:
    """(block, input) -> (block, output), or ('', loop input), decoded from
    python-control's own maps of an interconnected loop."""
    ins = [(s.name, lab) for s in loop.syslist for lab in s.input_labels]
    outs = [(s.name, lab) for s in loop.syslist for lab in s.output_labels]
    wiring = {}
    for i, port in enumerate(ins):
        src = [outs[j] for j in np.flatnonzero(loop.connect_map[i])]
        ext = [("", loop.input_labels[j]) for j in np.flatnonzero(loop.input_map[i])]
        assert len(src + ext) == 1, (port, src, ext)  # one producer, no sum
        wiring[port] = (src + ext)[0]
    return wiring


@pytest.mark.parametrize("model, estimator", [
    (m, e) for m, kind in rt.registry.LOOPS.items() for e in kind.estimators])
def test_the_wiring_table_is_what_python_control_connects(model, estimator):
    """`connections` of the description's blocks, by signal name, equals
    python-control's connect and input maps of the built loop, and every
    loop output is some block's output of that name (the output map)."""
    kind = rt.registry.LOOPS[model]
    s = kind.scenario_class()
    parts = rt.loop_parts(s, estimator)
    blocks = parts.blocks()
    if model == "twomass":
        loop = rt.twomass_loop(s)
    else:
        loop = (rt.linear_loop if model == "linear" else rt.duffing_loop)(s, estimator)
    assert [b.name for b in blocks] == [b.name for b in loop.syslist]
    # the table from the settings' declared ports, no block built
    assert rt.assembly.connections(parts.ports()) == _python_control_wiring(loop)
    assert rt.assembly.connections(blocks) == _python_control_wiring(loop)
    outs = [(b.name, lab) for b in loop.syslist for lab in b.output_labels]
    for k, name in enumerate(loop.output_labels):
        (j,) = np.flatnonzero(loop.output_map[k])
        assert outs[j][1] == name
    # where the compiled driver runs, the states python-control stacks are
    # the description's, block by block (the compiled driver's layout)
    if kind.compiled_refusal(estimator, s) is None:
        assert loop.state_labels == parts.state_labels()


def test_two_producers_of_a_signal_are_named():
    a, b = _static("a", ["u"], ["y"]), _static("b", ["u"], ["y"])
    with pytest.raises(ValueError, match="'y' has two producers: blocks 'a' and 'b'"):
        rt.assembly.connections([a, b])


@pytest.mark.parametrize("model, estimator, compiled", [
    *((m, e, True) for m, kind in rt.registry.LOOPS.items() for e in kind.compiled),
    *((m, kind.default, False) for m, kind in rt.registry.LOOPS.items())])
def test_the_ports_settings_declare_are_their_blocks(model, estimator, compiled):
    """The compiled driver routes by the port names the settings declare (it
    builds no python-control block); those are the blocks' own labels, with
    the settings it compiles and with the defaults (the Duffing default
    solves a window per sample)."""
    kind = rt.registry.LOOPS[model]
    s = kind.scenario_class()
    if compiled:
        s = s.replace(**dict(kind.compiled_settings))  # what it runs
    parts = rt.loop_parts(s, estimator)
    for name, st in parts.settings.items():
        block = st.block(name)
        if hasattr(st, "input_labels"):
            assert st.input_labels() == block.input_labels, name
        if hasattr(st, "output_labels"):
            assert st.output_labels() == block.output_labels, name
        assert st.state_labels() == block.state_labels, name
        if block.nstates:
            assert len(st.initial_state(s)) == block.nstates, name
