"""Trajectory references: exact derivatives against finite differences."""

import math

import numpy as np
import pytest

import uavlab.systems.references as dut
from uavlab.config import ConfigError, load_config

CONFIGS = {
    "hold": dut.ReferenceConfig(shape="hold", center=(1.0, 2.0)),
    "circle": dut.ReferenceConfig(
        shape="circle", radius=1.5, period=8.0, ramp_time=3.0, rotation=0.4
    ),
    "lemniscate": dut.ReferenceConfig(
        shape="lemniscate", ramp_time=2.0, center=(0.5, -0.5)
    ),
    "spiral": dut.ReferenceConfig(
        shape="spiral", altitude=3.0, ramp_time=5.0, start_time=1.0
    ),
    "square": dut.ReferenceConfig(
        shape="square", size=2.0, altitude=0.8, segment_time=2.5, dwell_time=1.5
    ),
    "waypoints": dut.ReferenceConfig(
        shape="waypoints",
        loop=False,
        segment_time=2.0,
        dwell_time=0.5,
        waypoints=((0, 0, 0.5), (1, 0, 1.0), (1, 2, 1.5)),
    ),
}


def _fd(ref, t, h=1e-5):
    pm, vm, _ = ref.evaluate(t - h)
    pp, vp, _ = ref.evaluate(t + h)
    return ((np.array(pp) - pm) / (2 * h), (np.array(vp) - vm) / (2 * h))


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_derivatives_match_finite_differences(name):
    ref = dut.make_reference(CONFIGS[name])
    rng = np.random.default_rng(1)
    times = np.concatenate(
        [rng.uniform(0.01, 60.0, 300), [0.5, 2.9, 3.1, 4.0, 4.05, 7.9, 8.1]]
    )
    moving = 0.0
    for t in times:
        _, v, a = ref.evaluate(float(t))
        v_fd, a_fd = _fd(ref, float(t))
        np.testing.assert_allclose(v, v_fd, atol=2e-6, err_msg=f"v at {t}")
        np.testing.assert_allclose(a, a_fd, atol=2e-5, err_msg=f"a at {t}")
        moving = max(moving, float(np.linalg.norm(v)))
    if name == "hold":
        assert moving == 0.0
    else:
        assert moving > 0.1  # the check covered real motion


def test_circle_geometry_and_smooth_start():
    ref = dut.make_reference(
        dut.ReferenceConfig(
            shape="circle",
            radius=2.0,
            period=10.0,
            center=(1.0, -1.0),
            altitude=1.5,
            ramp_time=4.0,
        )
    )
    p, v, a = ref.evaluate(0.0)
    assert p == pytest.approx((3.0, -1.0, 1.5)) and v == (0.0, -0.0, 0.0)
    for t in np.linspace(0.0, 30.0, 61):
        p, v, a = ref.evaluate(float(t))
        assert math.hypot(p[0] - 1.0, p[1] + 1.0) == pytest.approx(2.0)
        assert p[2] == 1.5
    # After the ramp: speed 2 pi r / period, centripetal accel v^2 / r.
    p, v, a = ref.evaluate(20.0)
    speed = 2 * math.pi * 2.0 / 10.0
    assert math.hypot(*v[:2]) == pytest.approx(speed)
    assert math.hypot(*a[:2]) == pytest.approx(speed**2 / 2.0)


def test_lemniscate_is_3m_long_figure_eight():
    ref = dut.make_reference(dut.ReferenceConfig(shape="lemniscate"))
    pts = np.array(
        [ref.evaluate(float(t))[0] for t in np.linspace(0.0, 20.0, 2001)]
    )
    assert np.ptp(pts[:, 1]) == pytest.approx(3.0, abs=1e-4)
    assert np.ptp(pts[:, 0]) == pytest.approx(1.5, abs=1e-4)
    # Passes through its centre twice a lap (the crossing of the eight).
    r = np.hypot(pts[:, 0], pts[:, 1])
    assert np.sum(r < 1e-3) >= 2
    np.testing.assert_allclose(pts[0], pts[-1], atol=1e-9)  # closed


def test_spiral_radius_grows_per_turn_at_constant_altitude():
    ref = dut.Spiral(radius=1.0, growth=0.5, period=30.0, altitude=3.0)
    for turns in range(5):
        p, _, _ = ref.evaluate(30.0 * turns)
        assert math.hypot(p[0], p[1]) == pytest.approx(1.0 + 0.5 * turns)
        assert p[2] == 3.0


def test_square_rests_at_corners_and_loops():
    ref = dut.make_reference(
        dut.ReferenceConfig(
            shape="square",
            size=2.0,
            altitude=0.8,
            segment_time=3.0,
            dwell_time=18.0,
        )
    )
    corners = dut.square_corners((0.0, 0.0), 2.0, 0.8)
    leg = 21.0
    for k in range(9):
        t = k * leg + 10.0  # in the middle of the rest at corner k
        p, v, _ = ref.evaluate(t)
        assert p == pytest.approx(corners[k % 4])
        assert v == (0.0, 0.0, 0.0)
    # Mid-transition: half way, at the peak speed 15/8 d / T.
    p, v, _ = ref.evaluate(18.0 + 1.5)
    assert p == pytest.approx((0.0, -1.0, 0.8))
    assert v[0] == pytest.approx(15.0 / 8.0 * 2.0 / 3.0)


def test_waypoints_stop_at_the_last_point():
    cfg = CONFIGS["waypoints"]
    ref = dut.make_reference(cfg)
    p, v, _ = ref.evaluate(100.0)
    assert p == (1.0, 2.0, 1.5) and v == (0.0, 0.0, 0.0)


def test_start_time_holds_the_start_point():
    cfg = dut.ReferenceConfig(shape="circle", start_time=5.0)
    ref = dut.make_reference(cfg)
    assert ref.evaluate(3.0) == ref.evaluate(0.0)
    assert ref.evaluate(3.0)[0] == pytest.approx((1.0, 0.0, 1.0))
    assert ref.evaluate(6.0)[1] != (0.0, 0.0, 0.0)


def test_reference_source_port():
    ref = dut.make_reference(CONFIGS["lemniscate"])
    source = dut.ReferenceSource(ref)
    ctx = source.CreateDefaultContext()
    ctx.SetTime(7.3)
    out = source.GetOutputPort("reference").Eval(ctx)
    assert out.shape == (9,)
    np.testing.assert_allclose(out, np.concatenate(ref.evaluate(7.3)))


def test_config_loading_and_errors():
    cfg = load_config(
        dut.ReferenceConfig,
        overrides=["shape=lemniscate", "size=3", "center=[1, 2]"],
    )
    assert cfg.shape == "lemniscate" and cfg.center == (1.0, 2.0)
    with pytest.raises(ConfigError, match="shape"):
        load_config(dut.ReferenceConfig, overrides=["shape=triangle"])
    with pytest.raises(ConfigError, match="period"):
        dut.ReferenceConfig(period=0.0)
    with pytest.raises(ConfigError, match="waypoints"):
        dut.ReferenceConfig(shape="waypoints", waypoints=())
