"""The estimator contract: one name per signal, the same outputs for all.

Every estimator that yields the 12-state estimate (plant order: position,
roll-pitch-yaw, velocity, Euler rates, as `uavlab.systems.plants.quadrotor`) names
its inputs from `INPUTS` and declares the three `OUTPUTS`; it may declare
more (``covariance``, ``scale``, ...). An estimator lists the inputs it
cannot run without in a class attribute ``REQUIRED_INPUTS``; any other input
it declares is optional (``HasValue`` is checked before use). So any sensor
set that provides the required names can feed any estimator, and a block
wires them by name (`connect_inputs`).

The sensor that produces each input today:

==================== ==== ==================================================
input                size source
==================== ==== ==================================================
thrust_torque        4    collective thrust [N], body torques [N m]: the
                          embedded PD's ``thrust_torque`` (outdoors) or the
                          AR.Drone autopilot's ``thrust_torque``
imu_rpy              3    `Imu` ``rpy`` [rad]
imu_euler_rates      3    `Imu` ``euler_rates`` [rad/s]
imu_acceleration     3    `Imu` ``acceleration`` (specific force, body) [m/s^2]
optic_flow           2    `OpticFlow` ``velocity_body`` [m/s]
altitude             1    `UltrasonicAltimeter` ``altitude`` [m], slant range
altitude_valid       1    `UltrasonicAltimeter` ``valid``
barometer            1    `Barometer` ``altitude`` [m]
position_fix         3    an absolute world position [m]: GPS after
                          `GpsDropout`, motion capture, the visual chain
position_fix_valid   1    1 when ``position_fix`` holds a new, usable fix
==================== ==== ==================================================

Outputs: ``estimated_state`` (12), ``state_std`` (12, one standard deviation
per entry of the estimate; NaN where the estimator does not estimate the
entry but passes a sensor through) and ``valid`` (1: 1 when the estimate is
finite and initialised, 0 otherwise).
"""

from __future__ import annotations

INPUTS = {
    "thrust_torque": 4,
    "imu_rpy": 3,
    "imu_euler_rates": 3,
    "imu_acceleration": 3,
    "optic_flow": 2,
    "altitude": 1,
    "altitude_valid": 1,
    "barometer": 1,
    "position_fix": 3,
    "position_fix_valid": 1,
}

OUTPUTS = {"estimated_state": 12, "state_std": 12, "valid": 1}


def contract_problems(system) -> list[str]:
    """What in ``system``'s ports breaks the contract (empty when none).

    Checked: the three outputs with their sizes; every declared input whose
    name is a contract name has the contract's size; ``REQUIRED_INPUTS`` are
    declared inputs.
    """
    problems = []
    for name, size in OUTPUTS.items():
        if not system.HasOutputPort(name):
            problems.append(f"no output '{name}'")
        elif system.GetOutputPort(name).size() != size:
            problems.append(f"output '{name}' has size "
                            f"{system.GetOutputPort(name).size()}, not {size}")
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        size = INPUTS.get(port.get_name())
        if size is not None and port.size() != size:
            problems.append(f"input '{port.get_name()}' has size "
                            f"{port.size()}, not {size}")
    for name in getattr(system, "REQUIRED_INPUTS", ()):
        if not system.HasInputPort(name):
            problems.append(f"required input '{name}' is not declared")
    return problems


def connect_inputs(builder, estimator, sources: dict) -> list[str]:
    """Connects every input of ``estimator`` that ``sources`` (name ->
    output port) provides; returns the names connected.

    ValueError naming the estimator and the missing signal when a required
    input has no source. Inputs the sources do not provide stay unconnected
    (optional inputs; the estimator checks ``HasValue``).
    """
    missing = [n for n in getattr(estimator, "REQUIRED_INPUTS", ())
               if n not in sources]
    if missing:
        raise ValueError(
            f"{estimator.get_name() or type(estimator).__name__} needs "
            f"{', '.join(missing)}; the sensors provide "
            f"{', '.join(sorted(sources)) or 'nothing'}")
    connected = []
    for i in range(estimator.num_input_ports()):
        port = estimator.get_input_port(i)
        source = sources.get(port.get_name())
        if source is not None:
            builder.Connect(source, port)
            connected.append(port.get_name())
    return connected
