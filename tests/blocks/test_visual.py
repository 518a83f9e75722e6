"""uavlab.blocks.visual: the visual localization block's signals and sizes, its
seeding from the run seed, and a fusion filter on its position fix."""

import math

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from uavlab.blocks.estimators import RigidBody, add_fusion_estimator
from uavlab.blocks.sensors import add_inertial_sensors
from uavlab.blocks.visual import (
    ForwardCameraParams,
    RoomParams,
    VisualLocalizationParams,
    add_room,
    add_visual_localization,
    visual_position_noise,
)
from uavlab.systems.estimators.contract import OUTPUTS, contract_problems
from uavlab.systems.plants.drone_geometry import add_drone_geometry
from uavlab.systems.sensors.gps import GpsNoise
from uavlab.systems.validation import ConfigError

X0 = np.array([0.0, 0.0, 1.0, 0, 0, math.pi / 2, 0, 0, 0, 0, 0, 0])


def _chain(state_port=None, *, seed=0, x0=X0):
    """Room + drone geometry + inertial block + visual block on a drone
    held at ``x0`` (or driven by ``state_port``)."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    add_room(scene_graph, RoomParams(), wall_yaw=math.pi / 2)
    if state_port is None:
        state_port = builder.AddSystem(
            ConstantVectorSource(x0)).get_output_port()
    drone = add_drone_geometry(builder, scene_graph, state_port)
    inertial = add_inertial_sensors(builder, state_port, run_seed=seed)
    visual = add_visual_localization(
        builder, scene_graph, drone_frame_id=drone.frame_id,
        inertial=inertial, initial_state=x0, run_seed=seed)
    return builder, inertial, visual


def test_signals_and_sizes():
    _, _, visual = _chain()
    assert set(visual.systems) == {"camera", "slam", "visual_ekf"}
    sizes = {"estimated_state": 12, "state_std": 12, "valid": 1,
             "visual_valid": 1, "scale": 1, "position_fix": 3,
             "position_fix_valid": 1, "position": 3, "position_std": 3}
    for name, size in sizes.items():
        assert visual[name].size() == size, name
    for name in ("map_points_world", "color_image", "keypoints"):
        assert name in visual  # abstract ports
    assert contract_problems(visual.system("visual_ekf")) == []
    assert set(OUTPUTS) <= set(visual.outputs)
    noise = visual.params["position_noise"]
    assert isinstance(noise, GpsNoise)
    assert noise.total_std[0] == pytest.approx(math.hypot(0.005, 0.03))
    assert visual.params["position_period"] == pytest.approx(1 / 15.0)
    with pytest.raises(KeyError, match="gives"):
        visual["gps_error"]


def test_seeds_follow_the_run_seed():
    """The SLAM's RANSAC stream and the inertial sensors' follow the run
    seed by the one rule (1000 * seed + stream id): two seeds, two streams;
    seed 0 keeps the parameters' own seeds."""
    _, inertial0, visual0 = _chain(seed=0)
    _, inertial3, visual3 = _chain(seed=3)
    stream = VisualLocalizationParams().slam.seed
    assert visual0.params["visual"].slam.seed == stream
    assert visual3.params["visual"].slam.seed == 3000 + stream
    for role in ("imu", "optic_flow", "ultrasonic"):
        assert (inertial3.params[role].seed
                == 3000 + inertial0.params[role].seed)
    # the systems really use them: different IMU draws on the same input
    draws = []
    for inertial in (inertial0, inertial3):
        imu = inertial.system("imu")
        ctx = imu.CreateDefaultContext()
        imu.GetInputPort("state").FixValue(ctx, X0)
        update = imu.EvalUniquePeriodicDiscreteUpdate(ctx)
        draws.append(np.array(update.get_vector(0).value()))
    assert visual0.system("slam").slam.params.seed == stream
    assert visual3.system("slam").slam.params.seed == 3000 + stream
    assert not np.allclose(draws[0], draws[1])


def test_params_validated_naming_the_field():
    with pytest.raises(ConfigError, match="rate"):
        VisualLocalizationParams(rate=0.0)
    with pytest.raises(ConfigError, match="fix_bias_std"):
        VisualLocalizationParams(fix_bias_std=-1.0)
    with pytest.raises(ConfigError, match="camera.render"):
        builder = DiagramBuilder()
        add_visual_localization(
            builder, builder.AddSystem(SceneGraph()), drone_frame_id=None,
            inertial=None, initial_state=X0, run_seed=0,
            camera=ForwardCameraParams(render=False))
    assert visual_position_noise(VisualLocalizationParams()).bias_tau_s > 0


def test_fusion_filter_on_the_visual_position_fix():
    """A hovering AR.Drone in the collision-free room: the chapter-3 EKF
    on the inertial block, the AR.Drone's thrust and the visual EKF's
    position fix. The map initialises (the drone sways on its autopilot's
    small commands), the fix becomes valid and the EKF follows the truth."""
    from uavlab.systems.plants.ardrone import ArDrone, ArDroneParams

    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("ardrone", ArDrone(ArDroneParams(), X0))

    # a roll command a cos(w t): a bounded lateral sway of ~0.35 m that
    # gives the SLAM its two-view baseline
    from pydrake.systems.primitives import Sine

    sway = builder.AddSystem(Sine(np.array([0.08, 0.0, 0.0, 0.0]),
                                  np.full(4, 2 * math.pi / 3.0),
                                  np.full(4, math.pi / 2)))
    builder.Connect(sway.get_output_port(0), plant.GetInputPort("command"))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(zero.get_output_port(),
                    plant.GetInputPort("external_force"))
    state = plant.GetOutputPort("state")
    scene_graph = builder.AddSystem(SceneGraph())
    add_room(scene_graph, RoomParams(), wall_yaw=math.pi / 2)
    drone = add_drone_geometry(builder, scene_graph, state)
    inertial = add_inertial_sensors(builder, state, run_seed=0)
    visual = add_visual_localization(
        builder, scene_graph, drone_frame_id=drone.frame_id,
        inertial=inertial, initial_state=X0, run_seed=0,
        camera=ForwardCameraParams(), visual=VisualLocalizationParams())
    sources = inertial.merged(visual)
    sources.outputs["thrust_torque"] = plant.GetOutputPort("thrust_torque")
    ekf = add_fusion_estimator(builder, "ekf", sources,
                               body=RigidBody.of(ArDroneParams()),
                               initial_state=X0, run_seed=0)
    logs = {}
    for name, port in (("ekf", ekf["estimated_state"]), ("truth", state),
                       ("fix_valid", visual["position_fix_valid"])):
        logs[name] = builder.AddSystem(VectorLogSink(port.size(), 0.1))
        builder.Connect(port, logs[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(7.0)
    root = simulator.get_context()

    def data(name):
        log = logs[name].FindLog(root)
        return log.sample_times(), log.data().T

    t, valid = data("fix_valid")
    assert valid[t > 5.0].mean() > 0.8  # the visual fix is up
    _, est = data("ekf")
    _, true = data("truth")
    err = np.linalg.norm(est[:, :3] - true[:, :3], axis=1)
    assert np.all(np.isfinite(err))
    assert math.sqrt(np.mean(err[t > 5.0] ** 2)) < 0.1
    assert np.ptp(true[:, 1]) > 0.1 or np.ptp(true[:, 0]) > 0.1  # it moved
