"""The standard log groups: truth, reference, estimate, command.

Every scenario logs the same signals under the same names, so metrics,
plots, the GPS map and the consistency checks read any run alike:

- ``truth/{position, rpy, velocity, angular_velocity}``: a 12-state plant
  port (`STATE_SIGNALS`);
- ``reference/{position, velocity, acceleration}``: a 9-vector reference;
- ``<estimator>/{position, rpy, velocity, euler_rates}`` and, with the
  contract's ``state_std`` and ``valid``, ``<estimator>/{position_std,
  rpy_std, velocity_std, valid}``;
- ``command/<names>``: a controller's command vector, one name per entry.
"""

from __future__ import annotations

from pydrake.systems.primitives import Multiplexer

from systems.state import (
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

ARDRONE_COMMAND = ("phi_d", "theta_d", "zdot_d", "psidot_d")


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
    """``command/<name>`` for each entry of ``command_port``."""
    recorder.add(group, command_port, {n: i for i, n in enumerate(names)},
                 period=period)
