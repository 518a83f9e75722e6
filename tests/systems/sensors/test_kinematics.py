import numpy as np

from uavlab.systems.sensors.kinematics import rotation_columns, rotation_matrix


def test_rotation_columns_are_the_rotation_matrix_columns_bit_for_bit():
    rng = np.random.default_rng(0)
    for phi, theta, psi in rng.uniform(-np.pi, np.pi, (200, 3)):
        R = rotation_matrix(phi, theta, psi)
        cols = np.array(rotation_columns(phi, theta, psi)).T
        assert np.array_equal(cols, R)
