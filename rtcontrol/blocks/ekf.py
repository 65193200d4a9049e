"""Extended Kalman filter baseline (filterpy) for both loops.

The paper compares its estimators with the extended Kalman filter
(Section 4.4). `ekf_estimator` is a joint state-and-parameter EKF built on
`filterpy.kalman.ExtendedKalmanFilter`: the state (x, v) is augmented with
the unknown parameters, modelled as random walks. One block replaces both
the parameter estimator and the observer, with their output names
(``xhat, vhat, m_hat, ...`` / ``a2_hat, ...``), so safety logic and
controller are unchanged.

Parameterisation (a deliberate choice, not m, d, c):

- linear oscillator: theta = (omega_0**2, 2 delta, 1/m), i.e. the model
  x'' = -theta_1 x - theta_2 x' + theta_3 u. It is linear in theta, so the
  Jacobians are exact and simple; and with a single steady harmonic the data
  fix omega_0 and d = theta_2/theta_3 (Section 5.1), which are exactly what
  the controller uses (Omega = omega_0, force j d Omega xhat). m and c are
  reported as 1/theta_3 and theta_1/theta_3, separately identified only
  during transients;
- modified Duffing oscillator (6): theta = (a2, a3), D and eps known.

Discretisation consistent with the zero-order-hold plant: the mean is
propagated by RK4 over the sample with u held (`substeps` sub-steps), and the
transition Jacobian F by integrating the variational equation dPsi/dt =
J(z) Psi alongside (the exact derivative of the discrete map), with J the
analytic Jacobian of the augmented dynamics.

Tuning a user can follow (all settings of the scenario, ``--set``):

- R = max(noise**2, (r_floor * x0)**2): the sensor variance, with a floor so
  that noise-free runs stay well conditioned;
- Q: parameter random walks with relative standard deviation `q_theta` per
  oscillation period, Q_theta = (q_theta * |theta_scale|)**2 * dt / T0,
  T0 = 2 pi / omega_0; no process noise on (x, v) (the plant model is exact);
- P0: position variance R, velocity (omega_0 x0)**2, parameters
  (p0_theta * |theta_scale|)**2.

The filter's x and P live in the block state (P flattened): a filterpy
object is filled from the state, stepped, and read back, so the block is a
pure function of (t, x, u, params).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from .._validation import check_integer, check_positive
from ..initial import declare_initial_state
from ..models import duffing_force
from ..estimators._se import SE_UNBOUNDED, bounded_se
from ..sampling import rk4_step

__all__ = ["EKFModel", "EKF_INPUTS", "duffing_ekf", "duffing_ekf_model", "ekf_estimator",
           "ekf_initial_state", "ekf_se", "ekf_step", "ekf_tuning", "linear_ekf",
           "linear_ekf_model"]


class EKFModel:
    """Augmented continuous dynamics z' = f(z, u) with analytic Jacobian.

    Attributes
    ----------
    n : int
        Dimension of z = (x, v, theta).
    f, jac : callable
        ``f(z, u) -> dz/dt`` and ``jac(z, u) -> df/dz`` (known constants are
        bound in the closures).
    outputs : callable
        ``outputs(z) -> tuple`` of the reported parameter estimates.
    names : tuple of str
        Names of the reported parameters (signals ``f'{name}_hat'``).
    theta_scale : ndarray
        Typical magnitude of each parameter in theta, for Q and P0.
    gradients : callable
        ``gradients(theta) -> ndarray (n_se, len(theta))``: the gradient of
        each quantity with a standard error (signals ``f'{name}_se'``) with
        respect to theta, for the delta method (`ekf_se`).
    se_names : tuple of str
        Those quantities: the reported parameters, and omega_0 (``'w0'``)
        for the linear model.
    """

    def __init__(self, n, f, jac, outputs, names, theta_scale, gradients=None,
                 se_names=None):
        self.n, self.f, self.jac, self.outputs = n, f, jac, outputs
        self.names = tuple(names)
        self.theta_scale = np.asarray(theta_scale, dtype=float)
        k = len(self.theta_scale)
        self.gradients = gradients or (lambda theta: np.eye(k))
        self.se_names = tuple(se_names or names)


def linear_ekf_model(m: float, d: float, c: float) -> EKFModel:
    """EKF model of eq. (1) with theta = (omega_0**2, 2 delta, 1/m).

    `m`, `d`, `c` are the nominal values that set the parameter scales.
    """
    def f(z, u):
        x, v, w2, g, b = z
        return np.array([v, -w2 * x - g * v + b * u, 0.0, 0.0, 0.0])

    def jac(z, u):
        x, v, w2, g, b = z
        J = np.zeros((5, 5))
        J[0, 1] = 1.0
        J[1] = (-w2, -g, -x, -v, u)
        return J

    def outputs(z):
        w2, g, b = z[2:]
        return 1.0 / b, g / b, w2 / b  # m, d, c

    def gradients(theta):  # of m = 1/b, d = g/b, c = w2/b, omega_0 = sqrt(w2)
        w2, g, b = theta
        return np.array([[0.0, 0.0, -1.0 / b**2], [0.0, 1.0 / b, -g / b**2],
                         [1.0 / b, 0.0, -w2 / b**2],
                         [0.5 / math.sqrt(w2) if w2 > 0 else math.inf, 0.0, 0.0]])

    scale = (c / m, d / m, 1.0 / m)
    return EKFModel(5, f, jac, outputs, ("m", "d", "c"), scale, gradients,
                    ("m", "d", "c", "w0"))


def duffing_ekf_model(D: float, eps: float, scale=(2.0, 3.0)) -> EKFModel:
    """EKF model of eq. (6) with theta = (a2, a3); D and eps known."""
    def f(z, u):
        x, v, a2, a3 = z
        return np.array([v, u - 2 * D * v - x - duffing_force(x, a2, a3, eps),
                         0.0, 0.0])

    def jac(z, u):
        x, v, a2, a3 = z
        J = np.zeros((4, 4))
        J[0, 1] = 1.0
        J[1] = (-1.0 - eps * (2 * a2 * x + 3 * a3 * x * x), -2 * D,
                -eps * x * x, -eps * x**3)
        return J

    return EKFModel(4, f, jac, lambda z: (z[2], z[3]), ("a2", "a3"), scale)


def _transition(model: EKFModel, z, u: float, dt: float, substeps: int):
    """Mean and Jacobian of the one-sample map (RK4 with variational eq.)."""
    n = model.n

    def rhs(t, s):
        zz, Psi = s[:n], s[n:].reshape(n, n)
        return np.concatenate([model.f(zz, u), (model.jac(zz, u) @ Psi).ravel()])

    s = rk4_step(rhs, 0.0, np.concatenate([z, np.eye(n).ravel()]), dt, substeps)
    return s[:n], s[n:].reshape(n, n)


class _EKF(ExtendedKalmanFilter):
    """filterpy's EKF with the nonlinear mean propagation of `_transition`."""

    def predict_x(self, u=0):
        self.x = self._next_mean


