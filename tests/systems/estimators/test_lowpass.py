import math

import numpy as np
import pytest
from scipy import signal

import uavlab.systems.estimators.lowpass as dut


def test_design_has_order_4_and_cutoff_8hz():
    p = dut.ChebyshevParams()
    a, b = dut.chebyshev_coefficients(p)
    assert len(a) == 5 and len(b) == 4
    # Chebyshev I: the gain at the cutoff is exactly -ripple dB.
    w, h = signal.freqz(a, np.r_[1.0, -b], worN=[8.0, 1.0, 30.0], fs=p.rate)
    gain_db = 20 * np.log10(abs(h))
    assert gain_db[0] == pytest.approx(-p.ripple, abs=1e-6)
    assert gain_db[1] > -p.ripple - 1e-6   # passband within the ripple
    assert gain_db[2] < -30.0              # stopband well attenuated
    poles = np.roots(np.r_[1.0, -b])
    assert max(abs(poles)) < 1.0


def test_filter_step_matches_lfilter():
    p = dut.ChebyshevParams()
    a, b = dut.chebyshev_coefficients(p)
    rng = np.random.default_rng(0)
    x = rng.normal(size=300)
    y = np.zeros_like(x)
    ins, outs = [0.0] * 4, [0.0] * 4
    for k, xk in enumerate(x):
        y[k] = dut.filter_step(xk, ins, outs, a, b)
        ins = [xk] + ins[:-1]
        outs = [y[k]] + outs[:-1]
    assert y == pytest.approx(signal.lfilter(a, np.r_[1.0, -b], x))


def test_delay_is_about_50_ms():
    p = dut.ChebyshevParams()
    a, b = dut.chebyshev_coefficients(p)
    w, gd = signal.group_delay((a, np.r_[1.0, -b]), w=[0.5], fs=p.rate)
    assert 0.04 < gd[0] / p.rate < 0.07


def test_system_estimates_a_ramp_speed_and_ignores_nan():
    p = dut.ChebyshevParams()
    system = dut.ChebyshevAltitudeRate(p)
    context = system.CreateDefaultContext()
    port = system.GetInputPort("altitude")
    for k in range(200):
        port.FixValue(context, [0.5 + 0.2 * k * p.period])
        state = system.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(state.get_vector().get_value())
    rate = system.GetOutputPort("altitude_rate").Eval(context)[0]
    # An even-order Chebyshev I has a DC gain of -ripple dB: the thesis's
    # "attenuates a little bit the signal amplitude" (Fig. 5-6).
    assert rate == pytest.approx(0.2 * 10 ** (-p.ripple / 20), rel=1e-3)
    before = context.get_discrete_state_vector().CopyToVector()
    port.FixValue(context, [math.nan])
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    assert state.get_vector().get_value() == pytest.approx(before)


def test_kept_designs_are_scipys():
    """The designs kept as numbers (no scipy.signal import at start-up)
    are cheby1's for their parameters, to rounding; others are designed."""
    for order, ripple, cutoff, rate in dut._DESIGNS:
        p = dut.ChebyshevParams(order=order, ripple=ripple, cutoff=cutoff,
                                rate=rate)
        a, b = dut.chebyshev_coefficients(p)
        a_ref, b_ref = dut.designed_coefficients(p)
        np.testing.assert_allclose(a, a_ref, rtol=1e-13, atol=0)
        np.testing.assert_allclose(b, b_ref, rtol=1e-13, atol=0)
        assert a.shape == (order + 1,) and b.shape == (order,)
    other = dut.ChebyshevParams(cutoff=6.0, rate=75.0)
    for got, want in zip(dut.chebyshev_coefficients(other),
                         dut.designed_coefficients(other)):
        np.testing.assert_array_equal(got, want)
