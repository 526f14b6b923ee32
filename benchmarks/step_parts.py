"""Bytes and time of each part of one planner-agent step (issue 27: measure first).

Usage::

    python -m benchmarks.step_parts                                  # CPU: houseexpo train, 64 envs, 3 buckets
    python -m benchmarks.step_parts --num-envs 256 --num-buckets 1 3 --planners exact:1 incremental:2

The step is the one ``benchmarks.env`` times (occant planner + heuristic camera, auto-reset) on
the states of a rollout of ``--warmup`` steps. Each part is jitted and vmapped on its own over the
bucket's envs, on the same states: the move, the depth scan, the mapper, goal visibility, the
auto-reset swap, the planner (and each of its parts), the heuristic module (and its wavefront for
every env, which the module leaves out where no circle point is unexplored), the observation crop,
and the whole step inside a ``lax.scan`` (``full step``; ``full step, nothing left out`` is the same
step with ``SweepLayout.active_chunks = 0``: every env runs the rounds and the wavefront that
``geodesic.active_only`` leaves out, the measure of what the two skips save). A part that updates state in place (the
mapper's box write, the planner's fields) gets its state donated, as in the rollout's scan.

Columns: ``us_per_env_step`` (wall time per env), ``traffic_per_env_step`` (``benchmarks.traffic``:
each kernel of the compiled HLO reads its inputs and writes its outputs once, loops times their trip
counts, in-place updates by their windows) and XLA's own cost analysis (``xla_bytes_per_env_step``,
which counts loops once and in-place scatters whole; see ``benchmarks/traffic.py``). The incremental
planner's sweep round runs only the chunks of the batch that hold an unsettled build
(``geodesic.relax_unsettled_cells``), a loop whose trip count the compiled program does not know, so
the traffic counts one chunk (``SweepLayout.active_chunks``: a quarter of the envs on the CPU; the GPU
leaves none out); its time is what the step pays, and ``sweep round of every field`` is the round
without the skip, on the same states. At the default ``--warmup`` of 24 steps, a multiple of
``replan_interval``, every env's build restarts at the measured step (the envs start together), so the
round's row is the skip's worst case, every chunk run; the full step's scan covers the next steps too.
Parts are measured alone, so they do not sum exactly to the full step (fusion across parts, shared reads).
Appends to ``benchmarks/results/step_parts.md`` and ``step_parts.jsonl``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
import warnings

import jax
import jax.numpy as jnp

from benchmarks import env as env_benchmark
from benchmarks.harness import ResultWriter, block, bytes_accessed, keeping_rows, time_compiled
from benchmarks.traffic import traffic
from jaxcam import geodesic, heuristic, mapping, sensors
from jaxcam.agents import incremental, planners
from jaxcam.episodes import cell_centres
from jaxcam.evaluate import rule_camera

COLUMNS = ["benchmark", "part", "planner", "num_envs", "num_buckets", "cells_per_env", "us_per_env_step",
           "traffic_per_env_step", "xla_bytes_per_env_step", "share_of_step_traffic", "compile_seconds"]


def env_parts(wrapped):
    """{part name: (function(params, state, key) -> outputs, donated: whether state is updated in place)}
    for the env's own parts (``PlannerCameraEnv`` state, one env)."""
    env = wrapped.env
    core = env.config.core

    def occupancy(params, state):
        return params.scenes.occupancy[params.episodes.scene_index[state.env.episode_index]]

    def move(params, state, key):
        return env.embodiment.move(key, occupancy(params, state), params.episodes.scene_index[state.env.episode_index],
                                   state.env.body, state.env.pose, state.upcoming_navigation_action, jnp.int32(0),
                                   params.embodiment)

    def depth(params, state, key):
        return sensors.depth_scan(occupancy(params, state), state.env.pose, core)

    def mapper(params, state, key):
        depths = jnp.full((core.sensor.image_width,), core.sensor.max_depth, jnp.float32)
        return mapping.update_global_map_with_gain(occupancy(params, state), state.env.global_map, state.env.pose,
                                                   depths, state.env.mapper_key, core)

    def visibility(params, state, key):
        goals = cell_centres(params.episodes.goal_cells[state.env.episode_index], core.world.cell_size)
        return sensors.object_visibility(occupancy(params, state), state.env.pose, goals, core)

    def auto_reset(params, state, key):
        blank = env._blank_state(params, state.env.episode_index, state.env.mapper_key)
        done = state.env.time < 0  # traced, never true: the swap's cost, not its effect
        return jax.tree_util.tree_map(lambda fresh, current: jnp.where(done, fresh, current), blank, state.env)

    def heuristic_module(params, state, key):
        return heuristic.heuristic_direction(state.env.global_map, state.env.pose, state.upcoming_navigation_action,
                                             core, env.scene_extent(state.env, params))

    def heuristic_every_wavefront(params, state, key):
        # The module's wavefront for every env, as before it was left out where no circle point is unexplored.
        _, point_cells = heuristic.circle_points(state.env.pose, core)
        agent_cell = jnp.floor(state.env.pose.position[::-1] / core.world.cell_size).astype(jnp.int32)
        block = heuristic._navigable_block(state.env.global_map, agent_cell, point_cells, core,
                                           env.scene_extent(state.env, params))
        return heuristic._point_distances(*block, core)

    def crop(params, state, key):
        return mapping.network_crop(state.env.global_map, state.env.pose.position, state.env.pose.camera_heading, core)

    return {"move (kinematics)": (move, False), "depth scan": (depth, False), "mapper + registration": (mapper, True),
            "goal visibility": (visibility, False), "auto-reset swap": (auto_reset, True),
            "heuristic module": (heuristic_module, False),
            "heuristic: wavefront of every env": (heuristic_every_wavefront, False), "observation crop": (crop, False)}