def ekf_step(model: EKFModel, z, P, y: float, u: float, dt: float, Q, R: float,
             substeps: int, kf: _EKF | None = None):
    """One EKF cycle: update with y_k, then predict to t_{k+1} with u_k held.

    A y_k that is NaN or inf is a lost sample: the prediction alone.

    Parameters
    ----------
    model : EKFModel
    z, P : ndarray
        Prior mean and covariance at t_k.
    y, u : float
        Measurement at t_k and input held over [t_k, t_{k+1}).
    dt : float
        Sample time.
    Q : ndarray
        Process noise covariance per sample.
    R : float
        Measurement noise variance.
    substeps : int
        RK4 sub-steps of the prediction.
    kf : filterpy EKF, optional
        A scratch filter object (filled from z, P here; reused for speed).

    Returns
    -------
    z_next, P_next : ndarray
        Prior at t_{k+1}.
    """
    n = model.n
    if kf is None:
        kf = _EKF(dim_x=n, dim_z=1)
    H = np.zeros((1, n))
    H[0, 0] = 1.0
    kf.x = np.asarray(z, float).reshape(n, 1).copy()
    kf.P = np.asarray(P, float).reshape(n, n).copy()
    kf.R = np.array([[R]])
    kf.Q = Q
    if math.isfinite(y):  # a lost sample (NaN, inf): predict without correcting
        kf.update(np.array([[y]]), HJacobian=lambda x: H, Hx=lambda x: x[0:1])
    mean, F = _transition(model, kf.x[:, 0], u, dt, substeps)
    kf.F = F
    kf._next_mean = mean.reshape(n, 1)
    kf.predict()
    P_next = 0.5 * (kf.P + kf.P.T)  # keep it symmetric against rounding
    return kf.x[:, 0].copy(), P_next


