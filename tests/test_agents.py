"""Planner agents, rule-based cameras, the planner wrapper and the evaluation sweep."""

import dataclasses
import functools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxcam import episodes, evaluate
from jaxcam.agents import Agent, CameraInput, PlannerCameraEnv, camera_action, initial_camera_state
from jaxcam.config import AgentConfig, EpisodeConfig
from jaxcam.env import EnvConfig, EnvParams, MultiON
from jaxcam.kinematics import FORWARD, KEEP, TURN_CAMERA_LEFT, TURN_CAMERA_RIGHT, TURN_LEFT, TURN_RIGHT

HOUSE = """
########################
#..........#...........#
#..........#...........#
#......................#
#..........#...........#
#..........#####..######
#..........#...........#
#......................#
#..........#...........#
########################
"""


@pytest.fixture(scope="module")
def house(tiny_house):
    return tiny_house(HOUSE, scale=4, num_episodes=6, seed=1, num_goals=2)


def _planner_env(house, navigation, mapper, found_rule="oracle", agent_config=None):
    bank, config, episode_set, fields = house
    core = EnvConfig().core
    core = core.replace(map=core.map.__class__(mapper=mapper))
    config = dataclasses.replace(config, found_rule=found_rule)
    env = MultiON(EnvConfig(core=core, episode=config, auto_reset=False, reward="camera"))
    params = EnvParams(scenes=bank, episodes=episodes.make_bank(episode_set, fields))
    return PlannerCameraEnv(env, navigation, agent_config or AgentConfig()), params


def _sweep(house, agent_name, seed=0, steps=300, found_rule="oracle", agent_config=None):
    agent = Agent.parse(agent_name)
    from jaxcam.agents import MAPPER_OF

    wrapped, params = _planner_env(house, agent.navigation, MAPPER_OF[agent.navigation], found_rule, agent_config)
    camera = evaluate.rule_camera(agent.camera, wrapped.agent_config, 30.0)
    sweep = evaluate.make_sweep(wrapped, camera, steps)
    count = house[2].num_episodes
    keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(seed), i) for i in range(count)])
    record, curves = sweep(params, jnp.arange(count, dtype=jnp.int32), keys, camera.params)
    return jax.tree_util.tree_map(np.asarray, record), jax.tree_util.tree_map(np.asarray, curves)


def test_oracle_finds_every_goal_on_a_hand_made_house(house):
    record, _ = _sweep(house, "oracle+fixed")
    assert record["success"].min() == 1.0
    assert np.all(record["spl"] > 0.5)


def test_reference_goal_rule_walks_each_leg_to_the_goal(house):
    """Under the agent's own FOUND (ref) the oracle walks up to each goal instead of stopping
    1.5 m short: every episode still succeeds, and takes longer."""
    oracle_rule, _ = _sweep(house, "oracle+fixed")
    agent_rule, _ = _sweep(house, "oracle+fixed", found_rule="agent")
    assert agent_rule["success"].min() == 1.0
    assert np.all(agent_rule["episode_length"] > oracle_rule["episode_length"])


RULE_CAMERAS = ("fixed", "random", "swing", "heuristic", "spin")


def _any_rule_camera(agent_config):
    """Every rule camera in one compiled program: the camera of each env is the one its
    ``camera_index`` (a batch axis) names, so one compile covers them all."""

    def act(camera_index, observation, state, key):
        camera_input = CameraInput(relative_heading=observation["camera_relative_heading"],
                                   upcoming_navigation_action=observation["upcoming_navigation_action"],
                                   heuristic_relative_angle=observation["heuristic_relative_angle"], key=key)
        choices = [camera_action(name, camera_input, state, 30.0, agent_config) for name in RULE_CAMERAS]
        actions = jnp.stack([action for action, _ in choices])
        states = jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *[new for _, new in choices])
        return actions[camera_index], jax.tree_util.tree_map(lambda leaf: leaf[camera_index], states)

    return act


