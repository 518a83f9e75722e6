"""Running a diagram: chunked advance, progress bar, divergence stop.

`simulate` advances a Drake `Simulator` in chunks so that a long run shows
progress on stderr and a diverging run is stopped close to where it went
wrong, with a message that says when and which signal (`SimulationDiverged`).
Three ways a run stops early, told apart:

- `SimulationDiverged`: the state left the physically meaningful region
  (the `check` says so, after a chunk or after an exception inside a
  system);
- `SimulationFailed`: any other exception inside a system (a bug, a bad
  input): it names the system and keeps the original exception;
- `SimulationInterrupted`: ``should_stop()`` became true (SIGINT/SIGTERM/
  SIGHUP), checked before the first chunk, after each one and by a
  simulator monitor after every step (`_stop_monitor`; installed only
  once a stop is requested when ``should_stop`` offers ``on_request``,
  as `uavlab.runner.StopRequest` does: a Python call per step is ~2 % of
  a fast scenario).

Each carries ``t``, the simulated time the root context holds.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

from pydrake.systems.analysis import Simulator

from uavlab.systems.state import PITCH, ROLL, X, Y, Z


class SimulationStopped(RuntimeError):
    """A run stopped before its end; ``t`` is the last simulated time."""

    def __init__(self, message: str, t: float = float("nan")):
        super().__init__(message)
        self.t = t


class SimulationDiverged(SimulationStopped):
    """The simulation left the physically meaningful region; stopped."""


class SimulationFailed(SimulationStopped):
    """An exception inside a system that is not a divergence; ``system``
    names it (``"a system"`` when no frame of the traceback belongs to
    one), ``error`` is the original exception."""

    def __init__(self, message: str, t: float, system: str,
                 error: BaseException):
        super().__init__(message, t)
        self.system = system
        self.error = error


class SimulationInterrupted(SimulationStopped):
    """`should_stop` asked the run to stop (a signal)."""


def failing_system(error: BaseException) -> str:
    """The innermost Drake system whose method is in `error`'s traceback,
    as ``Type 'name'``; ``"a system"`` when there is none (C++ code)."""
    from pydrake.systems.framework import System

    found = None
    tb = error.__traceback__
    while tb is not None:
        obj = tb.tb_frame.f_locals.get("self")
        if isinstance(obj, System):
            found = obj
        tb = tb.tb_next
    if found is None:
        return "a system"
    name = found.get_name()
    return f"{type(found).__name__} '{name}'" if name else type(
        found).__name__


# Drake's integrators give up with these words when the state blows up.
_INTEGRATOR_BLOWUP = ("step size", "minimum step", "error control")


@dataclass(frozen=True)
class TruthLimits:
    """What counts as diverged for a flying vehicle's 12-state."""

    max_tilt: float = math.pi / 2  # roll or pitch past 90 deg [rad]
    min_altitude: float = -0.05  # below the ground plane z=0 [m]
    max_distance: float = 1e4  # from the origin [m]


def check_state(state, limits: TruthLimits = TruthLimits(),
                name: str = "truth") -> str | None:
    """The reason a 12-state `[x y z φ θ ψ ...]` is diverged, else None."""
    labels = ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz",
              "roll rate", "pitch rate", "yaw rate")
    for i, v in enumerate(state):
        if not math.isfinite(v):
            return f"{name} {labels[i] if i < 12 else i} is {v}"
    for i, label in ((ROLL, "roll"), (PITCH, "pitch")):
        if abs(state[i]) > limits.max_tilt:
            return (f"{name} {label} = {math.degrees(state[i]):.1f} deg, past "
                    f"{math.degrees(limits.max_tilt):.0f} deg")
    if state[Z] < limits.min_altitude:
        return (f"{name} z = {state[Z]:.3f} m: ground penetration (below "
                f"{limits.min_altitude} m)")
    if max(abs(state[X]), abs(state[Y]), abs(state[Z])) > limits.max_distance:
        return f"{name} position beyond {limits.max_distance} m"
    return None


def truth_check(system, port_name: str = "state",
                limits: TruthLimits = TruthLimits(), name: str = "truth"):
    """A `check` for `simulate` reading a 12-state output port of `system`."""
    port = system.GetOutputPort(port_name)

    def check(root_context):
        context = system.GetMyContextFromRoot(root_context)
        return check_state(port.Eval(context), limits, name)

    return check


def _classify(error: BaseException, root, check, t0: float,
              target: float) -> SimulationStopped:
    """An exception from `AdvanceTo` as a divergence (the state is
    rejected, or the integrator gave up) or a failure of one system."""
    now = root.get_time()
    text = str(error).strip()
    first = text.splitlines()[0] if text else type(error).__name__
    where = (f"between t = {t0:.3f} s and {target:.3f} s (last state at "
             f"{now:.3f} s)")
    reason = None
    if check is not None:
        try:
            reason = check(root)
        except Exception:  # noqa: BLE001 - a state the check cannot read
            reason = None
    if reason or any(w in text.lower() for w in _INTEGRATOR_BLOWUP):
        detail = f"{reason}; {first}" if reason else first
        return SimulationDiverged(f"{where}: {detail}", now)
    system = failing_system(error)
    return SimulationFailed(
        f"{system} raised {type(error).__name__} at t = {now:.3f} s: {first}",
        now, system, error)