def ekf_se(model: EKFModel, z, P) -> np.ndarray:
    """Standard errors of ``model.se_names`` from the filter's covariance:
    sqrt(g^T P_theta g) with g each quantity's gradient in theta (delta
    method; exact for the Duffing model's a2, a3, which are theta). The
    parameters' random walk (``Q``) inflates P by design. `SE_UNBOUNDED`
    where not finite (`rtcontrol.estimators._se`)."""
    k = len(model.theta_scale)
    Pt = np.asarray(P, float)[-k:, -k:]
    with np.errstate(all="ignore"):
        G = model.gradients(np.asarray(z, float)[-k:])
        var = np.einsum("ij,jk,ik->i", G, Pt, G)
        se = np.sqrt(np.abs(var))
    return np.array([bounded_se(v) for v in se])


def ekf_tuning(model: EKFModel, dt: float, *, omega_0: float, x0: float,
               noise: float, q_theta: float, r_floor: float, p0_theta: float):
    """Return (Q, R, P0) from the noise level and the expected drift."""
    n, k = model.n, len(model.theta_scale)
    T0 = 2 * math.pi / omega_0
    Q = np.zeros((n, n))
    Q[2:, 2:] = np.diag((q_theta * np.abs(model.theta_scale)) ** 2 * dt / T0)
    R = max(noise**2, (r_floor * abs(x0)) ** 2)
    P0 = np.diag([R, (omega_0 * x0) ** 2, *((p0_theta * np.abs(model.theta_scale))
                                               ** 2)[:k]])
    return Q, R, P0


def ekf_initial_state(model: EKFModel, x0: float, theta0, P0) -> np.ndarray:
    """Block state for prior mean (x0, 0, theta0) and covariance P0."""
    z0 = np.concatenate([[x0, 0.0], np.asarray(theta0, float)])
    P0 = np.asarray(P0, float)
    k = len(model.theta_scale)
    return np.concatenate([z0, P0.ravel(), [np.linalg.cond(P0[-k:, -k:]), 1.0]])


