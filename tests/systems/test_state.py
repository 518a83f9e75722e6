"""uavlab.systems.state: the two 12-state orders and the reference, named once."""

import numpy as np

from uavlab.systems import state as dut


def test_the_orders_convert_both_ways():
    x = np.arange(12.0)
    chi = dut.to_thesis_order(x)
    assert np.array_equal(dut.to_plant_order(chi), x)
    assert np.array_equal(chi[dut.THESIS_POSITION], x[dut.POSITION])
    assert np.array_equal(chi[dut.THESIS_VELOCITY], x[dut.VELOCITY])
    assert np.array_equal(chi[dut.THESIS_ANGLES], x[dut.RPY])
    assert np.array_equal(chi[dut.THESIS_RATES], x[dut.RPY_RATES])


def test_the_scalar_names_lie_in_their_blocks():
    x = np.arange(12.0)
    assert [x[i] for i in (dut.X, dut.Y, dut.Z)] == list(x[dut.POSITION])
    assert [x[i] for i in (dut.ROLL, dut.PITCH, dut.YAW)] == list(x[dut.RPY])
    assert [x[i] for i in (dut.VX, dut.VY, dut.VZ)] == list(x[dut.VELOCITY])
    assert [x[i] for i in (dut.ROLL_RATE, dut.PITCH_RATE, dut.YAW_RATE)] \
        == list(x[dut.RPY_RATES])
    r = np.arange(9.0)
    assert [r[i] for i in (dut.REF_VX, dut.REF_VY, dut.REF_VZ)] \
        == list(r[dut.REF_VELOCITY])
    assert [r[i] for i in (dut.REF_AX, dut.REF_AY, dut.REF_AZ)] \
        == list(r[dut.REF_ACCELERATION])


def test_the_logs_use_the_same_layout():
    from uavlab.blocks.logs import (
        ESTIMATE_SIGNALS,
        REFERENCE_SIGNALS,
        STATE_SIGNALS,
    )

    assert STATE_SIGNALS == {"position": dut.POSITION, "rpy": dut.RPY,
                             "velocity": dut.VELOCITY,
                             "angular_velocity": dut.RPY_RATES}
    assert ESTIMATE_SIGNALS["euler_rates"] == dut.RPY_RATES
    assert REFERENCE_SIGNALS == {"position": dut.REF_POSITION,
                                 "velocity": dut.REF_VELOCITY,
                                 "acceleration": dut.REF_ACCELERATION}
