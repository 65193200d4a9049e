"""One description of each loop: its blocks' settings, built once from a scenario.

`loop_parts` turns a scenario and an estimator into `LoopParts`: per block
(plant, estimator, safety, observer, controller; the sensor has no state)
the settings object its module owns, with the kernel's arguments, the
initial state and the state names; which classes, the loop's entry in
`rtcontrol.loops.registry.LOOPS` says. Every driver is built from it: the
python-control loop (`rtcontrol.loops.python_control`) asks each settings object for its
block, the compiled driver (`rtcontrol.loops.compiled`) for its kernel arguments, so
the two never have to be kept in step by hand. With the EKF baseline the EKF
replaces estimator and observer (python-control only); with the PLL
baseline (`rtcontrol.blocks.pll`) one block ``pll`` replaces estimator, safety,
observer and controller.
"""

from __future__ import annotations

from dataclasses import dataclass, replace


from .._validation import check_choice, check_state_memory
from .registry import LoopKind, check_scenario, loop_kind, resolve

__all__ = ["BLOCKS", "INSTRUMENT", "LoopParts", "connections", "ekf_block",
           "evaluation_order", "loop_parts"]

#: Blocks of a loop, in the order the drivers evaluate them (Figures 2, 5).
BLOCKS = ("plant", "actuator", "sensor", "gate", "health", "pll", "estimator", "safety",
          "observer", "controller")
#: Estimator outputs a loop reports where its estimator has them (after its
#: kind's signals): the slow sensor offset and its standard error.
REPORTED = ("offset_hat", "offset_se", "fault")
#: The blocks an instrument brings (the loop without them: `rtcontrol.Tracker`).
INSTRUMENT = ("plant", "actuator", "sensor")


