"""The MultiON active-camera environment, gymnax 1.x style (paper Sec. 3.1 and 4.1).

One environment is an agent in a scene of the ``SceneBank`` playing one episode of the
``EpisodeBank``: reach N coloured goals in order, FOUND called by the oracle within 1.5 m of
geodesic distance (or, with ``EpisodeConfig.found_rule = "agent"``, by the agent's own
``kinematics.CALL_FOUND``, a call farther away failing the episode, as the reference's planner
agents play it), 500 steps at most. The action is the pair (navigation, camera); the step
returns both rewards of paper Sec. 3.3 in ``info`` and, as ``reward``, the one the config names.

Auto-reset is folded into the step rather than computed as a second branch: the step decides
``done`` from the move alone (FOUND and the budget need only the new pose), swaps in the next
episode's start pose and an empty map where done, and then senses and maps *once* from
whichever pose is current. Under ``vmap`` a separate reset branch would run the sensor and the
mapper twice per step for every env. The price: with auto-reset, on the final step of an episode
the camera reward has no area term (the new view belongs to the next episode); the heuristic
term and the turn penalty are measured on the move itself, before the reset, and are paid as on
any step. Without auto-reset (evaluation sweeps) the final step keeps its area term (ref).

The first ``EpisodeConfig.opening_turns`` steps of an episode turn body and camera LEFT whatever
the agent chose (ref): a 90 deg look around before the agent acts.

Scenes and episodes (with their ground-truth goal distance fields) live in ``EnvParams`` as
device arrays that every env indexes; state per env is the pose, the built map and counters.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxcam import geodesic, heuristic, kinematics, mapping, sensors, spaces
from jaxcam.config import EMBODIMENTS, CoreConfig, EpisodeConfig, MjxConfig, _require, heading_radians
from jaxcam.embodiment import make_embodiment
from jaxcam.episodes import EpisodeBank, cell_centres
from jaxcam.grid import SceneOfBank
from jaxcam.metrics import EpisodeMetrics, episode_metrics
from jaxcam.rewards import angle_between, angle_to_point, camera_reward, navigation_reward
from jaxcam.scenes.bank import SceneBank

REWARDS = ("joint", "camera", "navigation")
MOVE_KEY, SENSE_KEY = 1, 2  # fold_in tags of a step's key for the embodiment's and the sensors' noise


@dataclass(frozen=True)
class EnvConfig:
    """Static (shape-determining or compiled-in) choices of the environment."""

    core: CoreConfig = field(default_factory=CoreConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    observe_rgbd: bool = False  # render the RGB-D image (end-to-end agents)
    observe_object_map: bool = False  # egocentric map of the goals seen so far (MultiON agent)
    four_cameras: bool = False  # four fixed cameras at the camera heading +0/+90/+180/+270 deg (paper Tables A,
    # B): every view is sensed and mapped, and rgb / depth get a leading axis of 4 (front, left, back, right)
    reward: str = "joint"  # which reward (paper Sec. 3.3) `step` returns: joint (sum), camera, navigation
    auto_reset: bool = True  # start a new random episode when one ends (training)
    embodiment: str = "grid"  # one of EMBODIMENTS: the exact grid world, or the MuJoCo-MJX base (jaxcam.embodiment)
    mjx: MjxConfig = field(default_factory=MjxConfig)  # the MJX embodiment's physics (embodiment "mjx" only)

    def validate(self) -> EnvConfig:
        self.core.validate()
        self.episode.validate()
        self.mjx.validate()
        _require(self.embodiment in EMBODIMENTS,
                 f"embodiment must be one of {EMBODIMENTS}, got {self.embodiment!r}")
        _require(self.reward in REWARDS, f"reward must be one of {REWARDS}, got {self.reward!r}")
        _require(not self.four_cameras or self.core.world.heading_count % 4 == 0,
                 f"four_cameras needs headings that divide 90 deg; heading_step_degrees is "
                 f"{self.core.world.heading_step_degrees}")
        return self

    @property
    def camera_offsets(self) -> tuple[int, ...]:
        """Heading steps of each camera from the camera heading: (0,) or the four of the rig."""
        if not self.four_cameras:
            return (0,)
        quarter = self.core.world.heading_count // 4
        return tuple(quarter * index for index in range(4))

    def replace(self, **changes) -> EnvConfig:
        return dataclasses.replace(self, **changes)


@struct.dataclass
class EnvParams:
    """Traced parameters: the data banks and the reward scales (changing them never recompiles)."""

    scenes: SceneBank
    episodes: EpisodeBank
    heuristic_scale: float = 10.0  # alpha of Eq. 1
    area_scale: float = 1.0  # beta of Eq. 1
    turn_penalty: float = 1.0  # paid when the camera motor moves (0 = ablation without it)
    step_penalty: float = 0.01  # MultiON (ref)
    goal_reward: float = 3.0  # per goal found (ref)
    finish_reward: float = 3.0  # on finishing (ref)
    embodiment: Any = None  # the embodiment's device data (MJX: the physics model and every scene's wall boxes)


@struct.dataclass
class EnvState:
    """Per-environment state (the banks are in the params)."""

    pose: kinematics.Pose
    global_map: jax.Array  # uint8[H, W]: 0 unexplored, 1 free, 2 occupied
    explored_area: jax.Array  # float32 m^2
    episode_index: jax.Array  # int32
    time: jax.Array  # int32: steps taken in this episode
    goal_index: jax.Array  # int32: the current goal (== goals found so far)
    goals_seen: jax.Array  # bool[N]: goal ever visible to the camera
    goal_distance: jax.Array  # float32: ground-truth geodesic metres to the current goal
    path_length: jax.Array  # float32 metres travelled
    path_length_at_found: jax.Array  # float32[N]
    motor_steps: jax.Array  # int32: steps in which the camera motor moved
    angle_to_heuristic: jax.Array  # float32 radians between camera and theta* (a_before of the next step)
    heuristic: heuristic.HeuristicResult  # its target_point is the next step's heuristic target
    previous_action: jax.Array  # int32[2] (navigation, camera)
    mapper_key: jax.Array  # PRNG key of the episode: the noisy mapper's errors stay put within it
    body: Any = ()  # the embodiment's own state (grid: nothing; MJX: joint positions, velocities, energy)


@struct.dataclass
class Transition:
    """What the move part of a step found out, handed to the observation part."""

    navigation_reward: jax.Array
    motor_moved: jax.Array
    collided: jax.Array
    found: jax.Array
    false_found: jax.Array  # FOUND called away from the goal (found_rule "agent"): the episode failed
    terminated: jax.Array
    truncated: jax.Array
    metrics: EpisodeMetrics  # of the episode that ended (meaningful where done)
    motor_use: jax.Array  # share of steps with motor motion in the episode that ended
    episode_length: jax.Array  # steps of the episode that ended
    heuristic_angle_before: jax.Array  # radians, camera to the step's heuristic target, before the move
    heuristic_angle_after: jax.Array  # radians, camera to the same target point, after the move
    previous_explored_area: jax.Array
    all_goals_seen: jax.Array  # of the episode that ended
    embodiment_info: dict  # the embodiment's metrics of the episode that ended (MJX: camera_energy)


class MultiON:
    """MultiON with an active camera. ``reset(key, params)``, ``step(key, state, action, params)``."""

    def __init__(self, config: EnvConfig = EnvConfig()):
        self.config = config.validate()
        self.embodiment = make_embodiment(config.embodiment, config)

    # ------------------------------------------------------------------ gymnax surface
    @property
    def name(self) -> str:
        return "MultiON"

    @property
    def num_actions(self) -> tuple[int, int]:
        # With the agent's own FOUND (found_rule "agent") the body has a fourth action, CALL_FOUND.
        navigation = kinematics.NUM_NAVIGATION_ACTIONS + (self.config.episode.found_rule == "agent")
        return (navigation, kinematics.NUM_CAMERA_ACTIONS)

    def action_space(self, params: EnvParams | None = None) -> spaces.MultiDiscrete:
        return spaces.MultiDiscrete(self.num_actions)

    def observation_space(self, params: EnvParams) -> spaces.Dict:
        core = self.config.core
        crop = core.map.network_crop_size
        observation = {
            "map": spaces.Box(0, 2, (crop, crop), jnp.uint8),
            "heuristic_direction": spaces.Discrete(core.heuristic.direction_bins),
            "goal": spaces.Discrete(self.config.episode.num_colors),
            "previous_action": spaces.MultiDiscrete(self.num_actions),
        }
        if self.config.observe_rgbd:
            height, width = core.sensor.image_height, core.sensor.image_width
            views = (4,) if self.config.four_cameras else ()
            observation["rgb"] = spaces.Box(0, 255, views + (height, width, 3), jnp.uint8)
            observation["depth"] = spaces.Box(core.sensor.min_depth, core.sensor.max_depth, views + (height, width),
                                              jnp.float32)
        if self.config.observe_object_map:
            observation["object_map"] = spaces.Box(0, self.config.episode.num_colors, (crop, crop), jnp.uint8)
        return spaces.Dict(observation)

    def reset(self, key: jax.Array, params: EnvParams) -> tuple[dict, EnvState]:
        """Start a random episode of the bank."""
        episode_index = jax.random.randint(key, (), 0, params.episodes.num_episodes, dtype=jnp.int32)
        return self.reset_to_episode(key, params, episode_index)

    def reset_to_episode(self, key: jax.Array, params: EnvParams, episode_index) -> tuple[dict, EnvState]:
        """Start episode ``episode_index`` of the bank (evaluation sweeps use this)."""
        state = self._blank_state(params, jnp.asarray(episode_index, jnp.int32), key)
        state = self._sense(state, params, key)
        heuristic_result = heuristic.heuristic_direction(state.global_map, state.pose, kinematics.FORWARD,
                                                         self.config.core, self.scene_extent(state, params))
        state = state.replace(heuristic=heuristic_result,
                              angle_to_heuristic=self._angle_to_heuristic(state.pose, heuristic_result))
        return self.observation(state, params), state

    def step(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams):
        """One joint action ``int32[2]`` (navigation, camera).

        Returns (obs, state, reward, terminated, truncated, info).
        """
        state, transition = self.transition(key, state, action, params)
        return self.complete(state, transition, kinematics.FORWARD, params)

    # ------------------------------------------------------------------ the two halves of a step
    def transition(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams):
        """Move, score the move, fold in the reset, then sense and map from the current pose.

        Planner wrappers call this, plan on the new map, then call ``complete`` with their
        upcoming navigation action (the heuristic module needs it).
        """
        config = self.config
        world = config.core.world
        action = jnp.asarray(action, jnp.int32)
        # The episode opens with a look around: body and camera turn LEFT together (the motor
        # stays) for the first opening_turns steps, whatever the agent chose (ref).
        opening = state.time < config.episode.opening_turns
        action = jnp.where(opening, jnp.array([kinematics.TURN_LEFT, kinematics.TURN_CAMERA_LEFT], jnp.int32), action)
        navigation_action, camera_action = action[0], action[1]
        scene_index = params.episodes.scene_index[state.episode_index]
        occupancy = params.scenes.occupancy[scene_index]
        # The embodiment's randomness (actuation noise) comes from a key of its own, so that the
        # auto-reset's draws below are those of a noiseless step.
        movement = self.embodiment.move(jax.random.fold_in(key, MOVE_KEY), occupancy, scene_index, state.body,
                                        state.pose, navigation_action, camera_action, params.embodiment)
        pose, collided, motor_moved = movement.pose, movement.collided, movement.motor_moved
        # The heuristic target was fixed before the step (Eq. 1 as the reference computes it):
        # measured on the moved pose, before an auto-reset swaps in the next episode's start.
        angle_after = angle_to_point(pose.position, heading_radians(pose.camera_heading.astype(jnp.float32), world),
                                     state.heuristic.target_point)
        path_length = state.path_length + jnp.linalg.norm(pose.position - state.pose.position)
        goal_distance = self._goal_distance(params, state.episode_index, state.goal_index, pose.position)
        near_goal = goal_distance <= config.episode.found_distance
        if config.episode.found_rule == "oracle":
            found, false_found = near_goal, jnp.bool_(False)
        else:  # the agent calls FOUND (the body stays); a call away from the goal fails the episode (ref)
            called = navigation_action == kinematics.CALL_FOUND
            found, false_found = called & near_goal, called & ~near_goal
        last_goal = state.goal_index == config.episode.num_goals - 1
        terminated = (found & last_goal) | false_found
        time = state.time + 1
        truncated = (time >= world.step_budget) & ~terminated
        done = terminated | truncated
        reward = navigation_reward(
            state.goal_distance, goal_distance, found, terminated,
            params.step_penalty, params.goal_reward, params.finish_reward,
        )
        path_length_at_found = jnp.where(
            found & (jnp.arange(config.episode.num_goals) == state.goal_index), path_length,
            state.path_length_at_found,
        )
        goals_found = state.goal_index + found.astype(jnp.int32)
        motor_steps = state.motor_steps + motor_moved.astype(jnp.int32)
        metrics = episode_metrics(goals_found, params.episodes.leg_distances[state.episode_index],
                                  path_length_at_found)
        goal_index = jnp.minimum(goals_found, config.episode.num_goals - 1)
        next_goal_distance = jnp.where(
            found, self._goal_distance(params, state.episode_index, goal_index, pose.position), goal_distance
        )
        moved = state.replace(
            pose=pose, time=time, goal_index=goal_index, goal_distance=next_goal_distance, path_length=path_length,
            path_length_at_found=path_length_at_found, motor_steps=motor_steps,
            previous_action=action, body=movement.body,
        )
        if config.auto_reset:
            episode_key, mapper_key = jax.random.split(key)
            next_episode = jax.random.randint(episode_key, (), 0, params.episodes.num_episodes, dtype=jnp.int32)
            blank = self._blank_state(params, next_episode, mapper_key)
            # The map, the state's one grid, is cleared where the episode ended only: under vmap on the CPU
            # that is a write of the ended envs' maps in place, where a select reads and writes every env's
            # map every step (docs/design/performance.md, "Copies of the carried grids").
            (global_map,) = geodesic.active_only(lambda kept: (jnp.zeros_like(kept),), lambda kept: (kept,),
                                                 carried=1)(moved.global_map, done)
            moved = jax.tree_util.tree_map(lambda fresh, current: jnp.where(done, fresh, current),
                                           blank.replace(global_map=global_map), moved.replace(global_map=global_map))
        sensed = self._sense(moved, params, key)
        transition = Transition(
            navigation_reward=reward,
            motor_moved=motor_moved,
            collided=collided,
            found=found,
            false_found=false_found,
            terminated=terminated,
            truncated=truncated,
            metrics=metrics,
            motor_use=motor_steps.astype(jnp.float32) / time.astype(jnp.float32),
            episode_length=time,
            heuristic_angle_before=state.angle_to_heuristic,
            heuristic_angle_after=angle_after,
            previous_explored_area=state.explored_area,
            all_goals_seen=jnp.all(state.goals_seen),
            embodiment_info=self.embodiment.episode_info(movement.body),
        )
        return sensed, transition

    def complete(self, state: EnvState, transition: Transition, upcoming_navigation_action, params: EnvParams):
        """Heuristic direction, camera reward, observation and info for a transitioned state."""
        core = self.config.core
        result = heuristic.heuristic_direction(state.global_map, state.pose, upcoming_navigation_action, core,
                                               self.scene_extent(state, params))
        angle = self._angle_to_heuristic(state.pose, result)
        done = transition.terminated | transition.truncated
        # With auto-reset, the view sensed on an episode's final step belongs to the next episode:
        # no area term there (the reference keeps it; one step in an episode of 500-2,500). Without
        # it (evaluation), the final view is the episode's own and counts, as in the reference.
        area_gain = state.explored_area - transition.previous_explored_area
        if self.config.auto_reset:
            area_gain = jnp.where(done, 0.0, area_gain)
        reward_camera = camera_reward(
            transition.heuristic_angle_before, transition.heuristic_angle_after, area_gain,
            transition.motor_moved, params.heuristic_scale, params.area_scale, params.turn_penalty,
        )
        state = state.replace(heuristic=result, angle_to_heuristic=angle)
        rewards = {
            "joint": reward_camera + transition.navigation_reward,
            "camera": reward_camera,
            "navigation": transition.navigation_reward,
        }
        info = {
            "camera_reward": reward_camera,
            "heuristic_reward": params.heuristic_scale * (transition.heuristic_angle_before
                                                          - transition.heuristic_angle_after),
            "area_reward": params.area_scale * area_gain,
            "navigation_reward": transition.navigation_reward,
            "motor_moved": transition.motor_moved,
            "collided": transition.collided,
            "found": transition.found,
            "false_found": transition.false_found,
            "done": done,
            "success": transition.metrics.success,
            "progress": transition.metrics.progress,
            "spl": transition.metrics.spl,
            "ppl": transition.metrics.ppl,
            "motor_use": transition.motor_use,
            "episode_length": transition.episode_length,
            "all_goals_seen_at_end": transition.all_goals_seen,
            "explored_area": state.explored_area,
            "all_goals_seen": jnp.all(state.goals_seen),
        } | transition.embodiment_info
        reward = rewards[self.config.reward]
        return self.observation(state, params), state, reward, transition.terminated, transition.truncated, info

    # ------------------------------------------------------------------ pieces
    def observation(self, state: EnvState, params: EnvParams) -> dict[str, Any]:
        core = self.config.core
        episode = state.episode_index
        colors = params.episodes.goal_colors[episode]
        observation = {
            "map": mapping.network_crop(state.global_map, state.pose.position, state.pose.camera_heading, core),
            "heuristic_direction": state.heuristic.relative_bin,
            "goal": colors[state.goal_index],
            "previous_action": state.previous_action,
        }
        if self.config.observe_rgbd or self.config.observe_object_map:
            goal_positions = cell_centres(params.episodes.goal_cells[episode], core.world.cell_size)
        if self.config.observe_rgbd:
            occupancy = params.scenes.occupancy[params.episodes.scene_index[episode]]
            # Goals already found are no longer drawn (MultiON removes them).
            remaining = jnp.arange(self.config.episode.num_goals) >= state.goal_index
            views = [sensors.render_rgbd(occupancy, pose, goal_positions, colors, remaining, core)
                     for pose in self._camera_poses(state.pose)]
            if self.config.four_cameras:
                observation["rgb"] = jnp.stack([rgb for rgb, _ in views])
                observation["depth"] = jnp.stack([depth for _, depth in views])
            else:
                observation["rgb"], observation["depth"] = views[0]
        if self.config.observe_object_map:
            observation["object_map"] = self._object_map(state, goal_positions, colors)
        return observation

    def _object_map(self, state: EnvState, goal_positions, colors):
        """uint8[n, n]: colour index + 1 of every goal seen so far, in the egocentric crop's frame."""
        core = self.config.core
        size = core.map.network_crop_size
        scale = core.map.network_crop_size / core.map.crop_size
        centre = core.map.crop_size // 2
        angle = heading_radians(state.pose.camera_heading.astype(jnp.float32), core.world)
        offset = (goal_positions - state.pose.position) / core.world.cell_size
        ahead = offset[:, 0] * jnp.cos(angle) + offset[:, 1] * jnp.sin(angle)
        left = -offset[:, 0] * jnp.sin(angle) + offset[:, 1] * jnp.cos(angle)
        rows = jnp.floor((centre - ahead + 0.5) * scale).astype(jnp.int32)
        cols = jnp.floor((centre - left + 0.5) * scale).astype(jnp.int32)
        inside = state.goals_seen & (rows >= 0) & (rows < size) & (cols >= 0) & (cols < size)
        values = jnp.where(inside, colors + 1, 0).astype(jnp.uint8)
        empty = jnp.zeros((size, size), jnp.uint8)
        return empty.at[jnp.clip(rows, 0, size - 1), jnp.clip(cols, 0, size - 1)].max(values)

    def scene_extent(self, state: EnvState, params: EnvParams) -> jax.Array:
        """int32[2]: the true (rows, cols) of the episode's scene in the padded bank. The heuristic
        and the planners treat cells past it as off the grid, so nothing depends on the padding."""
        return params.scenes.extent[params.episodes.scene_index[state.episode_index]]

    def box_origins(self, state: EnvState) -> jax.Array:
        """int32[C, 2]: the first cell of the box each camera's mapper wrote on the step that led to
        ``state`` (``mapping.box_origin``; C cameras, ``EnvConfig.camera_offsets``): nothing else of the
        global map changed (the incremental planner derives its masks there only)."""
        core = self.config.core
        shape = state.global_map.shape
        return jnp.stack([mapping.box_origin(shape, pose.position, pose.camera_heading, core)
                          for pose in self._camera_poses(state.pose)])

    def _angle_to_heuristic(self, pose, result):
        camera_angle = heading_radians(pose.camera_heading.astype(jnp.float32), self.config.core.world)
        return angle_between(camera_angle, result.theta_star)

    def _goal_distance(self, params: EnvParams, episode_index, goal_index, position):
        fields = params.episodes.goal_fields
        cell = kinematics.position_cell(position, self.config.core.world.cell_size, fields.shape[-2:])
        return fields[episode_index, goal_index, cell[0], cell[1]]

    def _blank_state(self, params: EnvParams, episode_index, mapper_key) -> EnvState:
        """The state at the start of an episode before the first observation."""
        episodes = params.episodes
        num_goals = self.config.episode.num_goals
        heading = episodes.start_heading[episode_index]
        pose = kinematics.Pose(position=episodes.start_position[episode_index], body_heading=heading,
                               camera_heading=heading)
        shape = params.scenes.occupancy.shape[1:]
        zero = jnp.zeros((), jnp.float32)
        return EnvState(
            pose=pose,
            global_map=jnp.zeros(shape, jnp.uint8),
            explored_area=zero,
            episode_index=episode_index,
            time=jnp.zeros((), jnp.int32),
            goal_index=jnp.zeros((), jnp.int32),
            goals_seen=jnp.zeros(num_goals, bool),
            goal_distance=self._goal_distance(params, episode_index, 0, pose.position),
            path_length=zero,
            path_length_at_found=jnp.zeros(num_goals, jnp.float32),
            motor_steps=jnp.zeros((), jnp.int32),
            angle_to_heuristic=zero,
            heuristic=heuristic.empty_result(self.config.core),
            previous_action=jnp.zeros(2, jnp.int32),
            mapper_key=mapper_key,
            body=self.embodiment.initial_body(pose, params.embodiment),
        )

    def _camera_poses(self, pose: kinematics.Pose) -> list[kinematics.Pose]:
        """The pose of each camera of the rig (one, or the four of ``four_cameras``)."""
        count = self.config.core.world.heading_count
        return [pose if offset == 0 else
                pose.replace(camera_heading=jnp.mod(pose.camera_heading + offset, count).astype(jnp.int32))
                for offset in self.config.camera_offsets]

    def _sense(self, state: EnvState, params: EnvParams, key: jax.Array) -> EnvState:
        """Depth scan, mapping and goal visibility from the state's pose (every camera of the rig).

        ``key`` draws the depth noise and the mapper's pose noise, only where they are on
        (``SensorConfig.depth_noise``, ``MapConfig.pose_noise``): noiseless sensing draws nothing.
        The rig's cameras share the step's registration error (one body pose) and draw their own
        depth errors.
        """
        core = self.config.core
        episode = state.episode_index
        occupancy = SceneOfBank(params.scenes.occupancy, params.episodes.scene_index[episode])
        depth_key, pose_key = jax.random.split(jax.random.fold_in(key, SENSE_KEY))
        offset = mapping.registration_offset(pose_key, core) if core.map.pose_noise > 0 else None
        goal_positions = cell_centres(params.episodes.goal_cells[episode], core.world.cell_size)
        global_map, area, seen = state.global_map, state.explored_area, state.goals_seen
        for camera, pose in enumerate(self._camera_poses(state.pose)):
            depths = sensors.depth_scan(occupancy, pose, core)
            if core.sensor.depth_noise > 0:
                camera_key = depth_key if camera == 0 else jax.random.fold_in(depth_key, camera)
                depths = sensors.noisy_depths(depths, camera_key, core.sensor)
            global_map, gain = mapping.update_global_map_with_gain(occupancy, global_map, pose, depths,
                                                                   state.mapper_key, core, offset)
            area = area + gain
            seen = seen | sensors.object_visibility(occupancy, pose, goal_positions, core)
        return state.replace(global_map=global_map, explored_area=area, goals_seen=seen)
