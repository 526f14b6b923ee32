"""How many of the incremental planner's builds need a round, step by step (issue 27).

Usage::

    python -m benchmarks.settled                          # CPU: houseexpo train, 256 envs, 3 buckets, 96 steps

A build whose last round lowered nothing is settled, and the step leaves its rounds out
(``geodesic.relax_unsettled_cells``) until it restarts or the goal changes. This runs the step
``benchmarks.env`` times (occant planner + heuristic camera, auto-reset) and writes, per bucket, the
share of envs whose build runs a round at a step (``run_share``: unsettled, restarting or with a new
goal) and the share of the step's chunks that run (``chunk_share``, with ``geodesic.SweepLayout.active_chunks``
chunks a bucket), over the steps after ``--warmup``. ``heuristic_share`` is the share of envs with an
unexplored point on the heuristic module's circle: only there can its bounded wavefront decide theta*
(elsewhere no point is explorable, whatever the distances), which bounds what leaving the wavefront out
elsewhere could save. ``line_share`` is the share of envs with an unexplored circle point whose octile line
from the agent is blocked on the module's block (``octile_line_free``): where every unexplored point's line
is free, each such point's distance is its line's (under gamma), so only these envs would need the
wavefront (docs/design/performance.md, "The heuristic on a coarser grid"). ``line_misses`` counts the
(env, step, point) cases where a free line's point is not explorable by the module's own wavefront: 0
confirms that bound on these steps. Appends to ``benchmarks/results/settled.md`` and ``settled.jsonl``.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import env as env_benchmark
from benchmarks import step_parts
from benchmarks.harness import ResultWriter, keeping_rows
from jaxcam import geodesic, heuristic
from jaxcam.evaluate import rule_camera

COLUMNS = ["benchmark", "planner", "num_envs", "bucket", "bucket_envs", "grid", "steps", "run_share", "chunk_share",
           "heuristic_share", "line_share", "line_misses"]


def octile_line_free(free, start, ends, steps: int):
    """bool[K]: whether one octile path from ``start`` (int32[2]) to each of ``ends`` (int32[K, 2]) crosses free
    cells of ``free`` only: its diagonal steps first, then its straight ones, each diagonal step with both cells
    beside it free (the wavefront's no-corner-cutting rule). ``steps`` (static) bounds the path's length."""
    size = jnp.asarray(free.shape, jnp.int32)

    def one(end):
        delta = end - start
        sign, length = jnp.sign(delta), jnp.abs(delta)
        diagonal, total = length.min(), length.max()
        straight = jnp.where(length[0] > length[1], jnp.array([1, 0]), jnp.array([0, 1])) * sign
        t = jnp.arange(1, steps + 1)[:, None]
        before = start + jnp.minimum(t - 1, diagonal) * sign + jnp.maximum(t - 1 - diagonal, 0) * straight
        after = start + jnp.minimum(t, diagonal) * sign + jnp.maximum(t - diagonal, 0) * straight
        is_diagonal = t[:, 0] <= diagonal
        sides = (jnp.stack([after[:, 0], before[:, 1]], -1), jnp.stack([before[:, 0], after[:, 1]], -1))
        cells = jnp.stack([after, *sides], 1)  # [steps, 3, 2]
        inside = jnp.all((cells >= 0) & (cells < size), -1)
        clipped = jnp.clip(cells, 0, size - 1)
        open_cells = free[clipped[..., 0], clipped[..., 1]] & inside
        needed = (t[:, 0] <= total)[:, None] & jnp.stack([jnp.ones_like(is_diagonal), is_diagonal, is_diagonal], 1)
        return jnp.all(open_cells | ~needed) & (total <= steps)

    return jax.vmap(one)(ends)


def line_counts(global_map, pose, extent, core):
    """(whether a circle point is unexplored, whether an unexplored one has a blocked octile line, how many
    unexplored points with a free line the module's own wavefront does not call explorable) for one env."""
    _, cells = heuristic.circle_points(pose, core)
    unexplored = heuristic.unexplored_points(global_map, cells, extent)
    agent_cell = jnp.floor(jnp.asarray(pose.position, jnp.float32)[::-1] / core.world.cell_size).astype(jnp.int32)
    free, local_agent, local_points = heuristic._navigable_block(global_map, agent_cell, cells, core, extent)
    line_free = octile_line_free(free, local_agent, local_points, heuristic.radius_cells(core))
    explorable = heuristic.heuristic_direction(global_map, pose, 0, core, extent).explorable
    return jnp.any(unexplored), jnp.any(unexplored & ~line_free), jnp.sum(unexplored & line_free & ~explorable)


def run_shares(env, wrapped, camera, bucket_params, carry, steps: int):
    """float[steps, buckets, 5]: (share of envs that run a round, share of chunks that run, share of envs
    with an unexplored circle point, share with one whose octile line is blocked, line misses) per step."""
    agent_config, core = wrapped.agent_config, wrapped.config.core
    step = env_benchmark.step_function(env, camera)

    def body(carry, key):
        states = carry[1]
        shares = []
        for state, params in zip(states, bucket_params, strict=True):
            runs = jax.vmap(step_parts.runs_round, in_axes=(0, None))(state, agent_config)
            count = runs.shape[0]
            chunk = geodesic.active_chunk_size(count)
            extent = jax.vmap(wrapped.env.scene_extent, in_axes=(0, None))(state.env, params)
            unexplored, blocked, misses = jax.vmap(line_counts, in_axes=(0, 0, 0, None))(
                state.env.global_map, state.env.pose, extent, core)
            chunks = geodesic.sweep_layout().active_chunks  # 0: nothing left out, every chunk runs
            chunk_share = jnp.ceil(runs.sum() / chunk) / chunks if chunks else jnp.float32(1.0)
            shares.append(jnp.stack([runs.mean(), chunk_share, unexplored.mean(), blocked.mean(),
                                     misses.sum().astype(jnp.float32)]))
        carry, _ = step(bucket_params, carry, key)
        return carry, jnp.stack(shares)

    rollout = jax.jit(lambda carry, key: jax.lax.scan(body, carry, jax.random.split(key, steps)))
    return np.asarray(rollout(carry, jax.random.PRNGKey(1))[1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--split", default="train")
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--num-buckets", type=int, default=3)
    parser.add_argument("--steps", type=int, default=96)
    parser.add_argument("--warmup", type=int, default=32, help="first steps left out of the shares")
    arguments = parser.parse_args(argv)
    if arguments.warmup >= arguments.steps:
        parser.error(f"--warmup ({arguments.warmup}) must be below --steps ({arguments.steps})")
    writer = ResultWriter("settled", COLUMNS)
    writer.header()
    agents, params = env_benchmark.build(arguments.family, arguments.split, None, arguments.num_envs,
                                         ["incremental:2"])
    wrapped = agents["incremental:2"]
    camera = rule_camera("heuristic", wrapped.agent_config, wrapped.config.core.world.heading_step_degrees)
    env, bucket_params = env_benchmark.bucketed(wrapped, params, arguments.num_buckets, arguments.num_envs)
    keys = jax.random.split(jax.random.PRNGKey(0), arguments.num_envs)
    observation, state = jax.jit(env.reset_batch)(keys, bucket_params)
    carry = (observation, state, jax.vmap(lambda _: camera.init())(keys))
    with keeping_rows(writer):
        shares = run_shares(env, wrapped, camera, bucket_params, carry, arguments.steps)
        for bucket, (count, bucket_param) in enumerate(zip(env.num_envs, bucket_params, strict=True)):
            measured = shares[arguments.warmup:, bucket]
            writer.add(benchmark="settled", planner=env_benchmark.agent_label(wrapped.agent_config),
                       num_envs=arguments.num_envs, bucket=bucket, bucket_envs=count,
                       grid="x".join(str(n) for n in bucket_param.scenes.shape),
                       steps=arguments.steps - arguments.warmup, run_share=float(measured[:, 0].mean()),
                       chunk_share=float(measured[:, 1].mean()), heuristic_share=float(measured[:, 2].mean()),
                       line_share=float(measured[:, 3].mean()), line_misses=int(measured[:, 4].sum()))
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
