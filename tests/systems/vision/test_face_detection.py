import numpy as np
import pytest

import uavlab.systems.vision.face_detection as dut
from uavlab.config import ConfigError

F_PX = 354.6  # forward camera focal length
D_F = 0.16  # the walker's face box


@pytest.fixture(scope="module")
def frames():
    """Rendered frames of the walker's face 1, 2 and 3 m away (drone level,
    face centred), and one looking away from every face."""
    from uavlab.blocks.camera_rig import build_camera_rig, drone_state_facing
    from uavlab.systems.plants.walker import WalkerParams, face_position

    rig = build_camera_rig()
    face = face_position(0.0, WalkerParams())
    out = {D: rig.render(drone_state_facing(face, D)) for D in (1, 2, 3)}
    away = drone_state_facing(face, 2.0)
    away[5] = np.pi  # yaw: looking back, at an empty room
    out["away"] = rig.render(away)
    return out


def _expected(D):
    return np.array([319.5, 179.5, F_PX * D_F / D])


@pytest.mark.parametrize("D", [1, 2, 3])
def test_finds_the_face_in_the_roi_at_1_2_3_m(frames, D):
    p = dut.FaceDetectionParams()
    gray = dut.to_gray(frames[D])
    exp = _expected(D)
    found = dut.detect_in_roi(gray, exp[0] + 5, exp[1] - 4, exp[2], p)
    assert len(found) == 1
    assert found[0, :2] == pytest.approx(exp[:2], abs=3.0)
    # The diameter gives the depth (5.5) within 8 %.
    assert F_PX * D_F / found[0, 2] == pytest.approx(D, rel=0.08)


def test_full_frame_finds_the_face_at_1_and_2_m_and_3_m_upscaled(frames):
    p = dut.FaceDetectionParams()
    for D in (1, 2):
        found = dut.detect_full_frame(dut.to_gray(frames[D]), p)
        exp = _expected(D)
        dist = np.hypot(*(found[:, :2] - exp[:2]).T)
        assert np.min(dist) < 3.0
    # 3 m: ~19 px, under the cascade's 20 px window, unless upscaled.
    gray = dut.to_gray(frames[3])
    near = lambda f: np.any(np.hypot(*(f[:, :2] - _expected(3)[:2]).T) < 3)
    assert not near(dut.detect_full_frame(gray, p))
    assert near(dut.detect_full_frame(gray, p, upscale=1.5))


def test_equalization_misses_the_face_on_the_flat_frame(frames):
    # The measurement behind normalization="none" (module docstring).
    gray = dut.to_gray(frames[2])
    found = dut.detect_full_frame(
        gray, dut.FaceDetectionParams(normalization="equalize"))
    exp = _expected(2)
    assert not np.any(np.hypot(*(found[:, :2] - exp[:2]).T) < 5)
    assert len(dut.detect_full_frame(
        gray, dut.FaceDetectionParams(normalization="none")))


def test_no_face_black_and_flat_frames_give_no_detection(frames):
    p = dut.FaceDetectionParams()
    assert len(dut.detect_full_frame(dut.to_gray(frames["away"]), p)) == 0
    black = np.zeros((360, 640), np.uint8)
    flat = np.full((360, 640), 128, np.uint8)
    for gray in (black, flat):
        assert dut.detect_full_frame(gray, p).shape == (0, 3)
        assert dut.detect_in_roi(gray, 320, 180, 28, p).shape == (0, 3)


def test_noise_is_seeded_and_the_blur_keeps_the_face(frames):
    p = dut.FaceDetectionParams(noise_std=12.0, seed=3)
    gray = dut.to_gray(frames[2])
    a = dut.preprocess(gray, p, dut.frame_rng(p, 1.0))
    b = dut.preprocess(gray, p, dut.frame_rng(p, 1.0))
    c = dut.preprocess(gray, p, dut.frame_rng(p, 1.1))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    exp = _expected(2)
    found = dut.detect_in_roi(gray, exp[0], exp[1], exp[2], p,
                              dut.frame_rng(p, 1.0))
    assert len(found) == 1


def test_size_bounds_reject_a_face_of_another_size(frames):
    p = dut.FaceDetectionParams()
    gray = dut.to_gray(frames[1])  # face ~57 px
    # Told to expect a 28 px face there, the bounds (0.8-1.25 x) exclude it.
    assert len(dut.detect_in_roi(gray, 319.5, 179.5, 28.0, p)) == 0