def planner_parts(wrapped):
    """The exact planner's parts (``agents.planners.plan``, fbe / occant) as the benchmark's functions:
    each recomputes what it needs from the state, so a part's row is what that part adds."""
    if wrapped.incremental:
        return incremental_parts(wrapped)
    env, agent_config = wrapped.env, wrapped.agent_config
    core = env.config.core
    world = core.world

    def inputs(params, state):
        occupancy = params.scenes.occupancy[params.episodes.scene_index[state.env.episode_index]]
        extent = env.scene_extent(state.env, params)
        return occupancy, extent, state.env.time == 0

    def collision_map(params, state, key):
        occupancy, _, start = inputs(params, state)
        bumped = jnp.where(start, False, state.planner.bumped)
        return planners.mark_collision(bumped, occupancy, state.env.pose, state.env.time > 3, world)

    def visited_mask(params, state, key):
        _, _, start = inputs(params, state)
        visited = jnp.where(start, False, state.planner.visited)
        return visited | planners.near_position(visited.shape, state.env.pose.position, agent_config.visited_radius,
                                                world.cell_size)

    def built_map(params, state, key):
        _, extent, _ = inputs(params, state)
        shape = state.env.global_map.shape
        outside = state.planner.bumped | ((jnp.arange(shape[0])[:, None] >= extent[0])
                                          | (jnp.arange(shape[1])[None, :] >= extent[1]))
        global_map = jnp.where(outside, jnp.uint8(2), state.env.global_map)
        return global_map, geodesic.built_map_free(global_map, world.agent_radius, world.cell_size)

    def frontiers(params, state, key):
        global_map, free = built_map(params, state, key)
        agent_cell = planners.position_cell(state.env.pose.position, world.cell_size, global_map.shape)
        found = planners.frontier_cells(global_map, free, agent_cell, agent_config.frontier_min_distance_cells,
                                        state.planner.visited)
        return jnp.where(jnp.any(found), found, (global_map == 0) & ~state.planner.visited & free)

    def wavefront_start(params, state, key):
        stride = agent_config.planning_stride
        free = state.env.global_map != 2
        return geodesic.initial_cells(planners.coarsen(free, stride), planners.coarsen(state.planner.visited, stride))

    def sweep_round(params, state, key):
        stride = agent_config.planning_stride
        free = planners.coarsen(state.env.global_map != 2, stride)
        return geodesic.relax_cells(state.planner.building, free, agent_config.relaxations_per_step)

    def whole_planner(params, state, key):
        occupancy, extent, start = inputs(params, state)
        goal_seen = state.env.goals_seen[state.env.goal_index]
        return planners.plan(wrapped.navigation, state.planner, state.env.global_map, state.env.pose,
                             state.env.episode_index, state.env.goal_index, goal_seen, start, state.env.time > 3,
                             params.episodes, occupancy, core, agent_config, scene_extent=extent)

    return {"planner (all)": (whole_planner, True), "planner: collision map": (collision_map, True),
            "planner: visited mask": (visited_mask, True), "planner: built map + inflation": (built_map, False),
            "planner: frontiers": (frontiers, False), "planner: wavefront start": (wavefront_start, False),
            "planner: sweep round": (sweep_round, True)}


def runs_round(state, agent_config):
    """Whether the incremental planner's build runs a round at the step from ``state`` (one env; the
    episode starts where the env's time is 0, as ``PlannerCameraEnv.step`` passes it)."""
    env_state = state.env
    goal_seen = env_state.goals_seen[env_state.goal_index]
    _, restart = planners.build_target(state.planner, goal_seen, env_state.goal_index, env_state.time == 0,
                                       agent_config)
    return incremental.runs_round(state.planner, env_state.goal_index, restart)


