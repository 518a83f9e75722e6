"""What the uavlab Gymnasium environments share: a `DrakeGymEnv` on an
AR.Drone diagram whose ``action`` input is the autopilot's command
normalised to [-1, 1].

The action ``a`` (4, float32 in [-1, 1]) is ``[phi_d, theta_d, zdot_d,
psidot_d]`` divided by the firmware limits ``(euler_angle_max,
euler_angle_max, control_vz_max, control_yaw)`` of `ArDroneParams` (the
AR.Drone SDK's own normalisation, ch. 2.2.1); a C++ `Gain` scales it back
and the drone samples it every 10 ms. Each ``step`` holds the action for
``time_step`` seconds of simulated time.

Reward (per step)::

    r = -|e| - rate_penalty * |a - a_prev|^2

with ``e`` the task's true error in metres (the policy never sees the
truth; the reward is the task's score) and ``a_prev`` the previous step's
action (zero at reset).

Seeding: ``reset(seed=s)`` makes ``s`` the run seed of every noise source
through `uavlab.blocks.seeding` (so ``reset(seed=3)`` flies the sensors of
``uavlab run ... --seed 3``; seeds are taken modulo 2^20, inside the
configs' seed range); ``reset()`` without a seed draws the next
run seed from the env's ``np_random``. A diagram is built once per run
seed (a few kept) and its simulator's context is reset to the defaults
otherwise; the same seed gives the same episode, bit for bit.

An episode ends (``terminated``) when the true error exceeds
``max_error``, and is truncated at ``duration`` seconds. Observations are
float64; a NaN in a sensor or estimator output (a lost measurement) is
passed as 0.
"""

from __future__ import annotations

import functools
import math
from collections import OrderedDict

import gymnasium as gym
import numpy as np
from pydrake.gym import DrakeGymEnv
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector

from uavlab.systems.plants.ardrone import ArDroneParams

MAX_RUN_SEED = 2**20  # 1000 x run seed + stream id stays far below 2^31
CACHED_SIMULATORS = 4


def command_limits(drone: ArDroneParams) -> np.ndarray:
    """The firmware limits that normalise the four commands to [-1, 1]."""
    return np.array([drone.euler_angle_max, drone.euler_angle_max,
                     drone.control_vz_max, drone.control_yaw])


@functools.lru_cache(maxsize=8)
def _limits(drone: ArDroneParams) -> np.ndarray:
    limits = command_limits(drone)
    limits.flags.writeable = False
    return limits


def normalise_command(command, drone: ArDroneParams) -> np.ndarray:
    """A physical command as an action (clipped to [-1, 1]; a policy's
    per-step call: the limits made once, np.clip's two ufuncs without
    its wrapper, NaN kept alike)."""
    a = np.asarray(command, float) / _limits(drone)
    return np.minimum(np.maximum(a, -1.0), 1.0).astype(np.float32)


