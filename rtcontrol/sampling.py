"""Sampled-data wrapper: a continuous plant as a discrete block at `dt`.

python-control 0.10 refuses to `interconnect` continuous and discrete
systems and `sample_system` refuses nonlinear ones, so a continuous plant
enters the discrete loop through `sampled_plant`: the input is held over
each sample interval (zero-order hold) and the state is propagated

- exactly, by the ZOH map ``x[k+1] = Phi x[k] + Gamma u[k]``, for plants
  linear in the state that provide it (`oscillator_zoh` in closed form for
  the second-order oscillator), or
- by classical Runge-Kutta (RK4) with `substeps` fixed sub-steps for
  nonlinear plants.

Time-varying parameters are frozen over each interval at their value at the
interval midpoint ``t_k + dt/2`` (the paper assumes piecewise-constant
parameters, Section 3.2).
"""

from __future__ import annotations

import functools
import math

import control as ct
import numpy as np
import scipy.linalg

from ._jit import interpreted, jit
from ._validation import MAX_SUBSTEPS, check_integer, check_positive
from .initial import declare_initial_state, declared_initial_state

__all__ = ["oscillator_zoh", "oscillator_zoh_cached", "rk4_pair", "rk4_step",
           "sampled_plant", "zoh_matrices", "zoh_step", "zoh_step_vector"]


@jit
def _zoh_terms(delta: float, w02: float, dt: float) -> tuple[float, float, float]:
    """Return Phi[0, 0], Phi[1, 1] and Phi[0, 1] of `oscillator_zoh`.

    With E = exp(-delta dt), w = sqrt(w02 - delta**2) of either sign
    (delta >= 0, w02 > 0), C = cos(w dt), S = sin(w dt)/w: E (C + delta S),
    E (C - delta S), E S.
    """
    w2 = w02 - delta * delta
    E = math.exp(-delta * dt)
    if w2 > 0:
        w = math.sqrt(w2)
        C, S = math.cos(w * dt), math.sin(w * dt) / w
    elif w2 < 0 and math.sqrt(-w2) * dt >= 20.0:
        # strongly damped: cosh and sinh overflow (w dt > 710) where E
        # underflows, and C - delta S cancels. Write Phi with the poles
        # l1 = -(delta - w) = -w02 / (delta + w) (free of cancellation) and
        # l2 = -(delta + w): E C = (e1 + e2)/2, E S = (e1 - e2)/(2 w), e_i =
        # exp(l_i dt); e2/e1 = exp(-2 w dt) < 5e-18, so e1 - e2 loses nothing.
        w = math.sqrt(-w2)
        l1 = -w02 / (delta + w)
        e1, e2 = math.exp(l1 * dt), math.exp(-(delta + w) * dt)
        k = 0.5 / w
        return (k * ((delta + w) * e1 + l1 * e2), k * (l1 * e1 + (delta + w) * e2),
                k * (e1 - e2))
    elif w2 < 0:  # overdamped: cos -> cosh, sin -> sinh
        w = math.sqrt(-w2)
        C, S = math.cosh(w * dt), math.sinh(w * dt) / w
    else:
        C, S = 1.0, dt
    return E * (C + delta * S), E * (C - delta * S), E * S


@jit
def oscillator_zoh(m: float, d: float, c: float, dt: float):
    """Return the exact ZOH matrices of m x'' + d x' + c x = u.

    Parameters
    ----------
    m, d, c : float
        Mass, damping and stiffness (SI units); `m` and `c` nonzero.
    dt : float
        Sample time in s.

    Returns
    -------
    Phi : ndarray, shape (2, 2)
        State transition matrix expm(A dt) for the state (x, v).
    Gamma : ndarray, shape (2,)
        Input vector, ``x[k+1] = Phi x[k] + Gamma u[k]``.

    Notes
    -----
    With delta = d/(2m), omega_0**2 = c/m and omega_d**2 = omega_0**2 -
    delta**2 (of either sign):
    ``Phi = exp(-delta dt) [[C + delta S, S], [-omega_0**2 S, C - delta S]]``
    with C = cos(omega_d dt), S = sin(omega_d dt)/omega_d, and
    ``Gamma = [(1 - Phi11)/c, Phi12/m]``. Checked against `zoh_matrices`;
    for a strongly damped plant (w dt >= 20, e.g. Table 1 with d = 45)
    written with the poles, where cosh overflows (checked against
    Sylvester's formula).
    """
    delta = d / (2.0 * m)
    w02 = c / m
    P, Q, ES = _zoh_terms(delta, w02, dt)
    Phi = np.empty((2, 2))  # element by element: the same code compiled or not
    Phi[0, 0], Phi[0, 1] = P, ES
    Phi[1, 0], Phi[1, 1] = -w02 * ES, Q
    Gamma = np.empty(2)
    Gamma[0], Gamma[1] = (1.0 - Phi[0, 0]) / c, Phi[0, 1] / m
    return Phi, Gamma


