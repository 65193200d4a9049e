"""The two-mass loop with the faults of a real sensor and actuator on both
channels, at 60 dB (sigma = 1e-3 x0): each fault of
`rtcontrol.studies.campaign.twomass_faults` alone, seeds 1-2 (the campaign
with seeds 1-3: benchmarks/bench_faults.py). The engines agree bit for bit
with every fault on (tests/test_twomass_fast.py), so the compiled one runs
these.
"""

import pytest


@pytest.fixture(scope="module")
def fault_rows():
    from rtcontrol.studies.campaign import twomass_fault_campaign

    return {r["fault"]: r for r in twomass_fault_campaign(seeds=(1, 2), engine="fast")}


@pytest.mark.parametrize("fault", ["none", "y_dropout", "y_offset", "u_max"])
def test_the_loop_rides_out_each_fault_at_60_dB(fault_rows, fault):
    r = fault_rows[fault]
    # asked: w <= 1e-4, zeta <= 3 % (seeds 1-3; here 1-2, the rest in
    # benchmarks/bench_faults.py); measured about 3e-6 and 1.8 % for every
    # fault, as without faults (the spread of zeta at 60 dB: a statistical margin)
    assert r["w"] <= 1e-4 and r["zeta"] <= 0.03, r
    assert r["finite"]
    if fault == "u_max":
        assert r["sat"] > 0  # the bound was reached


def test_an_offset_is_what_the_offset_estimation_is_for(fault_rows):
    # without it the windows are misfits: the loop holds its start model
    assert fault_rows["y_offset, offset=0"]["held"] > 0.9