class _Progress:
    """A one-line progress bar on stderr, shown once a run takes > 2 s."""

    def __init__(self, label: str | None, duration: float):
        self.label = label
        self.duration = duration
        self.start = time.perf_counter()
        self.shown = False
        # On a terminal the bar redraws in place; into a file or a pipe it
        # writes one line per tenth of the run instead of every chunk.
        self.tty = sys.stderr.isatty()
        self.next_tenth = 0

    def update(self, t: float) -> None:
        if self.label is None:
            return
        elapsed = time.perf_counter() - self.start
        if elapsed < 2.0 and not self.shown:
            return
        frac = min(1.0, t / self.duration) if self.duration > 0 else 1.0
        if not self.tty:
            if int(10 * frac) < self.next_tenth:
                return
            self.next_tenth = int(10 * frac) + 1
        self.shown = True
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        rate = t / elapsed if elapsed > 0 else float("inf")
        line = (f"{self.label} [{bar}] {t:7.1f}/{self.duration:.1f} s "
                f"({rate:.1f}x real time)")
        sys.stderr.write(("\r" + line) if self.tty else (line + "\n"))
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown and self.tty:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _stop_monitor(diagram, should_stop):
    """A `Simulator` monitor (called after every step, so within one step
    of wall time whatever the chunk) that ends `AdvanceTo` early once
    `should_stop()` is true; `simulate` then raises
    `SimulationInterrupted`. A step stays short because every number of a
    configuration is bounded (`uavlab.config.field_bounds`)."""
    from pydrake.systems.framework import EventStatus

    succeeded = EventStatus.Succeeded()

    def monitor(context):
        if should_stop():
            return EventStatus.ReachedTermination(diagram, "stop requested")
        return succeeded

    return monitor


def simulate(diagram, duration: float, *, context=None, check=None,
             progress_label: str | None = None, chunk: float = 0.5,
             realtime_rate: float = 0.0, on_chunk=None,
             should_stop=None) -> Simulator:
    """Simulates `diagram` for `duration` seconds and returns the simulator.

    `check(root_context)` runs after every `chunk` of simulated time and
    returns a reason string when the run has diverged; the run then stops
    with `SimulationDiverged`. An exception raised inside a system is a
    `SimulationDiverged` when the check then rejects the state (or Drake's
    integrator gave up on its step size), else a `SimulationFailed` naming
    the system. `should_stop()` true before a chunk or after any step (a
    monitor; with ``should_stop.on_request(callback)``, installed by the
    callback) stops the run with `SimulationInterrupted`.
    `realtime_rate` > 0 paces the run (live mode); `on_chunk(t)` is called
    after each chunk (live mode's polling of user input).
    """
    simulator = Simulator(diagram, context)
    if realtime_rate > 0:
        simulator.set_target_realtime_rate(realtime_rate)
    simulator.Initialize()
    release = None
    if should_stop is not None:
        monitor = _stop_monitor(diagram, should_stop)
        on_request = getattr(should_stop, "on_request", None)
        if on_request is None:
            simulator.set_monitor(monitor)  # asked after every step
        else:  # installed by the request (a signal handler), mid-step too
            release = on_request(lambda: simulator.set_monitor(monitor))
    root = simulator.get_context()
    progress = _Progress(progress_label, duration)
    t = root.get_time()
    end = t + duration
    try:
        if check is not None:
            reason = check(root)
            if reason:
                raise SimulationDiverged(f"at t = {t:.3f} s: {reason}", t)
        while t < end - 1e-12:
            if should_stop is not None and should_stop():
                raise SimulationInterrupted(f"interrupted at t = {t:.3f} s",
                                            t)
            target = min(end, t + chunk)
            try:
                simulator.AdvanceTo(target)
            except SimulationStopped:
                raise
            except Exception as e:  # noqa: BLE001 - classified below
                raise _classify(e, root, check, t, target) from e
            t = root.get_time()
            if should_stop is not None and should_stop():  # the monitor
                raise SimulationInterrupted(f"interrupted at t = {t:.3f} s",
                                            t)
            if check is not None:
                reason = check(root)
                if reason:
                    raise SimulationDiverged(
                        f"at t = {t:.3f} s (checked every {chunk} s): "
                        f"{reason}", t)
            if on_chunk is not None:
                on_chunk(t)
            progress.update(t)
    finally:
        progress.close()
        if release is not None:
            release()
    return simulator
