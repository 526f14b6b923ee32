"""The planner agents' per-step cost: one call of the fbe/occant planner on the training bank.

Usage::

    python -m benchmarks.planner                                # CPU: 16 and 64 envs
    python -m benchmarks.planner --batches 128 512 2048         # on a GPU

The anytime planner (``jaxcam.agents.planners``) runs one wavefront relaxation round on the
whole built map every step; on HouseExpo's training bank (387x461 cells padded) that round is
what a camera-training rollout waits for. One row per number of envs: the wall time of a
jitted, vmapped ``plan`` call on the states just after reset (the round's cost does not depend
on the map's content), its bytes by XLA's analysis and by ``benchmarks.traffic`` (the planner's
state updated in place). The round is ``geodesic.relax_cells``' sweep, ~2 (H + W) sequential row
updates, in the layout ``geodesic.sweep_layout`` picks for the backend (the variant column
names its rows per loop iteration). Rows before 2026-12-16 also compared other unrolls and the
log-depth "lines" round, since removed (the sweep in 8-row blocks won on the H100). Appends to
``benchmarks/results/planner.md`` and ``planner.jsonl``.
"""

from __future__ import annotations

import argparse
import dataclasses

import jax
import jax.numpy as jnp

from benchmarks.env import parse_planner
from benchmarks.harness import ResultWriter, bytes_accessed, device_memory_bytes, keeping_rows, time_compiled
from benchmarks.traffic import compiled_traffic
from jaxcam import geodesic
from jaxcam.agents import PlannerCameraEnv
from jaxcam.agents.planners import MAPPER_OF
from jaxcam.config import AgentConfig
from jaxcam.registry import make

COLUMNS = ["benchmark", "variant", "num_envs", "grid", "steps_per_second", "us_per_env_step", "ms_per_call",
           "compile_seconds", "bytes_per_env_step", "traffic_per_env_step", "device_memory_mb"]


# The column-sweep and diagonal-cost choices of ``geodesic.SweepLayout``, on the backend's batch layout and
# rows per iteration: "transposed" sweeps the columns on a transposed copy, "costs" reads the precomputed packed step
# grid (the other way derives the diagonal steps per line from the free grid).
LAYOUT_VARIANTS = {
    "transposed+costs": dict(transposed_columns=True, precomputed_costs=True),
    "transposed": dict(transposed_columns=True, precomputed_costs=False),
    "direct+costs": dict(transposed_columns=False, precomputed_costs=True),
    "direct": dict(transposed_columns=False, precomputed_costs=False),
}


def bench(writer, navigation: str, env, params, num_envs: int, agent_config: AgentConfig, grid: str) -> float:
    wrapped = PlannerCameraEnv(env, navigation, agent_config)
    keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
    _, state = jax.jit(jax.vmap(wrapped.reset, in_axes=(0, None)))(keys, params)

    def one_env(planner_state, env_state):
        return wrapped._plan(planner_state, env_state, params, jnp.bool_(False), jnp.bool_(False))

    step = jax.jit(jax.vmap(one_env))
    compile_seconds, seconds = time_compiled(step, (state.planner, state.env))
    bytes_per_call = bytes_accessed(step, (state.planner, state.env))
    # The planner's state updated in place, as in a rollout's scan (benchmarks.traffic).
    traffic = compiled_traffic(jax.jit(jax.vmap(one_env), donate_argnums=(0,)), (state.planner, state.env))
    rate = num_envs / seconds
    memory = device_memory_bytes()
    variant = (f"{navigation} {geodesic.sweep_layout().label()}, {agent_config.planner} planner, planning stride "
               f"{agent_config.planning_stride}")
    writer.add(benchmark="plan_step", variant=variant, num_envs=num_envs, grid=grid, steps_per_second=rate,
               us_per_env_step=1e6 / rate, ms_per_call=1e3 * seconds, compile_seconds=compile_seconds,
               bytes_per_env_step=None if bytes_per_call is None else bytes_per_call / num_envs,
               traffic_per_env_step=traffic.total / num_envs,
               device_memory_mb=None if memory is None else memory / 2**20)
    return rate


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--navigation", default="occant", choices=["fbe", "occant"])
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--split", default="train", help="scene split whose bank shape is measured (default train)")
    parser.add_argument("--batches", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--num-episodes", type=int, default=16, help="episodes in the bank (the cost ignores it)")
    parser.add_argument("--layouts", nargs="+", default=["backend"], choices=["backend", *LAYOUT_VARIANTS, "all"],
                        help="sweep layouts to time (default: the backend's; all: the four LAYOUT_VARIANTS)")
    parser.add_argument("--planners", nargs="+", default=["exact:1"], metavar="PLANNER:STRIDE",
                        help="AgentConfig.planner:planning_stride values to time (default exact:1: the exact planner "
                             "on the map's cells, whose sweep the layouts change)")
    parser.add_argument("--rows-per-iteration", type=int, nargs="+", default=None,
                        help="lines per sweep loop iteration to time with each layout (default: the backend's)")
    arguments = parser.parse_args(argv)
    writer = ResultWriter("planner", COLUMNS)
    writer.header()
    env, params = make(family=arguments.family, split=arguments.split, num_episodes=arguments.num_episodes,
                       mapper=MAPPER_OF[arguments.navigation], reward="camera")
    grid = "x".join(str(n) for n in params.scenes.shape) + f" {arguments.family}/{arguments.split}"
    with keeping_rows(writer):
        names = list(LAYOUT_VARIANTS) if "all" in arguments.layouts else arguments.layouts
        rows_choices = arguments.rows_per_iteration or [geodesic.sweep_layout().rows_per_iteration]
        for num_envs in arguments.batches:
            for name in names:
                for rows in rows_choices:
                    layout = dataclasses.replace(geodesic.sweep_layout(), rows_per_iteration=rows,
                                                 **LAYOUT_VARIANTS.get(name, {}))
                    for text in arguments.planners:
                        with geodesic.layout_override(layout):
                            bench(writer, arguments.navigation, env, params, num_envs, parse_planner(text), grid)
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
