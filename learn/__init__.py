"""Learning: Gymnasium environments over the sitl physics, PPO, developmental transfer, evaluation.

The one place where `sitl` and the autopilot's shared definitions meet. Importing this
package registers the environment ids.
"""

from learn.registration import register_envs

register_envs()
