"""The Gymnasium environments: Gymnasium's checker, seeding, the PD as a
policy, and their place in the import layers."""

import ast
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uavlab.envs  # noqa: F401 - registers
from uavlab.envs.base import command_limits, normalise_command
from uavlab.envs.tracking import TrackingEnv
from uavlab.systems.plants.ardrone import ArDroneParams

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "examples"))


def _episode(env, seed, policy, steps):
    observation, _ = env.reset(seed=seed)
    out, rewards = [observation], []
    for _ in range(steps):
        observation, reward, terminated, truncated, info = env.step(
            policy(observation))
        out.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(out), np.array(rewards), info


def test_tracking_env_passes_gymnasium_check_env():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gymnasium.make("uavlab/Tracking-v0", duration=2.0)
        check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (21,)
    assert env.action_space.shape == (4,)
    assert env.action_space.dtype == np.float32


def test_face_env_passes_check_env_and_renders():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gymnasium.make("uavlab/FaceFollowing-v0", duration=1.0)
        check_env(env.unwrapped)
    observation, info = env.reset(seed=0)
    assert observation.shape == (8,) and info["run_seed"] == 0
    # starts on the set-point: the face 2 m ahead, centred
    np.testing.assert_allclose(observation[:3], [0.0, 2.0, 0.0], atol=1e-9)
    for _ in range(5):
        observation, reward, *_ = env.step(np.zeros(4, np.float32))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 5  # a rendered room, not a blank image
    assert reward <= 0.0


def test_reset_seed_reproduces_the_episode_and_seeds_differ():
    from gym_pd_policy import pd_policy

    policy = pd_policy()
    env = TrackingEnv(duration=1.0)
    a, ra, _ = _episode(env, 3, policy, 60)
    b, _, _ = _episode(env, 5, policy, 60)
    again, rb, _ = _episode(env, 3, policy, 60)  # the same diagram, reset
    fresh, _, _ = _episode(TrackingEnv(duration=1.0), 3, policy, 60)
    np.testing.assert_array_equal(a, again)
    np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(a, fresh)
    assert not np.array_equal(a[1:, :12], b[1:, :12])  # other sensor noise
    assert env.run_seed == 3


def test_a_recorded_episode_is_replayed_exactly():
    """The seed-0 episode of tests/envs/data/tracking_seed0_episode.npz
    (300 steps of the PD plus a wiggle, recorded by the env before its
    step was trimmed): the same actions give the same observations,
    rewards, flags and info. Bit for bit on the recording's machine; the
    tolerance only allows another BLAS's last bits in the estimator. The
    recording's EKF started from the 0.5 m prior (the default then;
    `FusionParams` now defaults to 0.05 m)."""
    from uavlab.systems.estimators.fusion_system import FusionParams

    data = np.load(ROOT / "tests" / "envs" / "data"
                   / "tracking_seed0_episode.npz")
    env = TrackingEnv(duration=3.0,
                      fusion=FusionParams(initial_position_std=0.5))
    observation, info = env.reset(seed=0)
    rows = {k: [] for k in ("observation", "reward", "terminated",
                            "truncated", "error", "time")}
    rows["observation"].append(observation)
    for action in data["action"]:
        observation, reward, terminated, truncated, info = env.step(action)
        for key, value in (("observation", observation), ("reward", reward),
                           ("terminated", terminated),
                           ("truncated", truncated),
                           ("error", info["error"]), ("time", info["time"])):
            rows[key].append(value)
    assert len(data["action"]) == 300 and rows["truncated"][-1]
    for key, value in rows.items():
        np.testing.assert_allclose(np.asarray(value, float),
                                   np.asarray(data[key], float),
                                   rtol=1e-12, atol=1e-12, err_msg=key)
    np.testing.assert_array_equal(rows["terminated"], data["terminated"])


def test_pd_policy_tracks_and_beats_hovering():
    from gym_pd_policy import evaluate, pd_policy, zero_policy

    env = TrackingEnv(duration=6.0)
    pd = evaluate(env, pd_policy(), seed=0, settle_time=4.0)
    zero = evaluate(env, zero_policy, seed=0, settle_time=4.0)
    assert pd["steps"] == 600 and not pd["terminated"]
    assert pd["rmse"] < 0.1
    assert pd["return"] > zero["return"]


def test_reward_is_minus_error_norm_minus_rate_penalty():
    env = TrackingEnv(duration=1.0, rate_penalty=0.5)
    env.reset(seed=0)
    _, r0, _, _, info = env.step(np.zeros(4, np.float32))
    assert r0 == pytest.approx(-np.linalg.norm(info["error"]))
    a = np.array([0.2, 0.0, 0.0, 0.0], np.float32)
    _, r1, _, _, info = env.step(a)
    assert r1 == pytest.approx(-np.linalg.norm(info["error"])
                               - 0.5 * float(a[0]) ** 2, rel=1e-6)


def test_actions_are_the_firmware_normalised_commands():
    drone = ArDroneParams()
    limits = command_limits(drone)
    np.testing.assert_allclose(limits, [0.21, 0.21, 0.7, 1.75])
    np.testing.assert_allclose(normalise_command([0.105, -1.0, 0.35, 0.0],
                                                 drone), [0.5, -1, 0.5, 0])
    env = TrackingEnv(duration=1.0)
    env.reset(seed=0)
    env.step(np.array([0.5, -0.5, 1.0, 0.2], np.float32))
    command = env.simulator.get_system().GetOutputPort("command").Eval(
        env.simulator.get_context())
    np.testing.assert_allclose(command, limits * [0.5, -0.5, 1.0, 0.2],
                               rtol=1e-6)


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module


def test_layering_nothing_imports_envs_and_envs_no_scenario():
    envs_dir = ROOT / "uavlab" / "envs"
    assert (envs_dir / "__init__.py").is_file()
    for path in (ROOT / "uavlab").rglob("*.py"):
        if envs_dir not in path.parents:
            assert not any(m.split(".")[:2] == ["uavlab", "envs"]
                           for m in _imports(path)), path
    for path in envs_dir.rglob("*.py"):
        assert not any(m.split(".")[:2] == ["uavlab", "scenarios"]
                       for m in _imports(path)), path
