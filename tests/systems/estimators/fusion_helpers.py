"""Shared set-up of the GPS/IMU fusion filter tests (EKF, PF, bias EKF):
the quadrotor's constants, the sensors' measurement noise, and a drone
hovering at 3 m as fixed filter inputs."""

from uavlab.systems.estimators.fusion_model import FusionModel, MeasurementNoise
from uavlab.systems.sensors.altimeter import BarometerParams, UltrasonicParams
from uavlab.systems.sensors.imu import ImuParams
from uavlab.systems.sensors.optic_flow import OpticFlowParams

MASS, G, J = 1.38, 9.81, (0.016, 0.016, 0.03)
GPS_STD = (5.0, 5.0, 8.0)  # [m]


def model() -> FusionModel:
    return FusionModel(MASS, G, J, 0.01)


def sensor_noise(gps_std=GPS_STD) -> MeasurementNoise:
    """The default sensors' noise, GPS std ``gps_std``."""
    return MeasurementNoise.from_sensors(ImuParams(), gps_std,
                                         OpticFlowParams(),
                                         UltrasonicParams(),
                                         BarometerParams())


def fix_hover_inputs(f, ctx, gps=(0.0, 0.0, 3.0)) -> None:
    """Fixes every input of filter ``f`` to a level hover at 3 m with a
    valid GPS fix ``gps``."""
    fixed = {"thrust_torque": [MASS * G, 0, 0, 0], "imu_rpy": [0, 0, 0],
             "imu_euler_rates": [0, 0, 0], "optic_flow": [0, 0],
             "altitude": [3.0], "altitude_valid": [1.0],
             "position_fix": list(gps), "position_fix_valid": [1.0]}
    for name, value in fixed.items():
        f.GetInputPort(name).FixValue(ctx, value)
