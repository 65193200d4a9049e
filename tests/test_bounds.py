"""Cramér–Rao bounds (issue 18, item 2): `rtcontrol.bounds`.

Checked against the closed form of the frequency of one real sinusoid in
white noise (Rife & Boorstyn 1974): var(omega dt) >= 24 sigma**2 /
(A**2 N (N**2 - 1)) with amplitude, phase and frequency unknown. The
loop's model with u = 0 and a negligible damping is that sinusoid (its
initial state is the unknown amplitude and phase; the decay rate is a 4th
unknown, orthogonal to the frequency to O(1/N)); the gain 1/m is then
unidentified, which leaves omega_0 = sqrt(c/m) untouched. The closed form
drops the terms sum cos(2 omega t_n + 2 phi) / N, of order 1/(N omega dt);
measured deviation 2.5/N at 1008 samples, 4.5/N at 403 (worst of three
phases): tolerance 8/N.
"""

import math

import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.bounds import crlb, crlb_window
from rtcontrol.sampling import oscillator_zoh, zoh_step

M, C, DT, A, SIGMA = 1e-7, 30.0, 3.6e-6, 0.02, 2e-5
W0 = math.sqrt(C / M)


def _free(n, d, phase):
    Phi, G = oscillator_zoh(M, d, C, DT)
    x = np.array([A * math.cos(phase), -A * W0 * math.sin(phase)])
    y = np.empty(n)
    for k in range(n):
        y[k] = x[0]
        x = zoh_step(Phi, G, x, 0.0)
    return y


@pytest.mark.parametrize("n", [403, 1008, 2015])
@pytest.mark.parametrize("phase", [0.0, 0.7, 1.9])
def test_bound_of_a_sinusoids_frequency_is_the_closed_form(n, phase):
    b = crlb_window(_free(n, 1e-9, phase), np.zeros(n), DT, M, 1e-9, C, SIGMA)
    closed = math.sqrt(24 * SIGMA**2 / (A**2 * n * (n**2 - 1))) / (W0 * DT)
    assert b["w0"] == pytest.approx(closed, rel=8 / n)


def test_bound_scales_with_the_noise_and_shrinks_with_the_window():
    y = _free(1000, 3e-5, 0.3)
    b1 = crlb_window(y, np.zeros(1000), DT, M, 3e-5, C, SIGMA)
    b2 = crlb_window(y, np.zeros(1000), DT, M, 3e-5, C, 2 * SIGMA)
    assert b2["w0"] == pytest.approx(2 * b1["w0"], rel=1e-9)
    short = crlb_window(y[:300], np.zeros(300), DT, M, 3e-5, C, SIGMA)
    assert short["w0"] > 5 * b1["w0"]  # ~ N**-1.5


def test_loop_bound_along_a_run():
    res = rt.simulate_run(rt.LinearScenario(t_sim=0.0072))
    b = crlb(res, SIGMA)
    assert b["t"].size == res.t.size // res.scenario.oe_window
    ok = np.isfinite(b["w0"])
    assert ok.sum() >= 0.6 * ok.size  # windows across the 3 steps are skipped
    # steady resonance at 60 dB over 300 samples: omega_0 to ~1e-5, d to ~1e-3
    assert np.all(b["w0"][ok] < 1e-3) and np.all(b["d"][ok] < 1e-1)
    assert np.all(b["d"][ok] > b["w0"][ok])  # d is the weaker direction


def test_bad_input_names_the_setting():
    with pytest.raises(ValueError, match="noise must be positive"):
        crlb_window(np.ones(20), np.zeros(20), DT, M, 3e-5, C, 0.0)
    with pytest.raises(ValueError, match="dt must be positive"):
        crlb_window(np.ones(20), np.zeros(20), -1.0, M, 3e-5, C, SIGMA)
