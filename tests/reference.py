"""Reference data built independently of rtcontrol: solve_ivp, held inputs."""

import numpy as np
import scipy.integrate
import scipy.signal


def simulate_held(rhs, t, u, x0, rtol=1e-12, atol=1e-14):
    """Integrate dx/dt = rhs(x, u_k) with u_k held over [t_k, t_{k+1}) (DOP853).

    Returns the states at the samples, shape (len(t), len(x0)).
    """
    x = np.empty((len(t), len(x0)))
    x[0] = x0
    for k in range(len(t) - 1):
        sol = scipy.integrate.solve_ivp(
            lambda s, z: rhs(z, u[k]), (t[k], t[k + 1]), x[k], method="DOP853",
            rtol=rtol, atol=atol)
        x[k + 1] = sol.y[:, -1]
    return x


def multisine(t, parts):
    """Sum of a * sin(w t + p) for (a, w, p) in parts."""
    return sum(a * np.sin(w * t + p) for a, w, p in parts)


def duffing_rhs(D, eps, a2, a3, p0=0.0):
    def rhs(z, u):
        x, v = z
        return [v, u - p0 - 2 * D * v - x - eps * (a2 * x * x + a3 * x**3)]
    return rhs


def vanderpol_rhs(alpha):
    def rhs(z, u):
        x, v = z
        return [v, u + alpha * (1 - x * x) * v - x]
    return rhs


def linear_rhs(m, d, c):
    def rhs(z, u):
        x, v = z
        return [v, (u - d * v - c * x) / m]
    return rhs


def zoh_system(m, d, c, dt):
    """m x'' + d x' + c x = u sampled with a zero-order hold (cont2discrete)."""
    A = np.array([[0, 1], [-c / m, -d / m]])
    B, C, D = np.array([[0], [1 / m]]), np.array([[1.0, 0]]), np.zeros((1, 1))
    return scipy.signal.cont2discrete((A, B, C, D), dt, "zoh")[:4] + (dt,)


def zoh_response(m, d, c, u, dt, x0):
    """Exact samples x_k of the oscillator under the held input u (dlsim)."""
    return scipy.signal.dlsim(zoh_system(m, d, c, dt), u, x0=list(x0))[1][:, 0]