@dataclass(frozen=True)
class LoopParts:
    """The settings of every block of one loop.

    Attributes
    ----------
    kind : LoopKind
    scenario : LinearScenario or DuffingScenario
    estimator : str
    settings : dict
        Block name -> settings object (``plant``, ``actuator``, ``sensor``,
        ``gate``, ``estimator``, ``safety``, ``observer``, ``controller``; no
        ``estimator``, ``observer`` with the EKF, whose settings are
        `rtcontrol.blocks.ekf.linear_ekf` / `duffing_ekf`; ``plant``,
        ``actuator``, ``sensor``, ``gate``, ``pll`` with the PLL). Actuator
        and sensor have no state.
    """

    kind: LoopKind
    scenario: object
    estimator: str
    settings: dict

    @property
    def name(self) -> str:
        """Name of the interconnected system: ``'linear_loop'`` ..."""
        return f"{self.kind.name}_loop"

    @property
    def signals(self) -> list:
        """The loop's outputs: its kind's `signals`, then the estimator's
        outputs they do not name (the output-error estimator's ``offset_hat``,
        ``offset_se``)."""
        return self.kind.signals + self._extra()

    @property
    def sample_outputs(self) -> list:
        """What one sample writes (`LoopKind.sample_outputs`, then the
        estimator's further outputs, as in `signals`)."""
        return self.kind.sample_outputs + self._extra()

    def _extra(self) -> list:
        names = [s for b in ("estimator", "health") if b in self.settings
                 for s in self.settings[b].output_labels()]
        return [s for s in REPORTED if s in names and s not in self.kind.signals]

    def initial_states(self) -> dict:
        """Initial state per block with a state (not the EKF's), each from its
        settings' ``initial_state(scenario)``: plant at (x0, v0), observer at
        (x0, 0) (the deflection known, the velocity not), controller designed
        at t = 0 from that state and the nominal parameters (linear) or zero
        estimates (Duffing), estimator and safety empty. The python-control
        blocks declare the same states (`rtcontrol.initial`)."""
        return {name: st.initial_state(self.scenario)
                for name, st in self.settings.items() if st.state_labels()}

    def ports(self) -> list:
        """The wiring table: ``(block, inputs, outputs)`` of every block in
        `BLOCKS` order (the EKF where the estimator's would be), each from
        the ports its settings declare, joined by the loop's rules: the plant
        reads the actuator's applied force ``u_a`` where the loop has an
        actuator; where it has a gate, every block that reads ``y`` reads the
        gate's ``y_used`` instead and, if the gate's settings mask it
        (`GateSettings.masks`), the gate's ``ok`` too; where the loop has a
        health block, the safety logic reads its ``fault`` last
        (`rtcontrol.blocks.health.held_on_fault`)."""
        st, out = self.settings, []
        gate = st.get("gate")
        for name in BLOCKS:
            if name == "estimator" and self.estimator == self.kind.ekf_estimator:
                ekf = ekf_block(self.kind, self.scenario)[0]
                out.append((ekf.name, list(ekf.input_labels), list(ekf.output_labels)))
            if name not in st:
                continue
            inputs = st[name].input_labels()
            if name == "plant" and "actuator" in st:
                applied = {f"u{c}": f"u{c}_a" for c in st["actuator"].channels}
                inputs = [applied.get(s, s) for s in inputs]
            elif self._gated(name, inputs):
                sensed = {f"y{c}": f"y{c}_used" for c in gate.channels}
                inputs = [sensed.get(s, s) for s in inputs]
                inputs += [f"ok{c}" for c in gate.channels] if gate.masks(name) else []
            if name == "safety" and "health" in st:
                inputs = inputs + ["fault"]
            out.append((name, inputs, st[name].output_labels()))
        return out

    def _gated(self, name: str, inputs) -> bool:
        """Whether block `name` reads the gate's y_used where it reads y (or
        y<c> for each sensed channel c)."""
        gate = self.settings.get("gate")
        return (gate is not None and name not in INSTRUMENT and name != "gate"
                and any(f"y{c}" in inputs for c in gate.channels))

    def blocks(self, noise: float = 0.0) -> list:
        """The python-control blocks of the loop (the EKF tuned for `noise`),
        wired as `ports` says (`rtcontrol.blocks.gate.gated` for the gated blocks)."""
        from ..blocks.gate import gated
        from ..blocks.health import held_on_fault

        st, gate, out = self.settings, self.settings.get("gate"), []
        for name, inputs, outputs in self.ports():
            if name not in st:  # the EKF
                out.append(ekf_block(self.kind, self.scenario, noise)[0])
                continue
            block = st[name].block(name)
            if name == "plant":
                block.set_inputs(inputs)
            elif self._gated(name, block.input_labels):
                block = gated(block, gate.masks(name), gate.channels)
            if name == "safety" and "health" in st:
                block = held_on_fault(block)
            if list(block.input_labels) != inputs or list(block.output_labels) != outputs:
                raise RuntimeError(f"block {name!r} has other ports than its settings "
                                   f"declare: {block.input_labels} -> {block.output_labels}")
            out.append(block)
        return out

    def feedthrough(self) -> set:
        """The blocks whose outputs read their inputs (their settings'
        ``feedthrough``; the others' come from their states alone)."""
        return {b for b, st in self.settings.items() if getattr(st, "feedthrough", False)}

    def state_blocks(self) -> list:
        """The blocks with state, in `BLOCKS` order."""
        return [b for b in BLOCKS if b in self.settings
                and self.settings[b].state_labels()]

    def state_labels(self) -> list:
        """Loop state names as `control.interconnect` writes them
        (``'<block>_<state>'``), blocks in `BLOCKS` order."""
        return [f"{b}_{label}" for b in BLOCKS if b in self.settings
                for label in self.settings[b].state_labels()]