@jit
def zoh_step(Phi, Gamma, x, u: float):
    """Return ``Phi @ x + Gamma * u`` by explicit sums (kernel of the plant).

    Written out rather than ``@`` so that the python-control block and the
    fast driver (`rtcontrol.loops.compiled`) do the same operations in the same order
    (a BLAS call may fuse multiply and add).
    """
    n = x.shape[0]
    xn = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Phi[i, j] * x[j]
        xn[i] = acc + Gamma[i] * u
    return xn


@jit
def zoh_step_vector(Phi, Gamma, x, u):
    """Return ``Phi @ x + Gamma @ u`` by explicit sums: `zoh_step` for several
    inputs (`rtcontrol.mimo`)."""
    n, m = Gamma.shape
    xn = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Phi[i, j] * x[j]
        for j in range(m):
            acc += Gamma[i, j] * u[j]
        xn[i] = acc
    return xn


@functools.lru_cache(maxsize=256)
def oscillator_zoh_cached(m: float, d: float, c: float, dt: float):
    """`oscillator_zoh` memoised on its arguments; read-only arrays.

    A pure function of its arguments, so caching cannot change a result; the
    loop evaluates it for the same parameters on most samples.
    """
    Phi, Gamma = oscillator_zoh(m, d, c, dt)
    Phi.flags.writeable = Gamma.flags.writeable = False
    return Phi, Gamma


def zoh_matrices(A, B, dt: float):
    """Return (Phi, Gamma) of the ZOH discretisation of (A, B) at `dt`.

    Uses the matrix exponential of the block matrix [[A, B], [0, 0]] dt.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = A
    blk[:n, n:] = B
    e = scipy.linalg.expm(blk * dt)
    return e[:n, :n], e[:n, n:]


@jit
def rk4_pair(f, x, v, a0, am, a1, h: float, p):
    """Advance the state (x, v) by one classical RK4 step of size `h`.

    The one RK4 of the package: the sampled plants, the simulated user
    models and their sensitivities (`rtcontrol.design._simulation`) and
    `rk4_step` call it.

    Parameters
    ----------
    f : callable
        ``f(x, v, a, p) -> (dx/dt, dv/dt)``; jitted where the caller is.
    x, v : float or ndarray
        The state in two parts: position and velocity of an oscillator (as
        floats, so that a compiled plant allocates nothing), or a whole
        state vector and 0.0 for a first-order system.
    a0, am, a1 : float
        A value given at the stage times: `a0` at the start of the step,
        `am` at its midpoint (stages 2 and 3), `a1` at its end; the held
        input (all three equal), an interpolated input, or the time.
    h : float
        Step in s.
    p : tuple
        Parameters passed through to `f`.

    Returns
    -------
    x, v
        The state after the step (local error O(h**5)).

    Notes
    -----
    One step, no loop: numba caches a kernel that passes `f` on to a
    function calling it in a loop only as "dynamic globals" (not at all), so
    the callers loop over the sub-steps. With an array state numba does not
    cache the caller either, unless this function is inlined into it
    (`rtcontrol._jit.jit_inline` of its `interpreted` form).
    """
    k1x, k1v = f(x, v, a0, p)
    k2x, k2v = f(x + 0.5 * h * k1x, v + 0.5 * h * k1v, am, p)
    k3x, k3v = f(x + 0.5 * h * k2x, v + 0.5 * h * k2v, am, p)
    k4x, k4v = f(x + h * k3x, v + h * k3v, a1, p)
    return (x + (h / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            v + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v))




def _first_order(z, _, t, f):
    """``(z, 0.0)' = (f(t, z), 0)``: a first-order system in `rk4_pair`."""
    return f(t, z), 0.0