def incremental_parts(wrapped):
    """The incremental planner's parts (``agents.incremental.plan``)."""
    env, agent_config = wrapped.env, wrapped.agent_config
    core = env.config.core
    world, stride = core.world, agent_config.planning_stride

    def context(params, state):
        env_state = state.env
        occupancy = params.scenes.occupancy[params.episodes.scene_index[env_state.episode_index]]
        agent_cell = incremental.position_cell(env_state.pose.position, world.cell_size, env_state.global_map.shape)
        goal_cell = params.episodes.goal_cells[env_state.episode_index, env_state.goal_index]
        extent = env.scene_extent(env_state, params)

        def derive_at(first, shape):
            return incremental.derive(env_state.global_map, state.planner.marks, state.planner.episode_tag, first,
                                      shape, extent, agent_cell, goal_cell, agent_config, world)

        return occupancy, agent_cell, derive_at

    def marks(params, state, key):
        occupancy, _, _ = context(params, state)
        return incremental.update_marks(state.planner.marks, state.planner.episode_tag, state.env.pose,
                                        state.env.time > 3, occupancy, agent_config, world)

    def box_masks(params, state, key):
        _, _, derive_at = context(params, state)
        planner = state.planner
        blocks, count = planner.blocks, planner.frontier_blocks
        for origin in env.box_origins(state.env):
            blocks, count, _, _ = incremental.update_blocks(
                blocks, count, (origin - 1) // stride, incremental.box_blocks(mapping.box_shape(core), stride, world),
                derive_at, stride, world)
        return blocks, count

    def agent_masks(params, state, key):
        _, agent_cell, derive_at = context(params, state)
        reach = incremental.agent_reach(agent_config, world)
        return incremental.update_blocks(state.planner.blocks, state.planner.frontier_blocks,
                                         (agent_cell - reach) // stride, (2 * reach // stride + 2,) * 2, derive_at,
                                         stride, world)[:2]

    def sweep_round(params, state, key):
        # The step's round: the builds that are settled under the current goal and not restarting are left out.
        free = (state.planner.blocks & incremental.NAVIGABLE) != 0
        return geodesic.relax_unsettled_cells(state.planner.building, free, agent_config.relaxations_per_step,
                                              runs_round(state, agent_config))

    def every_field_round(params, state, key):
        free = (state.planner.blocks & incremental.NAVIGABLE) != 0
        return geodesic.relax_cells(state.planner.building, free, agent_config.relaxations_per_step)

    def whole_planner(params, state, key):
        return wrapped._plan(state.planner, state.env, params, state.env.time == 0, state.env.time > 3)

    return {"planner (all)": (whole_planner, True), "planner: marks (visited, collision map)": (marks, True),
            "planner: masks under the mapper box": (box_masks, True),
            "planner: masks around the agent": (agent_masks, True), "planner: sweep round": (sweep_round, True),
            "planner: sweep round of every field": (every_field_round, True)}


def timed_traffic(jitted, arguments) -> tuple[float, float]:
    """(compile seconds, ``benchmarks.traffic`` bytes of one call) of a jitted function."""
    start = time.perf_counter()
    compiled = jitted.lower(*arguments).compile()
    return time.perf_counter() - start, traffic(compiled.as_text()).total


def steady_seconds(jitted, arguments, donated: bool) -> float:
    """Seconds per steady-state call; a call that consumes its donated state (argument 1) runs on
    fresh copies made outside the timing."""
    if not donated:
        return time_compiled(jitted, arguments)[1]
    copies = [jax.tree_util.tree_map(jnp.copy, arguments[1]) for _ in range(4)]
    block(copies)
    _, seconds = time_compiled(lambda first, _state, *rest: jitted(first, copies.pop(), *rest), arguments,
                               minimum_seconds=0.0, minimum_calls=3)
    return seconds


def measure(writer, name, function, donated, bucket_params, state, key, num_envs, num_buckets, cells,
            planner_name, step_traffic=None):
    """One row: ``function(params, state, key)`` for one env, vmapped over each bucket's envs."""

    def batched(params_tuple, states, key):
        outputs = []
        for params, bucket_state in zip(params_tuple, states, strict=True):
            count = jax.tree_util.tree_leaves(bucket_state)[0].shape[0]
            keys = jax.random.split(key, count)
            outputs.append(jax.vmap(function, in_axes=(None, 0, 0))(params, bucket_state, keys))
        return outputs

    states = state
    jitted = jax.jit(batched, donate_argnums=(1,) if donated else ())
    arguments = (bucket_params, states, key)
    compile_seconds, traffic = timed_traffic(jitted, arguments)
    xla = bytes_accessed(jitted, arguments)
    seconds = steady_seconds(jitted, arguments, donated)
    return writer.add(benchmark="step_part", part=name, planner=planner_name, num_envs=num_envs,
                      num_buckets=num_buckets, cells_per_env=cells, us_per_env_step=1e6 * seconds / num_envs,
                      traffic_per_env_step=traffic / num_envs,
                      xla_bytes_per_env_step=None if xla is None else xla / num_envs,
                      share_of_step_traffic=None if step_traffic is None else traffic / num_envs / step_traffic,
                      compile_seconds=compile_seconds)


