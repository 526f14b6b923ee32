"""Rewards (paper Sec. 3.3, Eq. 1): the camera's exploration reward and the MultiON navigation reward.

Both are pure functions of scalars from consecutive steps, so the environment can compute
them for every env in a batch and report them side by side in ``info``; the scales are
traced arguments (environment params), so changing them does not recompile.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxcam.kinematics import wrap_angle


def angle_between(first, second):
    """Unsigned angle in radians, in [0, pi], between two world directions."""
    return jnp.abs(wrap_angle(first - second))


def angle_to_point(position, camera_angle, point):
    """Unsigned angle in radians, in [0, pi], from the camera's direction to a world point.

    position: float[2] (x, y) metres of the camera; camera_angle: world radians; point: float[2].
    """
    offset = point - position
    return angle_between(camera_angle, jnp.arctan2(offset[1], offset[0]))


def camera_reward(angle_before, angle_after, area_gain, motor_moved, heuristic_scale, area_scale, turn_penalty):
    """Eq. 1 of the paper as the reference code computes it:
    ``alpha * (a_before - a_after) + beta * (c_t - c_(t-1)) - penalty * 1[motor]``.

    ``a_before`` and ``a_after`` are the angles (radians) from the camera to the *same* world
    point, the heuristic target fixed before the step (``HeuristicResult.target_point``), at the
    pose before and after the step (ref: ``camera_he_goal_action_before`` and
    ``compute_after_relative_angle``). A new target on the next step therefore costs nothing,
    and the term does not telescope: writing it as ``s_(t-1) - s_t`` with theta* recomputed
    every step sums to ``s_0 - s_T`` over an episode, the same for every camera.
    ``area_gain`` is ``c_t - c_(t-1)`` in m^2. The scales are the env's params
    (``EnvParams.heuristic_scale``, ``area_scale``, ``turn_penalty``; 0 switches a term off).
    """
    return (
        heuristic_scale * (angle_before - angle_after)
        + area_scale * area_gain
        - turn_penalty * motor_moved.astype(jnp.float32)
    )


def navigation_reward(
    previous_goal_distance,
    goal_distance,
    found_goal,
    finished,
    step_penalty,
    goal_reward,
    finish_reward,
):
    """MultiON reward (ref): ``-step_penalty + (d_prev - d) + goal_reward * found + finish_reward * finished``.

    Distances are the ground-truth geodesic distances in metres to the current goal. On the
    step a goal is found the target switches, so the progress term is measured against the
    goal that was current when the step began (the caller passes both distances to that goal).
    The scales are the env's params (``EnvParams.step_penalty``, ``goal_reward``, ``finish_reward``).
    """
    progress = jnp.where(jnp.isfinite(previous_goal_distance) & jnp.isfinite(goal_distance),
                         previous_goal_distance - goal_distance, 0.0)
    return (
        -step_penalty
        + progress
        + goal_reward * found_goal.astype(jnp.float32)
        + finish_reward * finished.astype(jnp.float32)
    )