def loop_parts(scenario, estimator: str | None = None) -> LoopParts:
    """Describe the loop of `scenario` with `estimator` (default: the loop's).

    Each block's settings come from its class in the loop's registry entry
    (`rtcontrol.loops.registry.LoopKind.blocks`), built from the scenario in that
    order; the actuator takes the force bound of the block before it; where
    the estimator estimates a sensor offset (``offset_hat``) the gate
    subtracts it from y (`rtcontrol.blocks.gate.GateSettings`). A
    block whose settings carry a ``memory_note`` (the PLL's sync filter
    grows as 1 / dt) bounds the memory of the loop's recorded states.

    Raises
    ------
    ValueError
        If the loop does not run `estimator`, or a block refuses the
        scenario.
    """
    kind = loop_kind(check_scenario(scenario))
    estimator = kind.default if estimator is None else estimator
    check_choice("estimator", estimator, kind.estimators)
    st, previous = {}, None
    for name, ref in kind.blocks_of(estimator):
        build = _constructor(ref)
        st[name] = build(scenario, previous.u_max) if name == "actuator" else build(scenario)
        previous = st[name]
    est = st.get("estimator")
    if "gate" in st and est is not None and getattr(est, "offset", False) \
            and "offset_hat" in est.output_labels():
        # the estimator's slow sensor offset: the gate subtracts it from y,
        # so every block after it reads the position less the offset
        st["gate"] = replace(st["gate"], offsets=("offset_hat",))
        st["estimator"] = replace(est, corrected=True)
    if "health" in st:  # the gate's stuck flag goes to the health block
        st["gate"] = replace(st["gate"], stuck_output=True)
    parts = LoopParts(kind, scenario, estimator, st)
    for block in st.values():
        note = getattr(block, "memory_note", None)
        if note is not None:
            check_state_memory(scenario.t_sim, scenario.dt, scenario.timepts.size,
                               len(parts.state_labels()), note)
    return parts


def _constructor(ref: str):
    """The constructor ``'module:Class[.method]'`` names (default
    ``from_scenario``)."""
    return resolve(ref if "." in ref.partition(":")[2] else ref + ".from_scenario")


def ekf_block(kind, scenario, noise: float = 0.0):
    """(block, initial state) of the EKF baseline of `kind`'s loop for
    `scenario`, tuned for `noise` (`rtcontrol.loops.registry.LoopKind.ekf`)."""
    return resolve(kind.ekf)(scenario, noise)


def connections(ports) -> dict:
    """Who feeds whom, by signal name, as `control.interconnect` joins blocks
    with these `ports` (``(name, inputs, outputs)``, `LoopParts.ports`, or
    python-control systems): ``(block, input) -> (block, output)`` of the one
    block that outputs that signal, ``('', signal)`` where none does (an
    input of the loop).

    Raises
    ------
    ValueError
        If two blocks output the same signal (`control.interconnect` would
        sum them without a word).
    """
    ports = [p if isinstance(p, tuple) else (p.name, p.input_labels, p.output_labels)
             for p in ports]
    producer = {}
    for name, _, outputs in ports:
        for s in outputs:
            if s in producer:
                raise ValueError(f"signal {s!r} has two producers: blocks "
                                 f"{producer[s]!r} and {name!r}")
            producer[s] = name
    return {(name, s): (producer[s], s) if s in producer else ("", s)
            for name, inputs, _ in ports for s in inputs}


def evaluation_order(blocks, feedthrough) -> list:
    """`blocks` (python-control systems) in an order in which each output can
    be computed once: first those whose outputs come from their states alone,
    then the blocks named in `feedthrough` each after the blocks whose
    signals it reads.

    Raises
    ------
    ValueError
        If the feedthrough blocks read each other in a circle (an algebraic
        loop).
    """
    first = [b for b in blocks if b.name not in feedthrough]
    rest = [b for b in blocks if b.name in feedthrough]
    known = {s for b in first for s in b.output_labels}
    producers = {s for b in rest for s in b.output_labels}
    order = list(first)
    while rest:
        ready = [b for b in rest
                 if all(s in known or s not in producers for s in b.input_labels)]
        if not ready:
            raise ValueError("algebraic loop between blocks "
                             f"{', '.join(b.name for b in rest)}")
        for b in ready:
            order.append(b)
            rest.remove(b)
            known.update(b.output_labels)
    return order