def test_system_searches_the_roi_when_tracking(frames):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.sensors import ImageRgba8U

    p = dut.FaceDetectionParams()
    system = dut.FaceDetection(p)
    rgb = frames[2]
    image = ImageRgba8U(rgb.shape[1], rgb.shape[0])
    image.mutable_data[:, :, :3] = rgb
    image.mutable_data[:, :, 3] = 255
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("color_image").FixValue(context, image)
    # No prediction connected: a full-frame pass at t = 0.
    simulator.AdvanceTo(0.5 * p.period)
    assert system.GetOutputPort("searched_roi").Eval(context)[4] == 1.0
    full = system.GetOutputPort("detections").Eval(context)
    assert system.GetOutputPort("detection_count").Eval(context)[0] == \
        len(full) >= 1
    exp = _expected(2)
    system.GetInputPort("predicted_circle").FixValue(context, [*exp, 1.0])
    simulator.AdvanceTo(1.5 * p.period)
    roi = system.GetOutputPort("searched_roi").Eval(context)
    assert roi[4] == 0.0 and roi[2] - roi[0] < 200
    found = system.GetOutputPort("detections").Eval(context)
    assert len(found) == 1
    assert found[0, :2] == pytest.approx(exp[:2], abs=3.0)
    # A prediction marked invalid (no track) falls back to the full frame.
    system.GetInputPort("predicted_circle").FixValue(context, [*exp, 0.0])
    simulator.AdvanceTo(2.5 * p.period)
    assert system.GetOutputPort("searched_roi").Eval(context)[4] == 1.0


def _image(rgb):
    from pydrake.systems.sensors import ImageRgba8U

    image = ImageRgba8U(rgb.shape[1], rgb.shape[0])
    image.mutable_data[:, :, :3] = rgb
    image.mutable_data[:, :, 3] = 255
    return image


def test_render_window_is_the_roi_the_next_pass_reads_on_a_window(frames):
    """The detector asks for the ROI around the prediction; fed only that
    window of the frame (and where it lies), it finds the same face, in
    full-frame pixels, as on the whole frame."""
    from pydrake.systems.analysis import Simulator

    p = dut.FaceDetectionParams()
    exp = _expected(2) + np.array([6.0, -4.0, 1.0])  # a slightly off track
    results = {}
    for windowed in (False, True):
        system = dut.FaceDetection(p, image_size=(640, 360))
        simulator = Simulator(system)
        context = simulator.get_mutable_context()
        system.GetInputPort("predicted_circle").FixValue(context, [*exp, 1.0])
        request = system.GetOutputPort("render_window").Eval(context)
        assert request[4] == 1.0
        x0, y0, x1, y1 = (int(v) for v in request[:4])
        assert (x0, y0, x1, y1) == dut.roi_window(*exp, p, 640, 360)
        rgb = frames[2]
        if windowed:
            rgb = rgb[y0:y1, x0:x1]
            system.GetInputPort("image_window").FixValue(
                context, [x0, y0, x1, y1])
        system.GetInputPort("color_image").FixValue(context, _image(rgb))
        simulator.AdvanceTo(0.5 * p.period)
        roi = system.GetOutputPort("searched_roi").Eval(context)
        assert list(roi) == [x0, y0, x1, y1, 0.0]
        results[windowed] = system.GetOutputPort("detections").Eval(context)
        # No track: the request is the full frame (valid 0).
        system.GetInputPort("predicted_circle").FixValue(context, [*exp, 0.0])
        assert system.GetOutputPort("render_window").Eval(context)[4] == 0.0
    assert len(results[False]) == 1
    np.testing.assert_array_equal(results[True], results[False])
    assert results[True][0, :2] == pytest.approx(_expected(2)[:2], abs=3.0)


def test_roi_pass_searches_the_window_it_is_given(frames):
    p = dut.FaceDetectionParams()
    c = _expected(2)
    roi = dut.roi_window(*c, p, 640, 360)
    found = dut.detect_in_roi(frames[2], *c, p)
    assert len(found) == 1
    np.testing.assert_array_equal(
        dut.detect_in_roi(frames[2], *c, p, window=roi), found)
    # A window away from the face: nothing, though the circle is on it.
    assert len(dut.detect_in_roi(frames[2], *c, p,
                                 window=(0, 0, 120, 120))) == 0


def test_bad_params_name_the_field():
    with pytest.raises(ConfigError, match="blur"):
        dut.FaceDetectionParams(blur=4)
    with pytest.raises(ConfigError, match="size_bounds"):
        dut.FaceDetectionParams(size_bounds=(1.2, 1.5))
    with pytest.raises(ConfigError, match="normalization"):
        dut.FaceDetectionParams(normalization="gamma")
    with pytest.raises(ValueError, match="cascade"):
        dut.FaceDetection(dut.FaceDetectionParams(cascade="nope.xml"))