def rk4_step(f, t: float, x, dt: float, substeps: int):
    """Integrate dx/dt = f(t, x) over one interval `dt` by RK4.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> dx/dt``.
    t : float
        Start of the interval.
    x : array_like
        State at `t`.
    dt : float
        Interval length.
    substeps : int
        Number of equal RK4 sub-steps (global error O((dt/substeps)**4)).
    """
    h = dt / substeps
    x = np.asarray(x, dtype=float)
    for i in range(substeps):
        ti = t + i * h
        x, _ = interpreted(rk4_pair)(_first_order, x, 0.0, ti, ti + 0.5 * h, ti + h,
                                     h, f)
    return x


def sampled_plant(
    plant: ct.NonlinearIOSystem,
    dt: float,
    *,
    substeps: int | None = None,
    name: str | None = None,
) -> ct.NonlinearIOSystem:
    """Wrap a continuous plant as a discrete block with zero-order hold.

    Parameters
    ----------
    plant : `control.NonlinearIOSystem`
        Continuous-time plant (``dt=0``). If it carries a
        `rtcontrol.blocks.plants.PlantModel` in ``plant.model``, its parameters are
        frozen at each interval midpoint; if that model has an exact ZOH map
        and `substeps` is None, the map is used.
    dt : float
        Sample time in s; must be positive.
    substeps : int, optional
        RK4 sub-steps per sample. None: exact ZOH where available, else 20.
    name : str, optional
        Name of the discrete system (default: the plant's name).

    Returns
    -------
    sys : `control.NonlinearIOSystem`
        Discrete-time system with the plant's states, inputs, outputs and
        params, sample time `dt`. Output at sample k is the plant output at
        t_k (no direct feedthrough from the held input).

    Raises
    ------
    ValueError
        If `dt` is not positive or `substeps` not in [1, 1000], or the plant is not
        continuous-time.

    Examples
    --------
    >>> from rtcontrol.blocks.plants import spring_mass_damper
    >>> sys = sampled_plant(spring_mass_damper(), dt=3.6e-6)
    >>> sys.dt, sys.output_labels
    (3.6e-06, ['x', 'v', 'm', 'd', 'c'])
    """
    dt = check_positive("dt", dt)
    if not plant.isctime(strict=True):
        raise ValueError(
            f"plant must be continuous-time (dt=0); got dt={plant.dt!r}"
        )
    model = getattr(plant, "model", None)
    exact = model is not None and model.zoh is not None and substeps is None
    n_sub = (20 if substeps is None
             else check_integer("substeps", substeps, 1, MAX_SUBSTEPS))

    if exact and plant.ninputs > 1:  # several inputs: Gamma is n x m
        def updfcn(t, x, u, params):
            Phi, Gamma = model.zoh(model.parameters(t + 0.5 * dt, params), dt)
            return zoh_step_vector(Phi, Gamma, np.asarray(x, float),
                                   np.asarray(u, float))
    elif exact:
        def updfcn(t, x, u, params):
            Phi, Gamma = model.zoh(model.parameters(t + 0.5 * dt, params), dt)
            return zoh_step(Phi, Gamma, np.asarray(x, float), float(u[0]))
    elif model is not None and getattr(model, "step", None) is not None:
        def updfcn(t, x, u, params):  # the plant's compiled RK4 kernel
            return model.step(x, u, model.parameters(t + 0.5 * dt, params), dt, n_sub)
    elif model is not None:
        def updfcn(t, x, u, params):
            p = model.parameters(t + 0.5 * dt, params)
            return rk4_step(lambda s, z: model.rhs(z, u, p), t, x, dt, n_sub)
    else:
        def updfcn(t, x, u, params):
            return rk4_step(
                lambda s, z: np.asarray(plant.updfcn(s, z, u, params), float),
                t, x, dt, n_sub)

    if model is not None:
        def outfcn(t, x, u, params):
            return model.output(x, u, model.parameters(t + 0.5 * dt, params))
    else:
        def outfcn(t, x, u, params):
            return plant.outfcn(t, x, u, params)

    sampled = ct.nlsys(
        updfcn, outfcn, dt=dt, name=plant.name if name is None else name,
        inputs=plant.input_labels, outputs=plant.output_labels,
        states=plant.state_labels, params=dict(plant.params),
    )
    declared = declared_initial_state(plant)
    return sampled if declared is None else declare_initial_state(sampled, declared)
