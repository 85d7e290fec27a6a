"""The hover environments' Gymnasium ids, registered by `import learn`.

The entry point is a string, so registering loads neither MuJoCo nor the task: they load at
the first `gymnasium.make`.
"""

from __future__ import annotations

import gymnasium

ENV_IDS = {"quadcopter": "VectorPilot/QuadHover-v0", "tiltrotor": "VectorPilot/TiltHover-v0"}


def register_envs() -> None:
    for vehicle, env_id in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="learn.envs:HoverEnv", kwargs={"vehicle": vehicle})
