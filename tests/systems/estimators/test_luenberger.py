import math

import numpy as np
import pytest

import uavlab.systems.estimators.luenberger as dut


def test_default_gains_eigenvalues_inside_unit_circle():
    p = dut.LuenbergerParams()
    eig = np.linalg.eigvals(dut.error_matrix(p.L1, p.L2, p.period))
    assert max(abs(eig)) < 1.0
    assert eig == pytest.approx([math.exp(-10 * p.period)] * 2, abs=1e-3)


def test_pole_placement_puts_eigenvalues_where_asked():
    for poles in [(0.9, 0.8), (0.95 + 0.03j, 0.95 - 0.03j), (0.5, 0.5)]:
        L1, L2 = dut.gains_from_poles(poles, 0.01)
        eig = np.sort_complex(np.linalg.eigvals(dut.error_matrix(L1, L2,
                                                                 0.01)))
        assert eig == pytest.approx(np.sort_complex(np.array(poles)),
                                    abs=1e-6)


def test_unstable_gains_are_rejected():
    with pytest.raises(ValueError, match="must be < 1"):
        dut.LuenbergerParams(period=0.005, L1=2.5, L2=0.0)


def test_converges_to_the_true_speed_of_a_ramp():
    p = dut.LuenbergerParams()
    z_hat, zd_hat = 0.0, 0.0
    for k in range(400):
        z = 1.0 + 0.3 * k * p.period
        z_hat, zd_hat = dut.observer_step(z_hat, zd_hat, z, 0.0, p)
    assert zd_hat == pytest.approx(0.3, abs=1e-3)


def test_speed_noise_from_1cm_altimeter_noise():
    p = dut.LuenbergerParams()
    rng = np.random.default_rng(0)
    z_hat, zd_hat, out = 0.0, 0.0, []
    for k in range(4000):
        z_hat, zd_hat = dut.observer_step(z_hat, zd_hat,
                                          rng.normal(0, 0.01), 0.0, p)
        out.append(zd_hat)
    # The docstring's claim: ~4 cm/s speed noise for 1 cm altitude noise.
    assert 0.01 < np.std(out[500:]) < 0.08


def test_nan_measurement_does_not_poison_the_state():
    p = dut.LuenbergerParams()
    z, zd = dut.observer_step(1.0, 0.5, math.nan, 0.0, p)
    assert z == pytest.approx(1.0 + 0.5 * p.period) and zd == 0.5


def test_system_matches_the_core():
    p = dut.LuenbergerParams()
    system = dut.AltitudeObserver(p, initial_altitude=1.0)
    context = system.CreateDefaultContext()
    system.GetInputPort("altitude").FixValue(context, [1.2])
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    expected = dut.observer_step(1.0, 0.0, 1.2, 0.0, p)
    assert state.get_vector().get_value() == pytest.approx(expected)
    context.SetDiscreteState(state.get_vector().get_value())
    assert system.GetOutputPort("altitude_rate").Eval(context)[0] == \
        pytest.approx(expected[1])
