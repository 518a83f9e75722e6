"""The standard log groups: truth, reference, estimate, command.

Every scenario logs the same signals under the same names, so metrics,
plots, the GPS map and the consistency checks read any run alike:

- ``truth/{position, rpy, velocity, angular_velocity}``: a 12-state plant
  port (`STATE_SIGNALS`);
- ``reference/{position, velocity, acceleration}``: a 9-vector reference;
- ``<estimator>/{position, rpy, velocity, euler_rates}`` and, with the
  contract's ``state_std`` and ``valid``, ``<estimator>/{position_std,
  rpy_std, velocity_std, valid}``;
- ``gps/{position, valid, error}``: the GPS chain's fix after the
  outages (NaN when lost), its valid flag and the receiver's error; with
  glitches on (``gps.glitch_rate_hz`` > 0) also ``gps/{glitch,
  glitch_count}``, the injected glitches;
- ``command/<names>``: a controller's command vector, one name per entry
  (the names of each controller's command port below).
"""

from __future__ import annotations

from pydrake.systems.primitives import Multiplexer

from uavlab.systems.state import (
    POSITION,
    REF_ACCELERATION,
    REF_POSITION,
    REF_VELOCITY,
    RPY,
    RPY_RATES,
    VELOCITY,
)

STATE_SIGNALS = {"position": POSITION, "rpy": RPY, "velocity": VELOCITY,
                 "angular_velocity": RPY_RATES}

# the estimate (plant order), its state_std's first 9 entries, valid
ESTIMATE_SIGNALS = {"position": POSITION, "rpy": RPY, "velocity": VELOCITY,
                    "euler_rates": RPY_RATES,
                    "position_std": slice(12, 15), "rpy_std": slice(15, 18),
                    "velocity_std": slice(18, 21), "valid": 24}

REFERENCE_SIGNALS = {"position": REF_POSITION, "velocity": REF_VELOCITY,
                     "acceleration": REF_ACCELERATION}

GPS_SIGNALS = {"position": slice(0, 3), "valid": 3, "error": slice(4, 7)}
GPS_GLITCH_SIGNALS = {"glitch": 7, "glitch_count": 8}

# the entries of every controller's command port, in port order
# the AR.Drone's command: `PDPositionController`, `FaceFollowingController`,
# `SlidingModeController.ardrone_command`, `HapticTeleoperation`, the
# repulsions' ``command`` (potential field, formation, approach limit)
ARDRONE_COMMAND = ("phi_d", "theta_d", "zdot_d", "psidot_d")
# `SlidingModeController.attitude_setpoint`: the outdoor PD's set-point
ATTITUDE_SETPOINT = ("phi_d", "theta_d", "psi_d", "z_d", "zdot_d")
# `SlidingModeController.attitude_command`
ATTITUDE_COMMAND = ("thrust", "phi_d", "theta_d", "psi_d")
# `AttitudeAltitudeController`, `IdaPbcController`,
# `PayloadBaselineController`, `SwingFree3dController`: ``thrust_torque``
THRUST_TORQUE = {"thrust": 0, "torque": slice(1, 4)}


def log_truth(recorder, state_port, period: float, group: str = "truth"):
    """``truth/*`` of a 12-state plant port."""
    recorder.add(group, state_port, STATE_SIGNALS, period=period)


def log_reference(recorder, reference_port, period: float,
                  group: str = "reference"):
    """``reference/*`` of a 9-vector reference port (p, v, a)."""
    recorder.add(group, reference_port, REFERENCE_SIGNALS, period=period)


def log_estimate(builder, recorder, group: str, estimate, period: float):
    """``<group>/*`` of an estimator `Block` (or any mapping with the
    contract's ``estimated_state``, ``state_std`` and ``valid`` ports):
    the estimate, its standard deviations and its valid flag on one clock
    (one C++ Multiplexer, so the three never disagree on a sample time)."""
    mux = builder.AddNamedSystem(f"{group}_log", Multiplexer([12, 12, 1]))
    for i, name in enumerate(("estimated_state", "state_std", "valid")):
        builder.Connect(estimate[name], mux.get_input_port(i))
    recorder.add(group, mux.get_output_port(), ESTIMATE_SIGNALS,
                 period=period)


def log_command(recorder, command_port, names, period: float,
                group: str = "command"):
    """``command/<name>`` for each entry of ``command_port`` (``names``: a
    tuple above, or its first entries; or a mapping name -> columns)."""
    signals = (dict(names) if isinstance(names, dict)
               else {n: i for i, n in enumerate(names)})
    recorder.add(group, command_port, signals, period=period)


def log_gps(builder, recorder, gps, period: float, group: str = "gps"):
    """``gps/*`` (`GPS_SIGNALS`) of a GPS `Block` (`uavlab.blocks.sensors.add_gps`):
    the fix after the outages, the valid flag and the receiver's error side
    by side (one C++ Multiplexer, one clock); with the receiver's glitches
    on, their flag and count too (`GPS_GLITCH_SIGNALS`)."""
    names = ["position_fix", "position_fix_valid", "gps_error"]
    sizes, signals = [3, 1, 3], dict(GPS_SIGNALS)
    params = gps.params.get("gps") if hasattr(gps, "params") else None
    if params is not None and params.glitch_rate_hz > 0:
        names += ["gps_glitch", "gps_glitch_count"]
        sizes += [1, 1]
        signals.update(GPS_GLITCH_SIGNALS)
    mux = builder.AddNamedSystem(f"{group}_log_mux", Multiplexer(sizes))
    for i, name in enumerate(names):
        builder.Connect(gps[name], mux.get_input_port(i))
    recorder.add(group, mux.get_output_port(), signals, period=period)
