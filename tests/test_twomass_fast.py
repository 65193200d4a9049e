"""The two-mass loop's compiled driver against its python-control loop.

Both call the same kernels in the same order (`rtcontrol.loops.twomass_fast`),
so every recorded signal is equal bit for bit: through the parameter steps,
under sensor noise, with one mode tracked. The criteria of the loop are
checked on the compiled engine in tests/test_twomass_loop.py.
"""

import numpy as np
import pytest

from rtcontrol.loops.twomass import simulate_twomass
from rtcontrol.loops.twomass_fast import sample_outputs, simulate_twomass_fast
from rtcontrol.scenarios import TwoMassScenario


def _equal(a, b):
    assert a.signals.keys() == b.signals.keys()
    for k in a.signals:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("settings, noise, seed", [
    ({}, 0.0, None),  # both steps (m1 at 2 ms, c12 at 4 ms)
    ({}, 2e-5, 1),  # 60 dB
    ({"modes": "2", "N_exc": 40, "L": 200, "offset": 0}, 0.0, None),
    # every fault on both channels: dropouts, spikes (the gate), an ADC, an
    # offset (estimated) and a drift, both force limits
    ({"y_dropout": 0.05, "y_outlier": (0.01, 5.0), "y_bits": 16, "y_offset": 2e-4,
      "y_drift": 1e-2, "u_max": 0.028, "u_hidden_max": 0.025}, 2e-5, 3),
])
def test_engines_agree_bit_for_bit(settings, noise, seed):
    s = TwoMassScenario(t_sim=0.006, **settings)
    fast = simulate_twomass_fast(s, noise=noise, seed=seed, progress=False)
    ref = simulate_twomass(s, noise=noise, seed=seed, progress=False)
    _equal(fast, ref)
    assert np.any(np.diff(fast["m1"]) != 0)  # the run crossed a step
    assert np.nanmax(fast["held"]) == 1 and np.nanmin(fast["held"]) == 0


def test_the_chunks_do_not_change_the_run():
    s = TwoMassScenario(t_sim=0.003)
    _equal(simulate_twomass_fast(s, noise=2e-5, seed=3, chunks=1, progress=False),
           simulate_twomass_fast(s, noise=2e-5, seed=3, chunks=7, progress=False))


def test_the_sample_writes_the_blocks_ports():
    from rtcontrol.loops.assembly import loop_parts

    names = sample_outputs(loop_parts(TwoMassScenario()))
    assert names[:6] == ["u1", "u2", "qhat1", "qhat2", "vhat1", "vhat2"]
    assert names[-12:] == ["m1_f", "m2_f", "c1_f", "c12_f", "c2_f", "d1_f", "d2_f", "held",
                           "ok1", "ok2", "sat1", "sat2"]
