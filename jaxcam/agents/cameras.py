"""Rule-based camera policies (paper Sec. 4.4): fixed, random, swing and heuristic, and spin (ours).

A camera policy maps what it sees of the step to a camera action (KEEP, TURN_CAMERA_LEFT,
TURN_CAMERA_RIGHT; world frame) and may carry a small state. All of them read the same
``CameraInput``: the camera's heading relative to the body, the upcoming navigation action
(the body turn that comes with the camera action), the heuristic direction relative to the
camera, and the step's key. Each is a pure function for one environment.

- ``fixed``: the camera stays locked to the body (turns with it; never actuates the motor).
- ``random``: a uniformly random camera action.
- ``swing``: sweeps the camera within +-90 deg around the body direction, one step per step.
- ``heuristic``: turns toward theta* unless it lies within +-15 deg of the camera (ref).
- ``spin`` (not in the paper): turns the camera left in the world frame every step, a slow
  panorama whatever the body does. It is what EXPO learned without the turn penalty
  (experiments/results/camera_reward_terms_runs.md), kept as the baseline that checks it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from jaxcam.config import AgentConfig
from jaxcam.kinematics import KEEP, TURN_CAMERA_LEFT, TURN_CAMERA_RIGHT, TURN_LEFT, TURN_RIGHT

CAMERA_POLICIES = ("fixed", "random", "swing", "heuristic", "spin")


class CameraPolicy(NamedTuple):
    """A camera policy for one env: ``init() -> state`` and
    ``act(params, observation, state, key) -> (action, state)``; ``params`` is what ``act`` gets
    (a learned network's weights, traced so new weights never recompile; ``()`` for the rules)."""

    init: Callable[[], Any]
    act: Callable[..., tuple[jax.Array, Any]]
    params: Any = ()


@struct.dataclass
class CameraInput:
    relative_heading: jax.Array  # int32: camera heading index minus body heading index, wrapped to [0, K)
    upcoming_navigation_action: jax.Array  # int32: the body action executed with this camera action
    heuristic_relative_angle: jax.Array  # float32 radians: theta* minus the camera angle, in (-pi, pi]
    key: jax.Array


@struct.dataclass
class CameraState:
    swing_direction: jax.Array  # int32 +1 (sweeping left) or -1


def initial_camera_state() -> CameraState:
    return CameraState(swing_direction=jnp.ones((), jnp.int32))


def _signed(relative_heading, heading_count: int):
    """Relative heading as a signed number of steps in (-K/2, K/2]."""
    half = heading_count // 2
    return jnp.mod(relative_heading + half - 1, heading_count) - (half - 1)


def _body_turn(navigation_action):
    return jnp.where(navigation_action == TURN_LEFT, 1, jnp.where(navigation_action == TURN_RIGHT, -1, 0))


def _turn_to_action(turn):
    """A camera world-heading change of -1/0/+1 steps as the camera action."""
    return jnp.where(turn > 0, TURN_CAMERA_LEFT, jnp.where(turn < 0, TURN_CAMERA_RIGHT, KEEP)).astype(jnp.int32)


def _toward_relative(target_relative, camera_input: CameraInput, heading_count: int):
    """The camera action that brings the camera one step toward ``target_relative`` after the body move."""
    body_turn = _body_turn(camera_input.upcoming_navigation_action)
    current = _signed(camera_input.relative_heading, heading_count)
    # Relative heading after the body turns with KEEP: current - body_turn. The camera turn
    # needed to land on the target from there, clipped to one step.
    needed = target_relative - (current - body_turn)
    needed = jnp.mod(needed + heading_count // 2, heading_count) - heading_count // 2
    return _turn_to_action(jnp.clip(needed, -1, 1))


def camera_action(
    name: str,
    camera_input: CameraInput,
    state: CameraState,
    heading_step_degrees: float,
    config: AgentConfig,
):
    """(camera action int32, new CameraState) for the rule-based policy ``name`` (static)."""
    heading_count = round(360.0 / heading_step_degrees)
    if name == "fixed":
        return _toward_relative(jnp.int32(0), camera_input, heading_count), state
    if name == "random":
        return jax.random.randint(camera_input.key, (), 0, 3, dtype=jnp.int32), state
    if name == "swing":
        limit = round(config.swing_limit_degrees / heading_step_degrees)
        current = _signed(camera_input.relative_heading, heading_count)
        direction = jnp.where(current >= limit, -1, jnp.where(current <= -limit, 1, state.swing_direction))
        target = jnp.clip(current + direction, -limit, limit)
        return _toward_relative(target, camera_input, heading_count), CameraState(swing_direction=direction)
    if name == "heuristic":
        tolerance = math.radians(config.heuristic_tolerance_degrees)
        angle = camera_input.heuristic_relative_angle
        turn = jnp.where(angle > tolerance, 1, jnp.where(angle < -tolerance, -1, 0))
        return _turn_to_action(turn), state
    if name == "spin":
        return jnp.int32(TURN_CAMERA_LEFT), state
    raise ValueError(f"unknown camera policy {name!r}; use one of {', '.join(CAMERA_POLICIES)}")


def rule_camera(name: str, agent_config: AgentConfig, heading_step_degrees: float) -> CameraPolicy:
    """The rule-based camera ``name`` (paper Sec. 4.4) as a ``CameraPolicy`` on the observation of
    ``PlannerCameraEnv`` (the camera's heading relative to the body, the upcoming body action, theta*)."""

    def act(_params, observation, state, key):
        camera_input = CameraInput(
            relative_heading=observation["camera_relative_heading"],
            upcoming_navigation_action=observation["upcoming_navigation_action"],
            heuristic_relative_angle=observation["heuristic_relative_angle"],
            key=key,
        )
        return camera_action(name, camera_input, state, heading_step_degrees, agent_config)

    return CameraPolicy(initial_camera_state, act)