def ekf_estimator(
    dt: float,
    model: EKFModel,
    *,
    Q,
    R: float,
    substeps: int = 2,
    theta0=None,
    P0=None,
    name: str = "ekf",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the joint state-and-parameter EKF as a discrete block.

    Parameters
    ----------
    dt : float
        Sample time; must be positive.
    model : EKFModel
        `linear_ekf_model(...)` or `duffing_ekf_model(...)`.
    Q : ndarray, shape (n, n)
        Process noise per sample (see `ekf_tuning`).
    R : float
        Measurement noise variance (positive).
    substeps : int, optional
        RK4 sub-steps of the prediction.
    theta0, P0 : array_like, optional
        The prior's parameters and covariance (see `ekf_tuning`). Given
        both, the block declares its initial state for a scenario
        (`rtcontrol.initial`): `ekf_initial_state` at the scenario's x0.
    name : str, optional
        System name.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    ekf : `control.NonlinearIOSystem`
        Inputs ``['y', 'u']`` (or, given ``inputs`` of three names, a third:
        0 where the sample is not to be used, `rtcontrol.blocks.gate`; a
        non-finite y is not used either), outputs ``['xhat', 'vhat', *[f'{p}_hat'],
        'cond', 'valid', *[f'{q}_se']]``: the prior estimate at t_k (from y
        up to k-1), the reported parameters, the condition number of the
        parameter covariance, a validity flag (0 if the last step produced a
        non-finite value: the block then keeps its previous mean and
        covariance) and the standard errors of ``model.se_names`` (`ekf_se`). State: z, then P flattened, the condition number and the
        success flag of the last step; `ekf_initial_state` builds it.
    """
    dt = check_positive("dt", dt)
    check_positive("R", R)
    substeps = check_integer("substeps", substeps, 1)
    n = model.n
    Q = np.asarray(Q, float)
    kf = _EKF(dim_x=n, dim_z=1)  # scratch object, refilled from the state

    k = len(model.theta_scale)

    def updfcn(t, x, u, params):
        z, P = x[:n], x[n:n + n * n].reshape(n, n)
        y = u[0] if len(u) < 3 or u[2] > 0.5 else math.nan  # not used: predict
        try:
            with np.errstate(all="ignore"):
                z1, P1 = ekf_step(model, z, P, y, u[1], dt, Q, R, substeps, kf)
                ev = np.linalg.eigvalsh(P1[n - k:, n - k:])  # P is symmetric
                cond = float(ev[-1] / ev[0]) if ev[0] > 0 else math.inf
        except (np.linalg.LinAlgError, FloatingPointError, OverflowError):
            z1 = P1 = None
        if z1 is None or not (np.all(np.isfinite(z1)) and np.all(np.isfinite(P1))):
            failed = x.copy()  # keep the last finite estimate, flag the failure
            failed[-1] = 0.0
            return failed
        cond = cond if math.isfinite(cond) else 0.0
        return np.concatenate([z1, P1.ravel(), [cond, 1.0]])

    def outfcn(t, x, u, params):
        z = x[:n]
        with np.errstate(all="ignore"):
            p = np.array(model.outputs(z), float)
        valid = bool(np.all(np.isfinite(p))) and x[-1] == 1.0
        se = ekf_se(model, z, x[n:n + n * n].reshape(n, n))
        if not valid:
            p = np.zeros_like(p)
            se[:] = SE_UNBOUNDED
        return np.array([z[0], z[1], *p, x[-2], float(valid), *se])

    kwargs.setdefault("inputs", ["y", "u"])
    kwargs.setdefault("outputs", ["xhat", "vhat", *[f"{p}_hat" for p in model.names],
                                  "cond", "valid",
                                  *[f"{p}_se" for p in model.se_names]])
    states = ["xhat", "vhat"] + [f"theta[{i}]" for i in range(n - 2)] + [
        f"P[{i},{j}]" for i in range(n) for j in range(n)] + ["cond", "ok"]
    ekf = ct.nlsys(updfcn, outfcn, dt=dt, name=name, states=states, **kwargs)
    if theta0 is None or P0 is None:
        return ekf
    theta0, P0 = np.array(theta0, float), np.array(P0, float)
    return declare_initial_state(
        ekf, lambda s: ekf_initial_state(model, s.x0, theta0, P0))


#: The EKF's inputs in the loop: the gate's y_used and ok (not used: predict).
EKF_INPUTS = ["y_used", "u", "ok"]


def linear_ekf(s, noise: float = 0.0):
    """Return (block, initial block state) of the EKF tuned for `s` and `noise`.

    Model `linear_ekf_model` at the nominal parameters; Q, R, P0 by
    `ekf_tuning` from the scenario's q_theta, r_floor, p0_theta and `noise`.
    """
    nom = s.nominal
    model = linear_ekf_model(nom["m"], nom["d"], nom["c"])
    Q, R, P0 = ekf_tuning(model, s.dt, omega_0=math.sqrt(nom["c"] / nom["m"]),
                          x0=s.amplitude, noise=noise, q_theta=s.q_theta,
                          r_floor=s.r_floor, p0_theta=s.p0_theta)
    theta0 = model.theta_scale  # (omega_0**2, 2 delta, 1/m) of the nominal
    return (ekf_estimator(s.dt, model, Q=Q, R=R, inputs=EKF_INPUTS, theta0=theta0,
                          P0=P0), ekf_initial_state(model, s.x0, theta0, P0))


def duffing_ekf(s, noise: float = 0.0):
    """Return (block, initial block state) of the EKF tuned for `s` and `noise`.

    Model `duffing_ekf_model` (a2, a3 start at 0, as the estimator's do).
    """
    model = duffing_ekf_model(s.D, s.eps)
    Q, R, P0 = ekf_tuning(model, s.dt, omega_0=1.0, x0=s.amplitude, noise=noise,
                          q_theta=s.q_theta, r_floor=s.r_floor,
                          p0_theta=s.p0_theta)
    return (ekf_estimator(s.dt, model, Q=Q, R=R, inputs=EKF_INPUTS, theta0=(0.0, 0.0),
                          P0=P0), ekf_initial_state(model, s.x0, (0.0, 0.0), P0))