def full_step(writer, env, camera, bucket_params, carry, num_envs, num_buckets, cells, planner_name, steps: int,
              part: str = "full step"):
    """The whole step (camera, env, planner, heuristic, crop) in a donated ``lax.scan`` of ``steps`` steps, in
    the sweep layout in force when it is called."""
    step = env_benchmark.step_function(env, camera)
    jitted = jax.jit(env_benchmark.rollout_function(step, steps), donate_argnums=(1,))
    key = jax.random.PRNGKey(2)
    compile_seconds, traffic = timed_traffic(jitted, (bucket_params, carry, key))
    traffic /= steps
    xla = bytes_accessed(jax.jit(step, donate_argnums=(1,)), (bucket_params, carry, key))
    seconds = steady_seconds(jitted, (bucket_params, carry, key), True)
    writer.add(benchmark="step_part", part=part, planner=planner_name, num_envs=num_envs,
               num_buckets=num_buckets, cells_per_env=cells, us_per_env_step=1e6 * seconds / (num_envs * steps),
               traffic_per_env_step=traffic / num_envs,
               xla_bytes_per_env_step=None if xla is None else xla / num_envs, share_of_step_traffic=1.0,
               compile_seconds=compile_seconds)
    return traffic / num_envs


def measure_configuration(writer, wrapped, params, num_envs: int, num_buckets: int, planner_name: str, warmup: int,
                          steps: int) -> None:
    """Every part's row and the full step's for one planner on one bank layout."""
    camera = rule_camera("heuristic", wrapped.agent_config, wrapped.config.core.world.heading_step_degrees)
    env, bucket_params = env_benchmark.bucketed(wrapped, params, num_buckets, num_envs)
    cells = sum(count * p.scenes.shape[0] * p.scenes.shape[1]
                for count, p in zip(env.num_envs, bucket_params, strict=True)) / num_envs
    carry = env_benchmark.initial_carry(env, camera, bucket_params, num_envs)
    warm = jax.jit(env_benchmark.rollout_function(env_benchmark.step_function(env, camera), warmup))
    carry, _ = warm(bucket_params, carry, jax.random.PRNGKey(1))
    step_traffic = full_step(writer, env, camera, bucket_params, carry, num_envs, num_buckets, cells, planner_name,
                             steps)
    # The same step with nothing left out: the settled builds' rounds and the heuristic's wavefront where no
    # circle point is unexplored run for every env (geodesic.active_only, active_chunks = 0).
    with geodesic.layout_override(dataclasses.replace(geodesic.sweep_layout(), active_chunks=0)):
        full_step(writer, env, camera, bucket_params, carry, num_envs, num_buckets, cells, planner_name, steps,
                  part="full step, nothing left out")
    key = jax.random.PRNGKey(3)
    for name, (function, donated) in {**env_parts(wrapped), **planner_parts(wrapped)}.items():
        measure(writer, name, function, donated, bucket_params, carry[1], key, num_envs, num_buckets, cells,
                planner_name, step_traffic)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--split", default="train")
    parser.add_argument("--num-scenes", type=int, default=0, help="first K scenes of the split (0: all)")
    parser.add_argument("--num-episodes", type=int, default=64)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[64])
    parser.add_argument("--num-buckets", type=int, nargs="+", default=[3])
    parser.add_argument("--planners", nargs="+", default=["exact:1", "incremental:2"], metavar="PLANNER:STRIDE",
                        help="AgentConfig.planner:planning_stride values (default exact:1, the reference, and "
                             "incremental:2)")
    parser.add_argument("--warmup", type=int, default=24, help="steps of rollout before the states are measured")
    parser.add_argument("--steps", type=int, default=8, help="steps of the full step's scan")
    arguments = parser.parse_args(argv)
    # Small scalars of a donated state cannot be reused in place; the grids can, which is what matters.
    warnings.filterwarnings("ignore", message="Some donated buffers were not usable")
    writer = ResultWriter("step_parts", COLUMNS)
    writer.header()
    agents, params = env_benchmark.build(arguments.family, arguments.split, arguments.num_scenes or None,
                                         arguments.num_episodes, arguments.planners)
    with keeping_rows(writer):
        for num_envs in arguments.num_envs:
            for num_buckets in arguments.num_buckets:
                for wrapped in agents.values():
                    measure_configuration(writer, wrapped, params, num_envs, num_buckets,
                                          env_benchmark.agent_label(wrapped.agent_config), arguments.warmup,
                                          arguments.steps)
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
