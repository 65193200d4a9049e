"""One description of each loop: its blocks' settings, built once from a scenario.

`loop_parts` turns a scenario and an estimator into `LoopParts`: per block
(plant, estimator, safety, observer, controller; the sensor has no state)
the settings object its module owns, with the kernel's arguments, the
initial state and the state names; which classes, the loop's entry in
`rtcontrol.registry.LOOPS` says. Every driver is built from it: the
python-control loop (`rtcontrol.loops`) asks each settings object for its
block, the compiled driver (`rtcontrol.fast`) for its kernel arguments, so
the two never have to be kept in step by hand. With the EKF baseline the EKF
replaces estimator and observer (python-control only); with the PLL
baseline (`rtcontrol.pll`) one block ``pll`` replaces estimator, safety,
observer and controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validation import check_choice, check_state_memory
from .registry import LoopKind, loop_kind, resolve

__all__ = ["BLOCKS", "INSTRUMENT", "LoopParts", "evaluation_order", "loop_parts",
           "stack_states"]

#: Blocks of a loop, in the order the drivers evaluate them (Figures 2, 5).
BLOCKS = ("plant", "actuator", "sensor", "gate", "pll", "estimator", "safety",
          "observer", "controller")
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
        `rtcontrol.loops.linear_ekf` / `duffing_ekf`; ``plant``,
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

    def initial_states(self) -> dict:
        """Initial state per block with a state (not the EKF's), each from its
        settings' ``initial_state(scenario)``: plant at (x0, v0), observer at
        (x0, 0) (the deflection known, the velocity not), controller designed
        at t = 0 from that state and the nominal parameters (linear) or zero
        estimates (Duffing), estimator and safety empty. The python-control
        blocks declare the same states (`rtcontrol.initial`)."""
        return {name: st.initial_state(self.scenario)
                for name, st in self.settings.items() if st.state_labels()}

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
    (`rtcontrol.registry.LoopKind.blocks`), built from the scenario in that
    order; the actuator takes the force bound of the block before it. A
    block whose settings carry a ``memory_note`` (the PLL's sync filter
    grows as 1 / dt) bounds the memory of the loop's recorded states.

    Raises
    ------
    ValueError
        If the loop does not run `estimator`, or a block refuses the
        scenario.
    """
    kind = loop_kind(scenario)
    estimator = kind.default if estimator is None else estimator
    check_choice("estimator", estimator, kind.estimators)
    st = {}
    for name, ref in kind.blocks_of(estimator):
        build = _constructor(ref)
        st[name] = build(scenario, previous.u_max) if name == "actuator" else build(scenario)
        previous = st[name]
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


def stack_states(parts: dict, sizes) -> np.ndarray:
    """Loop state from per-block states (`sizes`: (name, n) in loop order;
    blocks not in `parts` start at zero)."""
    return np.concatenate([np.asarray(parts.get(name, np.zeros(n)), float)
                           for name, n in sizes])
