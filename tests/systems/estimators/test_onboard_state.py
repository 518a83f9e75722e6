import math

import numpy as np

from uavlab.systems.estimators.onboard_state import OnboardState, onboard_state


def test_attitude_from_the_imu_position_from_the_estimate():
    est = np.arange(12.0)
    x = onboard_state(est, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(x[[0, 1, 2, 6, 7, 8]],
                                  est[[0, 1, 2, 6, 7, 8]])
    np.testing.assert_array_equal(x[3:6], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(x[9:12], [1.0, 2.0, 3.0])


def test_a_missing_imu_sample_falls_back_to_the_estimate():
    est = np.arange(12.0)
    x = onboard_state(est, [math.nan, 0.0, 0.0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(x[3:6], est[3:6])


def test_system_ports():
    s = OnboardState()
    ctx = s.CreateDefaultContext()
    s.GetInputPort("estimated_state").FixValue(ctx, np.zeros(12))
    s.GetInputPort("imu_rpy").FixValue(ctx, [0.1, 0.0, 0.0])
    s.GetInputPort("imu_euler_rates").FixValue(ctx, [0.0, 0.0, 0.0])
    assert s.GetOutputPort("state").Eval(ctx)[3] == 0.1
