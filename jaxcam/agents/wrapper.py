"""Env + planner as an env whose only action is the camera's (DESIGN: composition).

``PlannerCameraEnv(env, "occant", AgentConfig())`` runs the navigation planner inside the step: the body
executes the action the planner chose on the previous step, the planner then plans on the
new map, and the observation carries that *upcoming* navigation action, so a camera policy
(rule-based or learned with the generic PPO) knows where the body goes next. The reward is the
camera's exploration reward (paper Sec. 3.3, Eq. 1); the navigation reward stays in ``info``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxcam import heuristic, kinematics, mapping, spaces
from jaxcam.agents import incremental
from jaxcam.agents.planners import MAPPER_OF, NAVIGATION_POLICIES, NOT_CALLED, initial_planner_state, plan
from jaxcam.config import AgentConfig, heading_radians
from jaxcam.env import EnvParams, EnvState, MultiON


@struct.dataclass
class PlannerEnvState:
    env: EnvState
    planner: Any  # planners.PlannerState (exact planner, oracle) or incremental.IncrementalPlannerState
    upcoming_navigation_action: jax.Array  # int32: FORWARD, TURN_LEFT or TURN_RIGHT (FORWARD when calling FOUND)
    upcoming_found: jax.Array  # bool: the next step calls FOUND (found_rule "agent"; the body stays)
    upcoming_found_trigger: jax.Array  # int32: why (planners.FOUND_TRIGGERS; NOT_CALLED when it does not)


class PlannerCameraEnv:
    """gymnax-style env: ``step(key, state, camera_action, params)``."""

    def __init__(self, env: MultiON, navigation: str, agent_config: AgentConfig):
        if navigation not in NAVIGATION_POLICIES:
            raise ValueError(f"unknown navigation policy {navigation!r}; use one of {', '.join(NAVIGATION_POLICIES)}")
        mapper = env.config.core.map.mapper
        if navigation != "oracle" and mapper != MAPPER_OF[navigation] and not (navigation == "occant"
                                                                               and mapper == "noisy"):
            raise ValueError(f"the {navigation} planner needs the {MAPPER_OF[navigation]!r} mapper, the env uses "
                             f"{mapper!r}; make the env with mapper={MAPPER_OF[navigation]!r}")
        agent_config.validate()
        self.env = env
        self.navigation = navigation
        self.agent_config = agent_config

    @property
    def config(self):
        return self.env.config

    def action_space(self, params: EnvParams | None = None) -> spaces.Discrete:
        return spaces.Discrete(kinematics.NUM_CAMERA_ACTIONS)

    def observation_space(self, params: EnvParams) -> spaces.Dict:
        observation = dict(self.env.observation_space(params).spaces)
        heading_count = self.env.config.core.world.heading_count
        observation["upcoming_navigation_action"] = spaces.Discrete(kinematics.NUM_NAVIGATION_ACTIONS)
        observation["camera_relative_heading"] = spaces.Discrete(heading_count)
        observation["heuristic_relative_angle"] = spaces.Box(-jnp.pi, jnp.pi, (), jnp.float32)
        return spaces.Dict(observation)

    def reset(self, key: jax.Array, params: EnvParams):
        episode_index = jax.random.randint(key, (), 0, params.episodes.num_episodes, dtype=jnp.int32)
        return self.reset_to_episode(key, params, episode_index)

    def reset_to_episode(self, key: jax.Array, params: EnvParams, episode_index):
        _, env_state = self.env.reset_to_episode(key, params, episode_index)
        planner_state = self.initial_planner_state(env_state.global_map.shape)
        planner_state, upcoming, trigger = self._plan(planner_state, env_state, params,
                                                      episode_start=jnp.bool_(True), collided=jnp.bool_(False))
        core = self.env.config.core
        result = heuristic.heuristic_direction(env_state.global_map, env_state.pose, upcoming, core,
                                               self.env.scene_extent(env_state, params))
        env_state = env_state.replace(heuristic=result, angle_to_heuristic=self.env._angle_to_heuristic(
            env_state.pose, result))
        state = PlannerEnvState(env=env_state, planner=planner_state, upcoming_navigation_action=upcoming,
                                upcoming_found=trigger != NOT_CALLED, upcoming_found_trigger=trigger)
        return self.observation(state, params), state

    def step(self, key: jax.Array, state: PlannerEnvState, camera_action, params: EnvParams):
        navigation = jnp.where(state.upcoming_found, kinematics.CALL_FOUND, state.upcoming_navigation_action)
        action = jnp.stack([navigation, jnp.asarray(camera_action, jnp.int32)])
        env_state, transition = self.env.transition(key, state.env, action, params)
        planner_state, upcoming, trigger = self._plan(state.planner, env_state, params,
                                                      episode_start=env_state.time == 0,
                                                      collided=transition.collided)
        _, env_state, _, terminated, truncated, info = self.env.complete(env_state, transition, upcoming, params)
        new_state = PlannerEnvState(env=env_state, planner=planner_state, upcoming_navigation_action=upcoming,
                                    upcoming_found=trigger != NOT_CALLED, upcoming_found_trigger=trigger)
        # found_trigger: why this step's FOUND was called (planners.FOUND_TRIGGERS).
        info = {**info, "navigation_action": action[0],
                "found_trigger": jnp.where(state.upcoming_found, state.upcoming_found_trigger, NOT_CALLED)}
        return self.observation(new_state, params), new_state, info["camera_reward"], terminated, truncated, info

    def observation(self, state: PlannerEnvState, params: EnvParams) -> dict:
        observation = self.env.observation(state.env, params)
        world = self.env.config.core.world
        pose = state.env.pose
        camera_angle = heading_radians(pose.camera_heading.astype(jnp.float32), world)
        relative_angle = jnp.mod(state.env.heuristic.theta_star - camera_angle + jnp.pi, 2 * jnp.pi) - jnp.pi
        observation["upcoming_navigation_action"] = state.upcoming_navigation_action
        observation["camera_relative_heading"] = kinematics.relative_camera_heading(pose, world)
        observation["heuristic_relative_angle"] = relative_angle.astype(jnp.float32)
        return observation

    @property
    def incremental(self) -> bool:
        """Whether the planner is the incremental one (``AgentConfig.planner``; the oracle has no masks)."""
        return self.navigation != "oracle" and self.agent_config.planner == "incremental"

    def initial_planner_state(self, shape):
        """The planner's state before an episode's first step, for a map of ``shape``."""
        if self.incremental:
            return incremental.initial_state(shape, self.agent_config.planning_stride)
        return initial_planner_state(shape, self.agent_config.planning_stride)

    def _plan(self, planner_state, env_state: EnvState, params: EnvParams, episode_start, collided):
        """(planner state, upcoming movement action, found trigger int32): a FOUND call only under
        the agent rule (``EpisodeConfig.found_rule``), and then the movement action is FORWARD (the
        body stays; for the camera and the heuristic, no body turn is coming)."""
        goal_seen = env_state.goals_seen[env_state.goal_index]
        core = self.env.config.core
        arguments = (self.navigation, planner_state, env_state.global_map, env_state.pose, env_state.episode_index,
                     env_state.goal_index, goal_seen, episode_start, collided, params.episodes,
                     params.scenes.occupancy[params.episodes.scene_index[env_state.episode_index]], core,
                     self.agent_config)
        extent = self.env.scene_extent(env_state, params)
        if self.incremental:
            planner_state, action, trigger = incremental.plan(*arguments, extent, self.env.box_origins(env_state),
                                                              mapping.box_shape(core))
        else:
            planner_state, action, trigger = plan(*arguments, scene_extent=extent)
        if self.env.config.episode.found_rule == "oracle":
            return planner_state, action, jnp.int32(NOT_CALLED)
        return planner_state, jnp.where(trigger != NOT_CALLED, kinematics.FORWARD, action), trigger
