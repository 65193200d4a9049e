"""Initial states that blocks declare, for any loop composed of them.

A discrete loop is all state: started at zero, the plant sits still, the
observer sees nothing, the controller designs a zero force from it and the
loop stays at zero for good, without an error. So every python-control block
rtcontrol builds declares the state it starts from for a scenario (the plant
at ``(x0, v0)``, the observer at ``(x0, 0)``, the controller's excitation
designed at t = 0 from that state and the nominal parameters, estimators
and filters empty), and `initial_state` assembles the state of any
`control.interconnect` of such blocks and the user's own, whatever they are
called. A user's block declares its start the same way,
``declare_initial_state(block, state)`` with a state or a function of the
scenario; a block that declares nothing starts at zero.

`control.input_output_response` cannot be told to use a declaration; pass
``initial_state=initial_state(loop, scenario)``, or run the loop with
`rtcontrol.loops.python_control.simulate`, which does so and refuses a loop that would
start at rest (`at_rest`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["at_rest", "declare_initial_state", "declared_initial_state",
           "initial_state"]

_ATTR = "_rtcontrol_initial_state"


def declare_initial_state(block, state):
    """Declare the state `block` starts from; return `block`.

    Parameters
    ----------
    block : `control.NonlinearIOSystem`
        Any python-control system (an rtcontrol block or the user's own).
    state : array_like or callable
        The initial state (``block.nstates`` numbers, none NaN; inf may
        stand for "unbounded", as an estimator's standard errors before its
        first fit), in the order of ``block.state_labels``, or a function of
        the scenario that returns it: ``lambda s: [s.x0, 0.0]``.

    Raises
    ------
    ValueError
        If `state` is an array of the wrong size or holds NaN.
    """
    if not callable(state):
        state = _checked(block, state)
    setattr(block, _ATTR, state)
    return block


def declared_initial_state(block):
    """The declaration of `block` (an array or a function of the scenario),
    or None."""
    return getattr(block, _ATTR, None)


def _checked(block, state) -> np.ndarray:
    try:
        x = np.asarray(state, float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"initial state of block {block.name!r} must be numbers; "
                         f"got {state!r}") from None
    if x.size != block.nstates or np.any(np.isnan(x)):
        raise ValueError(f"initial state of block {block.name!r} must be "
                         f"{block.nstates} numbers, none NaN; got {x.size}: {x}")
    return x


def initial_state(system, scenario) -> np.ndarray:
    """The initial state of `system` for `scenario`, from its blocks' declarations.

    Parameters
    ----------
    system : `control.NonlinearIOSystem` or `control.InterconnectedSystem`
        One block, or an interconnection of blocks (nested ones too), in
        the order python-control stacks their states.
    scenario : LinearScenario, DuffingScenario or TwoMassScenario
        What the blocks' declarations read (``x0``, ``v0``, the nominal
        parameters).

    Returns
    -------
    ndarray, shape (system.nstates,)
        Each block's declared state (`declare_initial_state`), zero for a
        block that declares none.

    Examples
    --------
    >>> import rtcontrol as rt
    >>> s = rt.LinearScenario()
    >>> loop = rt.linear_loop(s)
    >>> x = rt.initial_state(loop, s)
    >>> x[loop.state_labels.index("plant_x")] == s.x0
    True
    """
    declared = declared_initial_state(system)
    if declared is not None:
        return _checked(system, declared(scenario) if callable(declared) else declared)
    subsystems = getattr(system, "syslist", None)
    if subsystems is None:
        return np.zeros(system.nstates)
    return np.concatenate([initial_state(sub, scenario) for sub in subsystems]
                          + [np.zeros(0)])


def _plant_states(system, offset: int = 0):
    """(offset, nstates) of every block of `system` with the output ``x``
    (the position the sensor reads: the plant)."""
    subsystems = getattr(system, "syslist", None)
    if subsystems is None:
        return [(offset, system.nstates)] if "x" in system.output_labels else []
    out = []
    for sub, off in zip(subsystems, system.state_offset):
        out += _plant_states(sub, offset + off)
    return out


def at_rest(loop, x0, steps: int = 2) -> bool:
    """Whether `loop` started at `x0` stays at rest: over its first `steps`
    samples (zero inputs) every plant state (the blocks with an output
    ``x``) and the force ``u`` (if the loop outputs it) are exactly zero."""
    x = np.asarray(x0, float)
    plants = _plant_states(loop)
    labels = list(loop.output_labels)
    u0 = np.zeros(loop.ninputs)
    for k in range(steps + 1):
        t = k * float(loop.dt)
        if any(np.any(x[a:a + n] != 0) for a, n in plants):
            return False
        if "u" in labels and loop.output(t, x, u0)[labels.index("u")] != 0:
            return False
        x = np.asarray(loop.dynamics(t, x, u0), float)
    return bool(plants)
