"""Euler derivative of the altitude and a Chebyshev I low-pass, (5.16)-(5.17).

(5.16): ``zd_m(k) = (z_m(k) - z_m(k - 1)) / dt``, then the 4th-order
Chebyshev type I recursive filter (5.17) at 8 Hz::

    zbar_m(k) = sum_{i=0..4} a_i zd_m(k - i) + sum_{i=1..4} b_i zbar_m(k - i)

The thesis took a_i, b_i from MATLAB's fdatool; here
:func:`chebyshev_coefficients` designs them with ``scipy.signal.cheby1``
(the scenarios' designs kept as numbers, `_DESIGNS`)
(scipy's numerator is the thesis's a_i; its denominator [1, d1..d4] gives
b_i = -d_i). The passband ripple is not stated by the thesis; 0.5 dB, a
common fdatool choice, is the default. Two properties the thesis observes in
Fig. 5-6 follow from the design: an even-order Chebyshev I has a DC gain of
-ripple dB (0.944 for 0.5 dB: "attenuates a little bit the signal
amplitude") and a low-frequency group delay of ~54 ms (10.8 samples at
200 Hz; the thesis's "about 4 steps" matches a ~75 Hz sample rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.validation import ConfigError


@dataclass(frozen=True)
class ChebyshevParams:
    """order: 4 (5.17); cutoff: 8 Hz; ripple: passband ripple [dB];
    rate: sample rate of the altitude measurement [Hz] (navdata 200 Hz)."""

    order: int = 4
    cutoff: float = 8.0
    ripple: float = 0.5
    rate: float = 200.0

    def __post_init__(self):
        if self.order < 1:
            raise ConfigError("order", "must be >= 1")
        if not 0 < self.cutoff < 0.5 * self.rate:
            raise ConfigError("cutoff", "must be in (0, rate/2) "
                             "[Hz]")
        if not self.ripple > 0:
            raise ConfigError("ripple", "must be > 0 [dB]")

    @property
    def period(self) -> float:
        return 1.0 / self.rate


# scipy.signal.cheby1's designs for the configurations the scenarios use
# (the navdata altimeter at 75 Hz, the default 200 Hz), kept as numbers:
# importing scipy.signal costs ~1 s of every run's start-up. (order, ripple
# [dB], cutoff [Hz], rate [Hz]) -> (a, b); tests pin them to scipy's.
_DESIGNS = {
    (4, 0.5, 8.0, 75.0): (
        (0.003143591904361793, 0.012574367617447173, 0.01886155142617076,
         0.012574367617447173, 0.003143591904361793),
        (2.8225099554341284, -3.355348634854358, 1.9296639958217718,
         -0.4501030993636606)),
    (4, 0.5, 8.0, 200.0): (
        (7.7184096185762e-05, 0.000308736384743048, 0.00046310457711457205,
         0.000308736384743048, 7.7184096185762e-05),
        (3.639824534558878, -5.035260720891305, 3.1344249904821635,
         -0.7402969248122843)),
}


def chebyshev_coefficients(params: ChebyshevParams):
    """(a, b) of (5.17): a (order+1,) feeds the input zd_m(k-i), b (order,)
    the past outputs zbar_m(k-i), i = 1..order."""
    key = (params.order, float(params.ripple), float(params.cutoff),
           float(params.rate))
    if key in _DESIGNS:
        a, b = _DESIGNS[key]
        return np.array(a), np.array(b)
    return designed_coefficients(params)


def designed_coefficients(params: ChebyshevParams):
    """`chebyshev_coefficients` designed by ``scipy.signal.cheby1``."""
    from scipy import signal

    num, den = signal.cheby1(params.order, params.ripple, params.cutoff,
                             btype="low", fs=params.rate)
    return num / den[0], -den[1:] / den[0]


def euler_derivative(z: float, z_prev: float, dt: float) -> float:
    """(5.16)."""
    return (z - z_prev) / dt


def filter_step(x: float, past_inputs, past_outputs, a, b) -> float:
    """(5.17) for one sample: past_* hold [k-1, k-2, ...] (plain floats)."""
    y = a[0] * x
    for i in range(len(b)):
        y += a[i + 1] * past_inputs[i] + b[i] * past_outputs[i]
    return y


class ChebyshevAltitudeRate(LeafSystem):
    """Euler derivative (5.16) of the altitude, low-passed by (5.17).

    .. pydrake_system::
        name: ChebyshevAltitudeRate
        input_ports:
        - altitude
        output_ports:
        - estimated_state
        - altitude_rate

    ``altitude`` (1): z_m [m]; ``estimated_state`` (2): [z_m, zbar_m] (the
    last accepted measurement and the filtered rate); ``altitude_rate`` (1).
    Discrete state: [z_m(k-1), zd_m(k-1..k-n), zbar_m(k-1..k-n), started].
    A NaN measurement leaves the state untouched. Before the first finite
    measurement ``estimated_state`` is NaN (nothing estimated yet);
    ``altitude_rate`` is 0 then (the filter's rest state, what a
    controller reading it acts on).
    """

    def __init__(self, params: ChebyshevParams = ChebyshevParams(), *,
                 offset: float = 0.0):
        super().__init__()
        self._params = params
        a, b = chebyshev_coefficients(params)
        self._a = [float(v) for v in a]
        self._b = [float(v) for v in b]
        self._n = params.order
        self._altitude = self.DeclareVectorInputPort("altitude", 1)
        self._state = self.DeclareDiscreteState(np.zeros(2 + 2 * self._n))
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, offset,
                                                self._update)
        self.DeclareVectorOutputPort(
            "estimated_state", 2, self._calc_state,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self.DeclareVectorOutputPort(
            "altitude_rate", 1, self._calc_rate,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._state).get_value()
        z = float(self._altitude.Eval(context)[0])
        if not math.isfinite(z):
            return
        n = self._n
        if s[-1] == 0.0:  # first sample: no derivative yet
            new = np.zeros_like(s)
            new[0], new[-1] = z, 1.0
        else:
            ins = s[1:1 + n]
            outs = s[1 + n:1 + 2 * n]
            x = euler_derivative(z, float(s[0]), self._params.period)
            y = filter_step(x, ins, outs, self._a, self._b)
            new = np.concatenate([[z], [x], ins[:-1], [y], outs[:-1], [1.0]])
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)

    def _calc_state(self, context, output: BasicVector):
        s = context.get_discrete_state(self._state).get_value()
        if s[-1] == 0.0:  # no measurement yet
            output.SetFromVector([math.nan, math.nan])
            return
        output.SetFromVector([s[0], s[1 + self._n]])

    def _calc_rate(self, context, output: BasicVector):
        s = context.get_discrete_state(self._state).get_value()
        output.SetAtIndex(0, s[1 + self._n])