@functools.cache
def _agent_rule_rollout(navigation: str, steps: int):
    """A jitted rollout of a planner under the agent's own FOUND, every rule camera, recording per
    step the trigger of the FOUND called, whether it was false, and the goal the followed field
    was planned for."""
    from jaxcam.agents import MAPPER_OF

    config = EpisodeConfig(num_goals=2, found_rule="agent")
    core = EnvConfig().core
    core = core.replace(map=core.map.__class__(mapper=MAPPER_OF[navigation]))
    env = MultiON(EnvConfig(core=core, episode=config, auto_reset=False, reward="camera"))
    wrapped = PlannerCameraEnv(env, navigation, AgentConfig())
    act = _any_rule_camera(wrapped.agent_config)

    def one(params, episode_index, camera_index, key):
        observation, state = wrapped.reset_to_episode(key, params, episode_index)

        def body(carry, step_key):
            observation, state, camera_state, done = carry
            camera_key, env_key = jax.random.split(step_key)
            action, camera_state = act(camera_index, observation, camera_state, camera_key)
            observation, state, _, terminated, truncated, info = wrapped.step(env_key, state, action, params)
            trace = {"trigger": jnp.where(done, 0, info["found_trigger"]), "false_found": info["false_found"] & ~done,
                     "found": info["found"] & ~done, "goal_index": state.env.goal_index,
                     "following_goal": state.planner.following_goal, "done": done}
            return (observation, state, camera_state, done | terminated | truncated), trace

        carry = (observation, state, initial_camera_state(), jnp.bool_(False))
        return jax.lax.scan(body, carry, jax.random.split(key, steps))[1]

    return jax.jit(jax.vmap(one, in_axes=(None, 0, 0, 0)))