class DroneGymEnv(DrakeGymEnv):
    """Base class: subclasses implement `_build(run_seed) -> Diagram`
    (input ``action``, outputs ``observations`` and whatever `_error`
    reads) and `_error(diagram, context, observation) -> np.ndarray` (the
    true error vector of the reward)."""

    observation_size: int = 0

    def __init__(self, params, *, render_rgb_port_id=None, render_mode=None,
                 render_fps: float = 30.0):
        self.params = params
        self.metadata = {"render_modes": [], "render_fps": render_fps}
        self._simulators: OrderedDict = OrderedDict()
        self._run_seed: int | None = None
        self._action = np.zeros(4)
        self._previous_action = np.zeros(4)
        self._action_vector = BasicVector(4)  # `step`'s copy of the action
        self._action_view = self._action_vector.get_mutable_value()
        self._steps = 0
        self._observation = np.zeros(self.observation_size)
        self._ports = (None, {})  # (diagram, its output ports by name)
        super().__init__(
            simulator=self._make_simulator,
            time_step=params.time_step,
            action_space=gym.spaces.Box(-1.0, 1.0, (4,), np.float32),
            observation_space=gym.spaces.Box(
                -np.inf, np.inf, (self.observation_size,), np.float64),
            reward=self._reward,
            action_port_id="action",
            observation_port_id="observations",
            render_rgb_port_id=render_rgb_port_id,
            render_mode="human",
            reset_handler=self._on_reset)
        if render_rgb_port_id is None:
            self.render_mode = render_mode
            self.metadata["render_modes"] = []
        else:
            self.metadata["render_modes"] = ["rgb_array"]

    # --- the diagram, one per run seed
    def _build(self, run_seed: int):
        raise NotImplementedError

    def _error(self, diagram, context, observation=None) -> np.ndarray:
        """The true error vector; `observation` (when given) is this
        step's raw observation, for what it already holds."""
        raise NotImplementedError

    def _output(self, diagram, name: str):
        """``diagram``'s output port ``name``, looked up once per diagram
        (a by-name lookup per step costs as much as a port evaluation)."""
        if self._ports[0] is not diagram:
            self._ports = (diagram, {})
        ports = self._ports[1]
        port = ports.get(name)
        if port is None:
            port = ports[name] = diagram.GetOutputPort(name)
        return port

    @property
    def run_seed(self) -> int | None:
        """The run seed of the current episode."""
        return self._run_seed

    def _make_simulator(self, generator=None):
        seed = self._run_seed
        if seed in self._simulators:
            self._simulators.move_to_end(seed)
            return self._simulators[seed]
        simulator = Simulator(self._build(seed))
        self._simulators[seed] = simulator
        while len(self._simulators) > CACHED_SIMULATORS:
            self._simulators.popitem(last=False)
        return simulator

    def _on_reset(self, simulator, context, *args):
        self._action = np.zeros(4)
        self._previous_action = np.zeros(4)
        # fixed once per episode; `step` rewrites its value (a copy of
        # `_action_vector`, whose numpy view it fills: 2 calls, not 3)
        self._fixed_action = self.action_port.FixValue(context, self._action)

    # --- gymnasium API
    def reset(self, *, seed=None, options=None):
        gym.Env.reset(self, seed=seed)
        if seed is not None:
            self._run_seed = int(seed) % MAX_RUN_SEED
        else:
            self._run_seed = int(self.np_random.integers(MAX_RUN_SEED))
        observation, info = super().reset(seed=seed, options=options)
        self._steps = 0
        self._observation = self._clean(observation)
        return self._observation, self._info(info)

    def step(self, action):
        """`DrakeGymEnv.step` without its extra evaluations: holds the
        action for ``time_step`` (to the next multiple of it, so the
        episode stays on the 100 Hz grid), then observes and scores (the
        observation evaluated once, and handed to `_error`)."""
        assert self.simulator, "You must call reset() first"
        # np.clip's wrapper costs more than the two ufuncs (NaN kept alike)
        a = np.minimum(np.maximum(np.asarray(action, float).reshape(4), -1.0),
                       1.0)
        self._action = a
        simulator = self.simulator
        context = simulator.get_mutable_context()
        self._action_view[:] = a
        self._fixed_action.GetMutableData().set_value(self._action_vector)
        self._steps += 1
        try:
            simulator.AdvanceTo(self._steps * self.time_step)
        except RuntimeError as e:  # as DrakeGymEnv: a failed step
            import warnings

            warnings.warn(f"simulation step failed: {e}")
            return (self._observation, 0.0, False, True,
                    self._info({}, None))
        observed = self.observation_port.Eval(context)
        error = self._error(simulator.get_system(), context, observed)
        norm = math.sqrt(sum(e * e for e in error.tolist()))
        reward = self._score(norm)
        self._previous_action = a
        terminated = not norm <= self.params.max_error  # NaN too
        t = context.get_time()
        truncated = t >= self.params.duration - 1e-9
        self._observation = self._clean(observed)
        return (self._observation, reward, terminated, truncated,
                {"run_seed": self._run_seed, "time": t,
                 "error": np.asarray(error, float)})

    def _reward(self, system, context) -> float:
        """DrakeGymEnv's reward callable (the same score, for its API)."""
        return self._score(float(np.linalg.norm(self._error(system,
                                                            context))))

    def _score(self, error_norm: float) -> float:
        if not math.isfinite(error_norm):
            error_norm = self.params.max_error
        rate = sum((x - y) ** 2 for x, y in zip(self._action.tolist(),
                                                self._previous_action
                                                .tolist()))
        return -error_norm - self.params.rate_penalty * rate

    def render(self):
        """The camera frame (``rgb_array`` envs); None without a render
        mode (as Gymnasium's envs)."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode does nothing")
            return None
        return super().render()

    def _clean(self, observation) -> np.ndarray:
        observation = np.array(observation, dtype=np.float64)
        # (a sum of the floats: cheaper than ndarray.sum on 21 numbers)
        if not math.isfinite(sum(observation.tolist())):  # a NaN or an inf
            observation[~np.isfinite(observation)] = 0.0
        return observation

    def _info(self, info, error=None) -> dict:
        info = dict(info or {})
        info["run_seed"] = self._run_seed
        info["time"] = float(self.simulator.get_context().get_time())
        if error is not None:
            info["error"] = np.asarray(error, float)
        return info
