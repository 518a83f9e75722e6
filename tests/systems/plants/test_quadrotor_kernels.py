"""The native kernels (quadrotor_kernels.c) give the plain-float Python
references' bits exactly (tolerance 0: the same operations in the same
order), on random states and inputs, in flight and on the floor, and for
NaN commands; the systems give the same trajectories with and without
them."""

import ctypes
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uavlab.systems import native
from uavlab.systems.plants.ardrone import (
    ArDrone,
    ArDroneModel,
    ArDroneParams,
    autopilot_array,
    clip_command,
)
from uavlab.systems.plants.quadrotor import (
    KERNELS,
    QuadrotorParams,
    QuadrotorPlant,
    body_array,
    quadrotor_derivatives,
    rk4_step,
)

N = 300
LIB = native.load(KERNELS)
needs_native = pytest.mark.skipif(LIB is None, reason="no C compiler")


def _states(rng, n):
    x = rng.normal(size=(n, 12))
    x[:, 3:5] *= 0.4  # tilt within (-pi/2, pi/2): cos(theta) != 0
    x[:, 5] *= 3.0
    x[: n // 4, 2] = 0.0  # on the floor ...
    x[: n // 8, 8] = -np.abs(x[: n // 8, 8])  # ... moving down
    x[n // 4: n // 3, 2] = -0.01  # inside it (continuous plant)
    return x


@needs_native
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("ground", [True, False])
def test_derivatives_and_rk4_equal_the_reference(seed, ground):
    rng = np.random.default_rng(seed)
    params = QuadrotorParams(ground=ground)
    x, tt, fe, te = np.zeros(12), np.zeros(4), np.zeros(3), np.zeros(3)
    p, out = body_array(params), np.zeros(12)
    buffers = [x, tt, fe, te, p, out]
    rk4 = native.bind(LIB, "rk4", buffers, [ctypes.c_double])
    derivatives = native.bind(LIB, "derivatives", buffers, [ctypes.c_int])
    for state in _states(rng, N):
        x[:] = state
        tt[:] = [abs(rng.normal(13.5, 8.0)), *rng.normal(0, 0.3, 3)]
        fe[:], te[:] = rng.normal(0, 2, 3), rng.normal(0, 0.1, 3)
        args = (x.tolist(), float(tt[0]), tuple(tt[1:].tolist()),
                fe.tolist(), te.tolist(), params)
        for penalty in (False, True):
            derivatives(int(penalty))
            assert out.tolist() == quadrotor_derivatives(*args, penalty)
        rk4(0.005)
        assert out.tolist() == rk4_step(*args, 0.005)


@needs_native
@pytest.mark.parametrize("seed", range(3))
def test_ardrone_step_and_autopilot_equal_the_model(seed):
    rng = np.random.default_rng(seed)
    params = ArDroneParams()
    model = ArDroneModel(params)
    x, u, fe = np.zeros(12), np.zeros(4), np.zeros(3)
    a, p = autopilot_array(model), body_array(model.body)
    out, tt = np.zeros(12), np.zeros(4)
    step = native.bind(LIB, "ardrone_step", [x, u, fe, a, p, out])
    thrust_torque = native.bind(LIB, "ardrone_thrust_torque", [x, u, a, tt])
    for i, state in enumerate(_states(rng, N)):
        x[:] = state
        x[2] = abs(x[2]) if i % 2 else x[2] + 2.8  # near the ceiling too
        u[:] = rng.normal(0, 0.5, 4)
        if i % 7 == 0:
            u[i % 4] = np.nan  # replaced by 0
        fe[:] = rng.normal(0, 1, 3)
        step()
        assert out.tolist() == model.step(x.tolist(), u.tolist(),
                                          fe.tolist())
        thrust_torque()
        thrust, torque = model.autopilot(x.tolist(),
                                         clip_command(u.tolist(), params))
        assert tt.tolist() == [thrust, *torque]


def _fly_ardrone():
    drone = ArDrone()
    context = drone.CreateDefaultContext()
    sim = Simulator(drone, context)
    states, outputs = [], []
    for n in range(200):
        u = [0.1 * math.sin(0.05 * n), -0.05, 0.6, 0.3 * math.cos(0.1 * n)]
        drone.GetInputPort("command").FixValue(context, u)
        sim.AdvanceTo(0.01 * n + 0.005)  # the update at 0.01 n
        states.append(drone.GetOutputPort("state").Eval(context).tolist())
        outputs.append(drone.GetOutputPort("thrust_torque").Eval(context)
                       .tolist())
    return states, outputs


def _fly_quadrotor(time_step):
    plant = QuadrotorPlant(time_step=time_step,
                           initial_state=[0, 0, 1.0] + [0.0] * 9)
    context = plant.CreateDefaultContext()
    plant.GetInputPort("thrust_torque").FixValue(context,
                                                 [14.0, 0.01, -0.02, 0.0])
    plant.GetInputPort("external_force").FixValue(context, [0.3, 0.0, 0.0])
    sim = Simulator(plant, context)
    sim.AdvanceTo(1.0)
    return plant.GetOutputPort("state").Eval(context).tolist()


def test_systems_native_and_python_reference_agree(monkeypatch):
    """ArDrone (a take-off under a varying command) and QuadrotorPlant
    (discrete and continuous) fly the same bits with the native kernels
    and with their Python references (``UAVLAB_NATIVE=0``), and the
    ArDrone follows ArDroneModel.step."""
    native_run = (_fly_ardrone(), _fly_quadrotor(0.005),
                  _fly_quadrotor(0.0))
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("UAVLAB_NATIVE", "0")
    assert native.load(KERNELS) is None
    python_run = (_fly_ardrone(), _fly_quadrotor(0.005),
                  _fly_quadrotor(0.0))
    assert native_run == python_run
    model, x = ArDroneModel(), [0.0] * 12
    for n, state in enumerate(native_run[0][0]):
        x = model.step(x, [0.1 * math.sin(0.05 * n), -0.05, 0.6,
                           0.3 * math.cos(0.1 * n)])
        assert state == x, n
    assert x[2] > 0.5  # it took off