@pytest.mark.parametrize("navigation", [pytest.param("fbe", marks=pytest.mark.slow), "occant"])
@settings(max_examples=2, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_agent_rule_calls_found_on_a_short_path_only_near_the_goal_and_plans_each_goal_afresh(tiny_house,
                                                                                                 navigation, seed):
    """Over random episodes, every rule camera: a FOUND the planner calls because its path is
    short is never farther than 1.5 m from the goal, and once a goal is found the agent never
    follows that goal's field again (the old planner kept it when the next goal had been seen,
    stood at distance 0 on it and called a false FOUND at once)."""
    from jaxcam.agents.planners import NO_GOAL, PATH_SHORT

    other = tiny_house(HOUSE, scale=4, num_episodes=4, seed=seed, num_goals=2)
    episode_set, params = other.episode_set, other.params
    count = len(RULE_CAMERAS) * episode_set.num_episodes
    episode_index = jnp.tile(jnp.arange(episode_set.num_episodes, dtype=jnp.int32), len(RULE_CAMERAS))
    camera_index = jnp.repeat(jnp.arange(len(RULE_CAMERAS), dtype=jnp.int32), episode_set.num_episodes)
    keys = jax.random.split(jax.random.PRNGKey(seed), count)
    trace = jax.tree_util.tree_map(np.asarray, _agent_rule_rollout(navigation, 250)(params, episode_index,
                                                                                     camera_index, keys))
    short_calls = trace["trigger"] == PATH_SHORT
    assert short_calls.any(), "the planner never called FOUND: the test checks nothing"
    assert not (short_calls & trace["false_found"]).any(), "a FOUND on a short path farther than 1.5 m from the goal"
    live = ~trace["done"]
    assert np.all((trace["following_goal"][live] == NO_GOAL)
                  | (trace["following_goal"][live] == trace["goal_index"][live]))
    # The second goal is found as well, so the test sees plans made afresh after a found goal.
    assert trace["found"].sum(axis=1).max() == 2


@functools.cache
def _jitted_plan(navigation: str, core_config, agent_config, grid_shape):
    """The wrapped env's planner, jitted. The incremental one is told that the mapper wrote the whole
    grid (one box the grid's size at its corner): these tests hand it whole maps at once."""
    from jaxcam.agents import incremental, planners

    if agent_config.planner == "exact":
        return jax.jit(functools.partial(planners.plan, navigation, core_config=core_config,
                                         agent_config=agent_config))
    whole = jax.jit(functools.partial(incremental.plan, navigation, core_config=core_config,
                                      agent_config=agent_config, box_shape=grid_shape))

    def plan(*arguments, scene_extent):
        return whole(*arguments, scene_extent=scene_extent, box_origins=jnp.zeros((1, 2), jnp.int32))

    return plan


def _plan_setup(house, navigation="occant", planner="exact"):
    """(wrapped env, params, the start state of episode 0) under the agent's own FOUND."""
    wrapped, params = _planner_env(house, navigation, "anticipated", found_rule="agent",
                                   agent_config=AgentConfig(planner=planner))
    _, state = jax.jit(wrapped.reset_to_episode)(jax.random.PRNGKey(0), params, jnp.int32(0))
    return wrapped, params, state


def _plan_steps(setup, global_map, goal_seen, collided, steps=None):
    """The planner's found triggers over ``steps`` calls on a fixed map and pose (episode 0's start)."""
    wrapped, params, state = setup
    plan = _jitted_plan(wrapped.navigation, wrapped.config.core, wrapped.agent_config, global_map.shape)
    extra = {} if wrapped.agent_config.planner == "exact" else {
        "scene_extent": wrapped.env.scene_extent(state.env, params)}
    planner_state = state.planner
    triggers = []
    for step, collided_now in enumerate(collided if steps is None else [collided] * steps):
        planner_state, _, trigger = plan(planner_state, jnp.asarray(global_map, jnp.uint8), state.env.pose,
                                         jnp.int32(0), jnp.int32(0), jnp.bool_(goal_seen), jnp.bool_(step == 0),
                                         jnp.bool_(collided_now), params.episodes, params.scenes.occupancy[0],
                                         **extra)
        triggers.append(int(trigger))
    return triggers


def _true_map(params):
    return np.where(np.asarray(params.scenes.occupancy[0]), 2, 1).astype(np.uint8)


@pytest.mark.parametrize("planner", ["exact", "incremental"])
def test_agent_rule_calls_found_when_a_completed_plan_cannot_reach_the_goal(house, planner):
    """The reference's second trigger: a plan to the seen goal that fails (here a mapped ring of
    walls around the goal) makes the planner call FOUND, once the plan is complete; the incremental
    planner calls it alike."""
    from jaxcam.agents.planners import NOT_CALLED, PLANNING_FAILED

    interval = AgentConfig().replan_interval
    setup = _plan_setup(house, planner=planner)
    params = setup[1]
    global_map = _true_map(params)
    row, col = np.asarray(params.episodes.goal_cells[0, 0])
    ring = np.zeros_like(global_map, bool)
    ring[row - 4: row + 5, col - 4: col + 5] = True
    ring[row - 3: row + 4, col - 3: col + 4] = False
    triggers = _plan_steps(setup, np.where(ring, 2, global_map), True, False, steps=interval + 1)
    assert triggers[: interval - 1] == [NOT_CALLED] * (interval - 1)
    assert triggers[interval - 1] == PLANNING_FAILED
    # The same map without the ring: the plan reaches the agent, no call (the goal is far).
    triggers = _plan_steps(setup, global_map, True, False, steps=interval + 1)
    assert set(triggers) == {NOT_CALLED}


@pytest.mark.parametrize("planner", ["exact", "incremental"])
def test_agent_rule_calls_found_after_five_collisions_in_a_row(house, planner):
    """The reference's third trigger: 5 blocked moves in a row with the goal seen; a free move
    resets the count, and with the goal unseen nothing is called (by either planner)."""
    from jaxcam.agents.planners import COLLISIONS, NOT_CALLED

    setup = _plan_setup(house, planner=planner)
    global_map = _true_map(setup[1])
    bumps = [False, True, True, True, True, False, True, True, True, True, True]
    triggers = _plan_steps(setup, global_map, True, bumps)
    assert triggers == [NOT_CALLED] * 10 + [COLLISIONS]
    triggers = _plan_steps(setup, global_map, False, bumps)
    assert set(triggers) == {NOT_CALLED}


def test_planners_find_goals_and_metrics_obey_their_bounds(house):
    for name in ("occant+heuristic", "fbe+random"):
        record, curves = _sweep(house, name)
        assert record["progress"].mean() >= 0.5, name
        assert np.all(record["spl"] <= record["success"] + 1e-6)
        assert np.all(record["ppl"] <= record["progress"] + 1e-6)
        area = curves["explored_area"]
        assert np.all(np.diff(area, axis=1) >= -1e-4), "explored area never shrinks within an episode"


@pytest.mark.slow
def test_planners_on_the_map_cells_find_goals(house):
    for planner in ("incremental", "exact"):
        for name in ("occant+fixed", "fbe+fixed"):
            record, _ = _sweep(house, name, agent_config=AgentConfig(planner=planner, planning_stride=1))
            assert record["progress"].mean() >= 0.5, (planner, name)
            assert np.all(record["spl"] <= record["success"] + 1e-6)


@functools.cache
def _planner_rollout(navigation: str, planner: str, stride: int, steps: int):
    """A jitted rollout under the agent's FOUND, every rule camera, recording per step the navigation
    action, the found trigger, the goal the followed field was planned for and (incremental) the
    planning cells' bits, with the exact planner's masks coarsened beside them."""
    from jaxcam.agents import MAPPER_OF, incremental, planners

    config = EpisodeConfig(num_goals=2, found_rule="agent")
    core = EnvConfig().core
    core = core.replace(map=core.map.__class__(mapper=MAPPER_OF[navigation]))
    env = MultiON(EnvConfig(core=core, episode=config, auto_reset=False, reward="camera"))
    agent_config = AgentConfig(planner=planner, planning_stride=stride)
    wrapped = PlannerCameraEnv(env, navigation, agent_config)
    act = _any_rule_camera(agent_config)
    world = core.world

    def exact_bits(state, params):
        """planners.plan's masks over the grid, coarsened as the incremental planner keeps them."""
        planner_state, env_state = state.planner, state.env
        shape = env_state.global_map.shape
        marks = planner_state.marks
        valid = (marks >> incremental.TAG_SHIFT).astype(jnp.int32) == planner_state.episode_tag
        bumped, visited = valid & ((marks & incremental.BUMPED) != 0), valid & ((marks & incremental.VISITED) != 0)
        extent = env.scene_extent(env_state, params)
        outside = bumped | ((jnp.arange(shape[0])[:, None] >= extent[0]) | (jnp.arange(shape[1])[None, :] >= extent[1]))
        known = jnp.where(outside, jnp.uint8(2), env_state.global_map)
        from jaxcam import geodesic
        free = geodesic.built_map_free(known, world.agent_radius, world.cell_size)
        agent_cell = planners.position_cell(env_state.pose.position, world.cell_size, shape)
        frontiers = planners.frontier_cells(known, free, agent_cell, agent_config.frontier_min_distance_cells, visited)
        open_cells = (known == 0) & ~visited & free
        return (incremental.NAVIGABLE * planners.coarsen(free, stride) | incremental.FRONTIER
                * planners.coarsen(frontiers, stride) | incremental.OPEN * planners.coarsen(open_cells, stride))

    def one(params, episode_index, camera_index, key):
        observation, state = wrapped.reset_to_episode(key, params, episode_index)

        def body(carry, step_key):
            observation, state, camera_state, done = carry
            camera_key, env_key = jax.random.split(step_key)
            action, camera_state = act(camera_index, observation, camera_state, camera_key)
            observation, state, _, terminated, truncated, info = wrapped.step(env_key, state, action, params)
            trace = {"action": jnp.where(done, -1, info["navigation_action"]),
                     "trigger": jnp.where(done, 0, info["found_trigger"]),
                     "following_goal": jnp.where(done, -2, state.planner.following_goal),
                     # The field being built, summed (equal fields give equal sums, bit for bit).
                     "building": jnp.where(done, 0.0, jnp.sum(jnp.where(jnp.isfinite(state.planner.building),
                                                                          state.planner.building, -1.0)))}
            if planner == "incremental":
                marks = state.planner.marks
                valid = (marks >> incremental.TAG_SHIFT).astype(jnp.int32) == state.planner.episode_tag
                trace["visited"] = jnp.where(done, -1, jnp.count_nonzero(valid & ((marks & incremental.VISITED) != 0)))
                trace["bumped"] = jnp.where(done, -1, jnp.count_nonzero(valid & ((marks & incremental.BUMPED) != 0)))
                trace["bits_match"] = done | jnp.all(state.planner.blocks == exact_bits(state, params))
                trace["count_match"] = done | (state.planner.frontier_blocks
                                               == jnp.count_nonzero(state.planner.blocks & incremental.FRONTIER))
                trace["settled"] = ~done & (state.planner.settled_goal != incremental.UNSETTLED)
            else:
                trace["visited"] = jnp.where(done, -1, jnp.count_nonzero(state.planner.visited))
                trace["bumped"] = jnp.where(done, -1, jnp.count_nonzero(state.planner.bumped))
            return (observation, state, camera_state, done | terminated | truncated), trace

        carry = (observation, state, initial_camera_state(), jnp.bool_(False))
        return jax.lax.scan(body, carry, jax.random.split(key, steps))[1]

    return jax.jit(jax.vmap(one, in_axes=(None, 0, 0, 0)))


# Each case compiles two 160-step rollouts of every rule camera (minutes on 2 CPU cores): the default suite
# checks occant at stride 2, the slow suite (make test-all) every case.
@pytest.mark.parametrize(("navigation", "stride"), [pytest.param("fbe", 1, marks=pytest.mark.slow),
                                                    pytest.param("fbe", 2, marks=pytest.mark.slow),
                                                    pytest.param("occant", 1, marks=pytest.mark.slow), ("occant", 2)])
def test_the_incremental_planner_plans_what_the_exact_one_plans(house, navigation, stride):
    """The incremental planner (masks derived only where the map and the agent changed) keeps
    exactly the exact planner's masks, coarsened onto its planning grid, at every step, and so
    takes the same navigation actions and calls FOUND alike, over every rule camera."""
    from jaxcam.agents.planners import PATH_SHORT

    bank, _, _, _ = house
    config = EpisodeConfig(num_goals=2)
    episode_set, fields = episodes.sample_episodes(bank.navigable, bank.cell_size, 4, 11, config,
                                                   scene_names=bank.names, chunk_size=4)
    params = EnvParams(scenes=bank, episodes=episodes.make_bank(episode_set, fields))
    count = len(RULE_CAMERAS) * episode_set.num_episodes
    episode_index = jnp.tile(jnp.arange(episode_set.num_episodes, dtype=jnp.int32), len(RULE_CAMERAS))
    camera_index = jnp.repeat(jnp.arange(len(RULE_CAMERAS), dtype=jnp.int32), episode_set.num_episodes)
    keys = jax.random.split(jax.random.PRNGKey(5), count)
    traces = {planner: jax.tree_util.tree_map(np.asarray, _planner_rollout(navigation, planner, stride, 160)(
        params, episode_index, camera_index, keys)) for planner in ("incremental", "exact")}
    assert traces["incremental"]["bits_match"].all(), "the planning cells' bits left the exact masks"
    assert traces["incremental"]["count_match"].all()
    # The rollouts call FOUND on short paths (the other triggers, rare here, are tested on crafted maps above).
    assert (traces["exact"]["trigger"] == PATH_SHORT).any(), "no FOUND called: the triggers compare nothing"
    # Most steps' builds are settled, and their rounds were left out (with the same fields, below).
    assert traces["incremental"]["settled"].mean() > 0.3, "no settled builds: the skipped rounds are not tested"
    if stride == 2:  # at stride 1 the follower reads a window in local coordinates (rounding may differ)
        for name in ("action", "trigger", "following_goal", "visited", "bumped", "building"):
            np.testing.assert_array_equal(traces["incremental"][name], traces["exact"][name], err_msg=name)
    else:
        assert (traces["incremental"]["action"] == traces["exact"]["action"]).mean() > 0.95


def test_the_incremental_planners_marks_forget_the_previous_episode():
    """An episode start costs no pass over the grid: the marks of the earlier episode carry its tag
    and count as unmarked."""
    from jaxcam.agents import incremental
    from jaxcam.config import WorldConfig
    from jaxcam.kinematics import Pose

    world, agent_config = WorldConfig(), AgentConfig()
    marks = jnp.zeros((40, 40), jnp.uint16)
    pose = Pose(position=jnp.array([1.6, 1.6]), body_heading=jnp.int32(0), camera_heading=jnp.int32(0))
    occupancy = jnp.zeros((40, 40), bool)
    marked = incremental.update_marks(marks, jnp.int32(3), pose, jnp.bool_(False), occupancy, agent_config, world)
    visited = (np.asarray(marked) & incremental.VISITED) != 0
    assert visited[20, 20] and not visited[0, 0]
    # The next episode (tag 4) sees none of them until it marks its own.
    pose_far = pose.replace(position=jnp.array([0.4, 0.4]))
    again = np.asarray(incremental.update_marks(marked, jnp.int32(4), pose_far, jnp.bool_(False), occupancy,
                                                agent_config, world))
    valid = (again >> incremental.TAG_SHIFT) == 4
    assert not (valid & ((again & incremental.VISITED) != 0))[20, 20]
    assert (valid & ((again & incremental.VISITED) != 0))[5, 5]


def test_a_refined_coarse_field_is_the_fine_field_within_a_planning_cell():
    """Around a wall as thick as an inflated one (3 cells), the coarse field refined onto the
    map's cells stays within about one planning cell of the exact fine field."""
    from jaxcam import geodesic
    from jaxcam.agents.planners import coarsen, refine

    free = np.ones((37, 45), bool)
    free[10:30, 20:23] = False
    sources = np.zeros_like(free)
    sources[5, 7] = True
    for stride in (2,):
        fine = np.asarray(geodesic.distance_field(free, sources, 1.0))
        coarse = geodesic.distance_field(coarsen(jnp.asarray(free), stride), coarsen(jnp.asarray(sources), stride),
                                         1.0)
        refined = np.where(free, np.asarray(refine(coarse, stride))[: free.shape[0], : free.shape[1]], np.inf)
        finite = np.isfinite(fine)
        np.testing.assert_array_equal(np.isfinite(refined), finite)
        assert np.abs(refined[finite] - fine[finite]).max() <= 1.5 * stride


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), stride=st.sampled_from([2]))
def test_the_local_field_always_has_a_lower_neighbour_off_its_border_and_sources(seed, stride):
    """Every finite cell of the follower's window that is neither on the border nor a source has
    a neighbour it may step to (no corner cutting) of strictly lower value: the follower never
    stops on a plateau (the refined field alone left one at a door's edge)."""
    from jaxcam.agents.planners import LOCAL_RADIUS, coarsen, local_path_field

    rng = np.random.default_rng(seed)
    free = rng.random((40, 40)) > 0.25
    sources = np.zeros_like(free)
    sources[rng.integers(0, 40), rng.integers(0, 40)] = True
    coarse_free = coarsen(jnp.asarray(free), stride)
    coarse = geodesic_field(coarse_free, coarsen(jnp.asarray(sources & free), stride))
    agent_cell = jnp.asarray(rng.integers(0, 40, 2), jnp.int32)
    window = np.asarray(local_path_field(coarse, jnp.asarray(free), jnp.asarray(sources & free), agent_cell, stride))
    size = 2 * LOCAL_RADIUS + 1
    rows, cols = np.arange(size)[:, None] + np.asarray(agent_cell)[0] - LOCAL_RADIUS, \
        np.arange(size)[None, :] + np.asarray(agent_cell)[1] - LOCAL_RADIUS
    inside = (rows >= 0) & (rows < 40) & (cols >= 0) & (cols < 40)
    window_free = np.where(inside, free[np.clip(rows, 0, 39), np.clip(cols, 0, 39)], False)
    window_sources = np.where(inside, sources[np.clip(rows, 0, 39), np.clip(cols, 0, 39)], False)
    padded = np.pad(window, 1, constant_values=np.inf)
    padded_free = np.pad(window_free, 1, constant_values=False)
    for row in range(1, size - 1):
        for col in range(1, size - 1):
            value = window[row, col]
            if not np.isfinite(value) or window_sources[row, col]:
                continue
            lower = False
            for a, b in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)):
                if a and b and not (padded_free[1 + row + a, 1 + col] and padded_free[1 + row, 1 + col + b]):
                    continue
                lower |= padded[1 + row + a, 1 + col + b] < value
            assert lower, (row, col, value)


