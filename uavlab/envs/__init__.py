"""Gymnasium environments on the uavlab diagrams (issue 14, item 4).

Importing this package registers

- ``uavlab/Tracking-v0`` (`uavlab.envs.tracking.TrackingEnv`): the AR.Drone on the
  tracking reference, observing a fusion estimator and the reference;
- ``uavlab/FaceFollowing-v0`` (`uavlab.envs.face.FaceFollowingEnv`): the AR.Drone
  in front of the walking person, observing the face chain's relative
  position, the optic flow, the altitude rate and the IMU's yaw.

Both are `pydrake.gym.DrakeGymEnv`s: actions are the AR.Drone autopilot's
four commands normalised to [-1, 1]; reward, seeding and termination are
described in `uavlab.envs.base`. ``examples/gym_pd_policy.py`` flies the thesis's
PD as a policy. Layering: envs imports blocks, diagrams, systems and
uavlab; nothing imports envs.

    import gymnasium
    import uavlab.envs
    env = gymnasium.make("uavlab/Tracking-v0")
    obs, info = env.reset(seed=0)
"""

from gymnasium.envs.registration import register, registry

ENVIRONMENTS = {
    "uavlab/Tracking-v0": "uavlab.envs.tracking:TrackingEnv",
    "uavlab/FaceFollowing-v0": "uavlab.envs.face:FaceFollowingEnv",
}

for _id, _entry in ENVIRONMENTS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry)
