"""`simulate`'s stop check: a stop requested inside a step (as a signal
handler runs, in whatever system callback is executing) ends the run
after that step, whether ``should_stop`` is a plain callable (asked after
every step) or offers ``on_request`` (the check installed by the request,
`uavlab.runner.StopRequest`)."""

import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from uavlab.runner import StopRequest
from uavlab.simulate import SimulationInterrupted, simulate

PERIOD = 0.01
STOP_AT = 37  # the tick whose update requests the stop


class _Ticker(LeafSystem):
    """Counts its ticks; calls ``request()`` at tick `STOP_AT`."""

    def __init__(self, request):
        super().__init__()
        self.request = request
        self.ticks = 0
        self.DeclarePeriodicDiscreteUpdateEvent(PERIOD, 0.0, self._tick)

    def _tick(self, context, discrete_state):
        self.ticks += 1
        if self.ticks == STOP_AT:
            self.request()


def _diagram(request):
    b = DiagramBuilder()
    ticker = b.AddSystem(_Ticker(request))
    return b.Build(), ticker


class _Flag:
    def __init__(self):
        self.asked = False

    def __call__(self):
        return self.asked


@pytest.mark.parametrize("kind", ["callable", "on_request"])
def test_a_stop_requested_mid_chunk_ends_the_run_after_that_step(kind):
    if kind == "callable":
        flag = _Flag()
        request = lambda: setattr(flag, "asked", True)  # noqa: E731
    else:
        flag = StopRequest()
        request = lambda: flag._handle(2, None)  # SIGINT's handler
    diagram, ticker = _diagram(request)
    with pytest.raises(SimulationInterrupted) as e:
        simulate(diagram, 10.0, chunk=5.0, should_stop=flag)
    # tick STOP_AT is at t = (STOP_AT - 1) PERIOD; its step ends at the
    # next event time, where the monitor stops the run (not at the
    # chunk's end, 5 s)
    assert e.value.t == pytest.approx(STOP_AT * PERIOD)
    assert ticker.ticks == STOP_AT


def test_on_request_is_released_after_the_run():
    flag = StopRequest()
    diagram, _ = _diagram(lambda: None)
    simulate(diagram, 0.2, should_stop=flag)
    assert flag._wakers == []
    assert not flag()
