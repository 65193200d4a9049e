"""The two-mass model's kernels (`rtcontrol._modal`) against SciPy.

References: `scipy.linalg.expm` of the block matrix (the ZOH), LAPACK's
eigenvalues of the state matrix, `scipy.signal.place_poles` (the placed
poles, not its gain: a 4-state, 2-output placement has a family of gains)
and `scipy.linalg.eigh(K, M)` for the shapes, on a grid of chains around the
loop's default (modes 16 % apart) up to nearly coincident modes and heavy
damping, where the closed forms give way to LAPACK.
"""

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from rtcontrol import _modal
from rtcontrol.mimo import mechanical_state_space, modal_analysis, twomass_matrices
from rtcontrol.sampling import zoh_matrices

DT = 3.6e-6
BASE = (100e-9, 120e-9, 30.0, 4.0, 30.0, 3e-5, 3e-5)

# the default; a weak and a strong coupling; unequal masses; modes 0.3 %
# apart; heavy damping (zeta 0.3); one mode overdamped (LAPACK's branch)
CHAINS = [BASE, (100e-9, 120e-9, 30.0, 0.05, 30.0, 3e-5, 3e-5),
          (100e-9, 120e-9, 30.0, 40.0, 30.0, 3e-5, 3e-5),
          (50e-9, 300e-9, 10.0, 4.0, 90.0, 1e-5, 8e-5),
          (100e-9, 100e-9, 30.0, 0.05, 30.3, 3e-5, 3e-5),
          (100e-9, 120e-9, 30.0, 4.0, 30.0, 1e-3, 1e-3)]


@pytest.mark.parametrize("theta", CHAINS + [(100e-9, 120e-9, 30.0, 4.0, 30.0, 1e-2, 3e-5)])
def test_zoh_in_the_eigenbasis_is_expm(theta):
    A, B, _ = mechanical_state_space(*twomass_matrices(*theta))
    Phi0, Gam0 = zoh_matrices(A, B, DT)
    Phi, Gam = _modal.twomass_zoh(np.array(theta), DT)
    # the eigenvector basis of a 4 x 4 map: rounding times its condition
    # (at most ~1e3 for modes 0.3 % apart), 1e-11 of the entries' scale
    np.testing.assert_allclose(Phi, Phi0, rtol=0, atol=1e-11 * np.abs(Phi0).max())
    np.testing.assert_allclose(Gam, Gam0, rtol=0, atol=1e-11 * np.abs(Gam0).max())


@pytest.mark.parametrize("theta", CHAINS)
def test_modal_quantities_are_lapacks_eigenvalues(theta):
    om, ze, phi = modal_analysis(*twomass_matrices(*theta))
    q = _modal.modal_quantities(np.array(theta))
    # Newton polished to 1e-15 |s|; the damping ratio is Re/|s| of the same root
    np.testing.assert_allclose(q[:2], om, rtol=1e-12)
    np.testing.assert_allclose(q[2:], ze, rtol=1e-9, atol=1e-14)
    shapes = _modal.mode_shapes(np.array(theta))
    np.testing.assert_allclose(shapes, phi, rtol=1e-9, atol=1e-12 * np.abs(phi).max())


def test_a_mode_that_does_not_oscillate_is_nan():
    theta = np.array([100e-9, 120e-9, 30.0, 4.0, 30.0, 1.0, 3e-5])  # mass 1 overdamped
    q = _modal.modal_quantities(theta)
    assert np.isnan(q).all()


# the YT method's robustness iteration does not converge for pairs this close
# to z = 1 and says so; its placed poles are what is compared
@pytest.mark.filterwarnings("ignore:Convergence was not reached")
@pytest.mark.parametrize("theta", CHAINS[:5])
@pytest.mark.parametrize("obs_ratio", [0.05, 0.43, 2.0])
def test_pole_pairs_are_placed_as_scipy_places_them(theta, obs_ratio):
    theta = np.array(theta)
    Phi, _ = _modal.twomass_zoh(theta, DT)
    omega = _modal.modal_quantities(theta)[:2]
    rate = obs_ratio * omega
    shapes = _modal.mode_shapes(theta)
    L = _modal.place_pole_pairs(Phi, omega, rate, shapes, DT)
    want = np.sort_complex(np.concatenate([np.exp((-rate + 1j * omega) * DT),
                                           np.exp((-rate - 1j * omega) * DT)]))
    C = np.eye(2, 4)
    got = np.sort_complex(np.linalg.eigvals(Phi - L @ C))
    ref = scipy.signal.place_poles(Phi.T, C.T, want, maxiter=2).gain_matrix.T
    ref_got = np.sort_complex(np.linalg.eigvals(Phi - ref @ C))
    # poles at |z| ~ 0.9-1 of a 4 x 4 map: rounding times the closed loop's
    # eigenvector condition (nearly coincident pairs: up to ~1e5), 1e-8
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ref_got, want, rtol=0, atol=1e-8)


def test_the_model_in_use_is_rebuilt_only_when_theta_changes():
    theta = np.array(BASE)
    xm = np.full(_modal.MODEL_SIZE, np.nan)
    _modal.model_refresh(xm, theta, DT, 0.43)
    Phi, Gam, Lo, omega, shapes = _modal.twomass_model(theta, DT, 0.43)
    np.testing.assert_array_equal(xm[7:23], Phi.ravel())
    np.testing.assert_array_equal(xm[31:39], Lo.ravel())
    xm[40] = -1.0  # a marker: an unchanged theta leaves the model alone
    _modal.model_refresh(xm, theta, DT, 0.43)
    assert xm[40] == -1.0
    theta[0] *= 1.1
    _modal.model_refresh(xm, theta, DT, 0.43)
    assert xm[0] == theta[0] and xm[40] == _modal.twomass_model(theta, DT, 0.43)[3][1]
