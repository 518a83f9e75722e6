import numpy as np
import pytest

import uavlab.systems.estimators.kalman as dut

PARAMS = dut.FaceTrackerParams()
MATRICES = dut.model_matrices(PARAMS)


def _acquired_at(chi):
    x, P, lost, acquired, case = dut.tracker_step(
        np.zeros(6), np.eye(6), 0, False, np.array([chi]), PARAMS, MATRICES)
    assert acquired and case == dut.CASE_DETECTION
    return x, P


def test_model_is_constant_velocity_5_1():
    F, Q, H, R = MATRICES
    x = np.array([100, 50, 30, 10, -5, 1.0])
    assert F @ x == pytest.approx(x + PARAMS.period * np.r_[x[3:], 0, 0, 0])
    assert np.all(np.linalg.eigvalsh(Q) >= -1e-12)
    assert H @ x == pytest.approx(x[:3])


def test_case_detection_takes_the_closest_face_5_3():
    x, P = _acquired_at([300.0, 180.0, 28.0])
    detections = np.array([[420.0, 170.0, 30.0],   # another face
                           [305.0, 181.0, 28.5],   # the tracked one
                           [200.0, 100.0, 25.0]])
    x2, _, lost, _, case = dut.tracker_step(x, P, 0, True, detections,
                                            PARAMS, MATRICES)
    assert case == dut.CASE_DETECTION and lost == 0
    assert abs(x2[0] - 305.0) < 3.0 and abs(x2[1] - 181.0) < 3.0
    # The far faces did not pull the estimate.
    assert x2[0] < 310.0


def test_case_hold_keeps_the_motion_for_n_frames():
    x = np.array([300.0, 180.0, 28.0, 30.0, 0.0, 0.0])
    P = dut.initial_covariance(PARAMS)
    lost = 0
    for k in range(PARAMS.lost_trigger):
        x, P, lost, acquired, case = dut.tracker_step(
            x, P, lost, True, np.zeros((0, 3)), PARAMS, MATRICES)
        assert case == dut.CASE_HOLD and acquired
    assert lost == PARAMS.lost_trigger
    # The face kept moving at 30 px/s during the hold.
    assert x[0] == pytest.approx(300 + 30 * PARAMS.lost_trigger
                                 * PARAMS.period, abs=0.5)


def test_case_init_after_more_than_n_lost_frames():
    x = np.array([100.0, 60.0, 40.0, 0.0, 0.0, 0.0])
    P = dut.initial_covariance(PARAMS)
    x, P, lost, acquired, case = dut.tracker_step(
        x, P, PARAMS.lost_trigger, True, np.zeros((0, 3)), PARAMS, MATRICES)
    assert case == dut.CASE_INIT and not acquired
    assert x[3:] == pytest.approx(np.zeros(3))
    start = np.linalg.norm(np.subtract(PARAMS.chi_init, [100.0, 60.0, 40.0]))
    assert np.linalg.norm(x[:3] - PARAMS.chi_init) < start
    # Pulled smoothly to chi_init (the "no motion" circle) while no face.
    for _ in range(30):
        x, P, lost, acquired, case = dut.tracker_step(
            x, P, lost, False, np.zeros((0, 3)), PARAMS, MATRICES)
        assert case == dut.CASE_INIT
    assert x[:3] == pytest.approx(PARAMS.chi_init, abs=0.5)
    # Re-acquires a face anywhere.
    x, P, lost, acquired, case = dut.tracker_step(
        x, P, lost, False, np.array([[500.0, 300.0, 25.0]]), PARAMS,
        MATRICES)
    assert acquired and lost == 0 and x[0] == 500.0


def test_gate_ignores_a_lone_far_face():
    x, P = _acquired_at([300.0, 180.0, 28.0])
    x2, _, lost, _, case = dut.tracker_step(
        x, P, 0, True, np.array([[600.0, 50.0, 28.0]]), PARAMS, MATRICES)
    assert case == dut.CASE_HOLD and lost == 1
    assert x2[0] == pytest.approx(300.0, abs=1.0)


def test_size_gate_ignores_a_face_of_another_size():
    x, P = _acquired_at([300.0, 180.0, 28.0])
    # Right on the estimate, but 2x larger (a poster behind the face).
    x2, _, lost, _, case = dut.tracker_step(
        x, P, 0, True, np.array([[301.0, 181.0, 56.0]]), PARAMS, MATRICES)
    assert case == dut.CASE_HOLD and x2[2] == pytest.approx(28.0, abs=0.5)
    # Of two candidates the one of the right size wins even if farther.
    x3, _, _, _, case = dut.tracker_step(
        x, P, 0, True, np.array([[301.0, 181.0, 56.0], [306.0, 182.0, 29.0]]),
        PARAMS, MATRICES)
    assert case == dut.CASE_DETECTION and x3[2] < 30.0


def test_diameter_stays_positive():
    x = np.array([300.0, 180.0, 6.0, 0.0, 0.0, -400.0])
    P = dut.initial_covariance(PARAMS)
    x2, *_ = dut.tracker_step(x, P, 0, True, np.zeros((0, 3)), PARAMS,
                              MATRICES)
    assert x2[2] >= PARAMS.min_diameter and x2[5] == 0.0


def test_smooths_noisy_detections():
    rng = np.random.default_rng(1)
    x, P = _acquired_at([320.0, 180.0, 28.0])
    lost, raw, est = 0, [], []
    for k in range(1, 120):
        truth = 320.0 + 40.0 * np.sin(0.5 * k * PARAMS.period)
        z = np.array([[truth + rng.normal(0, 3), 180.0, 28.0]])
        x, P, lost, _, _ = dut.tracker_step(x, P, lost, True, z, PARAMS,
                                            MATRICES)
        raw.append(z[0, 0] - truth)
        est.append(x[0] - truth)
    assert np.std(est[20:]) < 0.8 * np.std(raw[20:])


def test_system_ports_and_update_and_nan_rows():
    system = dut.FaceTracker(PARAMS)
    context = system.CreateDefaultContext()
    port = system.GetInputPort("detections")
    port.FixValue(context, np.array([[310.0, 170.0, 30.0]]))
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(state.get_vector().get_value())
    assert system.GetOutputPort("face_circle").Eval(context) == pytest.approx(
        [310.0, 170.0, 30.0])
    assert system.GetOutputPort("status").Eval(context)[0] == 1.0
    port.FixValue(context, np.array([[np.nan, 170.0, 30.0]]))
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    values = state.get_vector().get_value()
    assert np.all(np.isfinite(values))
    assert values[44] == dut.CASE_HOLD


def test_bad_params_are_rejected():
    with pytest.raises(ValueError, match="period"):
        dut.FaceTrackerParams(period=0.0)
    with pytest.raises(ValueError, match="3 values"):
        dut.FaceTrackerParams(measurement_std=(1.0, 1.0))
