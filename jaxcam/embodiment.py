"""The move step of the environment, pluggable: how a joint action changes the agent's pose.

``MultiON.transition`` asks its embodiment to move the agent and reads back the pose that
sensing, mapping, FOUND and the metrics use. Two embodiments exist:

- ``GridEmbodiment`` (``EnvConfig.embodiment = "grid"``, the default): SPEC 1's exact grid world,
  ``kinematics.step_pose`` (swept-disc collision, no sliding). With the actuation noise of
  ``WorldConfig`` off it draws nothing, so its results are those of the grid before embodiments
  were pluggable.
- ``jaxcam.mjx.MjxEmbodiment`` (``"mjx"``): a MuJoCo-MJX planar base with a panning camera, whose
  actions set servo targets and whose pose is read from the physics. It needs the ``mjx`` extra
  and is imported only when asked for.

An embodiment carries per-env state of its own (``EnvState.body``: nothing for the grid, joint
positions and velocities for MJX) and may add episode metrics to ``info`` (MJX: the camera motor's
energy) through ``episode_info``.
"""

from __future__ import annotations

from typing import Any

import jax
from flax import struct

from jaxcam import kinematics
from jaxcam.config import EMBODIMENTS, WorldConfig


@struct.dataclass
class Movement:
    """What one move did: the new pose and embodiment state, and its flags."""

    pose: kinematics.Pose
    body: Any  # the embodiment's own per-env state after the move
    collided: jax.Array  # bool[]: a FORWARD was blocked
    motor_moved: jax.Array  # bool[]: the camera's heading relative to the body changed


class GridEmbodiment:
    """SPEC 1's grid kinematics as a move step (``kinematics.step_pose``)."""

    name = "grid"
    metrics: tuple[str, ...] = ()  # the episode metrics episode_info adds to info (none)

    def __init__(self, world: WorldConfig):
        self.world = world

    def initial_body(self, pose: kinematics.Pose, embodiment_params) -> Any:
        return ()

    def move(self, key, occupancy, scene_index, body, pose, navigation_action, camera_action,
             embodiment_params) -> Movement:
        """Move by one joint action; ``key`` draws the actuation errors, only where they are on."""
        errors = kinematics.actuation_errors(key, self.world) if self.world.actuation_noise else None
        new_pose, collided, motor_moved = kinematics.step_pose(occupancy, pose, navigation_action, camera_action,
                                                               self.world, errors)
        return Movement(pose=new_pose, body=(), collided=collided, motor_moved=motor_moved)

    def episode_info(self, body) -> dict[str, jax.Array]:
        """Episode metrics of the embodiment for ``info`` (none for the grid)."""
        return {}


def make_embodiment(name: str, config):
    """The embodiment ``name`` (one of ``EMBODIMENTS``) for an ``EnvConfig``."""
    if name == "grid":
        return GridEmbodiment(config.core.world)
    if name == "mjx":
        from jaxcam.mjx.embodiment import MjxEmbodiment  # the optional extra, only when asked for

        return MjxEmbodiment(config)
    raise ValueError(f"embodiment must be one of {EMBODIMENTS}, got {name!r}")