def geodesic_field(free, sources):
    from jaxcam import geodesic

    return geodesic.distance_field(free, sources, 1.0)


@pytest.mark.slow
def test_evaluation_with_one_seed_is_bit_identical_on_rerun(house):
    first, _ = _sweep(house, "fbe+random", seed=3, steps=60)
    second, _ = _sweep(house, "fbe+random", seed=3, steps=60)
    for name in first:
        np.testing.assert_array_equal(first[name], second[name])


def _input(relative, upcoming, angle=0.0):
    return CameraInput(relative_heading=jnp.int32(relative), upcoming_navigation_action=jnp.int32(upcoming),
                       heuristic_relative_angle=jnp.float32(angle), key=jax.random.PRNGKey(0))


def test_fixed_camera_follows_the_body_without_the_motor():
    state = initial_camera_state()
    assert int(camera_action("fixed", _input(0, FORWARD), state, 30.0, AgentConfig())[0]) == KEEP
    assert int(camera_action("fixed", _input(0, TURN_LEFT), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_LEFT
    assert int(camera_action("fixed", _input(0, TURN_RIGHT), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_RIGHT


def test_swing_stays_within_ninety_degrees_and_reverses():
    state = initial_camera_state()
    relative = 0
    seen = []
    for _ in range(30):
        action, state = camera_action("swing", _input(relative, FORWARD), state, 30.0, AgentConfig())
        relative = (relative + {KEEP: 0, TURN_CAMERA_LEFT: 1, TURN_CAMERA_RIGHT: -1}[int(action)]) % 12
        signed = relative - 12 if relative > 6 else relative
        seen.append(signed)
        assert abs(signed) <= 3
    assert max(seen) == 3 and min(seen) == -3


def test_heuristic_camera_turns_toward_theta_star():
    state = initial_camera_state()
    assert int(camera_action("heuristic", _input(0, FORWARD, 0.8), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_LEFT
    assert int(camera_action("heuristic", _input(0, FORWARD, -0.8), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_RIGHT
    assert int(camera_action("heuristic", _input(0, FORWARD, 0.2), state, 30.0, AgentConfig())[0]) == KEEP


def test_spin_turns_left_in_the_world_whatever_the_body_does():
    state = initial_camera_state()
    for upcoming in (FORWARD, TURN_LEFT, TURN_RIGHT):
        assert int(camera_action("spin", _input(2, upcoming, -0.8), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_LEFT


def test_planner_agents_call_found_themselves_by_default_and_end_to_end_ones_do_not():
    from jaxcam.training import TrainConfig

    assert Agent.parse("occant+heuristic").found_rule == "agent" and Agent.parse("fbe+expo").found_rule == "agent"
    assert Agent.parse("multion+expo").found_rule == "oracle"
    assert TrainConfig().episode_found_rule == "agent"
    assert TrainConfig.flat(agent="ddppo+fixed").episode_found_rule == "oracle"
    assert TrainConfig.flat(found_rule="oracle").episode_found_rule == "oracle"
    # The shared scenario leaves the rule to the agent until one is asked for.
    from jaxcam.scenario import ScenarioConfig

    assert ScenarioConfig().found_rule is None
    assert ScenarioConfig().for_agent(Agent.parse("occant+heuristic")).found_rule == "agent"
    assert ScenarioConfig().for_agent(Agent.parse("ddppo+fixed")).found_rule == "oracle"
    assert ScenarioConfig(found_rule="oracle").for_agent(Agent.parse("fbe+fixed")).found_rule == "oracle"
    assert TrainConfig().evaluation_scenario("transfer", "test").options(("found_rule",)) == " --found-rule agent"


def test_unknown_names_are_clear_errors():
    with pytest.raises(ValueError, match="navigation policy"):
        Agent.parse("astar+fixed")
    with pytest.raises(ValueError, match="camera policy"):
        Agent.parse("fbe+spiral")


def test_planner_needs_its_mapper(house):
    with pytest.raises(ValueError, match="anticipated"):
        _planner_env(house, "occant", "depth")


@pytest.mark.parametrize(
    "arguments, words",
    [
        (["--agents", "astar+fixed"], "navigation policy"),
        (["--num-goals", "4"], "--num-goals"),
        (["--family", "transfer", "--split", "train"], "has no 'train' split; use --split test"),
        (["--family", "procgen", "--split", "train"], "no shipped episode set"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(arguments, words, capsys):
    assert evaluate.main(arguments + ["--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert words in error and "\n" not in error and "Traceback" not in error


def test_cli_rejects_an_episode_set_for_another_n(tmp_path, capsys):
    path = evaluate.episode_set_for("transfer", "test", 2).save(tmp_path / "two.npz")
    assert evaluate.main(["--family", "transfer", "--episodes", str(path), "--num-goals", "3", "--no-progress"]) == 2
    assert "N=2" in capsys.readouterr().err


def test_cli_scores_an_agent_and_writes_tables(tmp_path, capsys):
    out = tmp_path / "table"
    code = evaluate.main(["--agents", "oracle+fixed", "--family", "transfer", "--num-goals", "1", "--num-episodes",
                          "4", "--seeds", "0", "--steps", "120", "--out", str(out), "--no-progress"])
    assert code == 0
    assert "oracle+fixed" in out.with_suffix(".md").read_text()
    result = json.loads(out.with_suffix(".json").read_text())["results"][0]
    # A planner agent's default is the reference's goal rule, and the table's header says so.
    assert result["found_rule"] == "agent" and len(result["per_episode"]["spl"]) == 4
    assert "FOUND by the agent rule" in out.with_suffix(".md").read_text()
    # The paper's oracle rule, by name on the command line and in the table's header (the scenario carries it
    # into the summary, evaluate.Evaluator; a second sweep here would compile the whole evaluation again).
    config = evaluate.parse_arguments(["--agents", "oracle+fixed", "--found-rule", "oracle"])
    assert config.scenario.found_rule == "oracle"
    assert "FOUND by the oracle rule" in evaluate.found_rule_note({"found_rule": config.scenario.found_rule})
