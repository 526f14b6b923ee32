"""The heuristic module's wavefront on its own: the bounded kernel against the full-grid one, and its squares.

Command::

    python -m benchmarks.heuristic_kernel [--num-envs 256] [--ball-chunks 9 4 6 12 18 36] [--repeats 3]

``heuristic._point_distances`` runs ``geodesic.bounded_distance_field`` (R = 36 relaxations on
growing squares, exact below R cells) on the 73 x 73 block around each agent. This times it, vmapped
over ``--num-envs`` blocks of rooms with doors and 5 % clutter, against ``geodesic.distance_field`` on the
same blocks cut at R (the converging sweep the planners use), and with each number of growing squares
of ``--ball-chunks`` (``geodesic._ball_chunks``, 9 at R = 36). Every variant must give the same finite
cells; each is timed ``--repeats`` times in turn, so a box's load shows as spread, not as a ranking.
Rows go to ``benchmarks/results/heuristic_kernel.md`` with the command, commit and machine
(docs/design/performance.md, "A step that costs what it observes").
"""

from __future__ import annotations

import argparse
import contextlib

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.harness import ResultWriter, keeping_rows, time_compiled
from jaxcam import geodesic

RADIUS = 36  # heuristic.radius_cells at the defaults: gamma 2.88 m over 0.08 m cells
CELL_SIZE = 0.08
COLUMNS = ["benchmark", "kernel", "num_envs", "block", "repeat", "us_per_env"]


def room_blocks(num_envs: int, seed: int = 0) -> np.ndarray:
    """bool[num_envs, 2R+1, 2R+1]: three walls each way with an 8-cell door, 5 % clutter, the centre free."""
    size = 2 * RADIUS + 1
    rng = np.random.default_rng(seed)
    free = np.ones((num_envs, size, size), bool)
    for block in free:
        for wall in rng.integers(5, size - 5, 3):
            block[wall, :] = False
            door = rng.integers(0, size - 8)
            block[wall, door:door + 8] = True
            block[:, wall] = False
            door = rng.integers(0, size - 8)
            block[door:door + 8, wall] = True
        block &= rng.random((size, size)) > 0.05
        block[RADIUS, RADIUS] = True
    return free


@contextlib.contextmanager
def ball_chunks(chunks: int):
    """Trace ``bounded_distance_field`` with ``chunks`` growing squares (``geodesic._ball_chunks``)."""
    original = geodesic._ball_chunks
    geodesic._ball_chunks = lambda radius_cells: chunks
    try:
        yield
    finally:
        geodesic._ball_chunks = original


def kernels(ball_chunk_counts) -> dict:
    """name -> jitted vmapped kernel (blocks, centres) -> distances float32[B, 2R+1, 2R+1]."""
    size = 2 * RADIUS + 1
    source = jnp.zeros((size, size), bool).at[RADIUS, RADIUS].set(True)

    def full(free, centre):
        distances = geodesic.distance_field(free, source, CELL_SIZE)
        return jnp.where(distances <= RADIUS * CELL_SIZE + 1e-5, distances, jnp.inf)

    found = {}
    for chunks in ball_chunk_counts:
        with ball_chunks(chunks):
            bounded = jax.jit(jax.vmap(lambda free, centre: geodesic.bounded_distance_field(
                free, centre, RADIUS, CELL_SIZE)[0]))
            found[f"bounded, {chunks} squares"] = (bounded, chunks)
    found["distance_field cut at R"] = (jax.jit(jax.vmap(full)), None)
    return found


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--ball-chunks", type=int, nargs="+", default=[9, 4, 6, 12, 18, 36])
    parser.add_argument("--repeats", type=int, default=3)
    arguments = parser.parse_args(argv)
    if arguments.num_envs < 1 or arguments.repeats < 1 or min(arguments.ball_chunks) < 1:
        parser.error("--num-envs, --repeats and every --ball-chunks value must be >= 1")
    free = jnp.asarray(room_blocks(arguments.num_envs))
    centres = jnp.full((arguments.num_envs, 2), RADIUS, jnp.int32)
    writer = ResultWriter("heuristic_kernel", COLUMNS)
    writer.header()
    variants = kernels(arguments.ball_chunks)
    reference = None
    for name, (kernel, chunks) in variants.items():  # traced (in its square count) and checked first
        with ball_chunks(chunks) if chunks else contextlib.nullcontext():
            finite = np.isfinite(np.asarray(kernel(free, centres)))
        if reference is None:
            reference = finite
        elif not np.array_equal(finite, reference):
            raise SystemExit(f"{name} gives other finite cells than {next(iter(variants))}")
    with keeping_rows(writer):
        for repeat in range(arguments.repeats):
            for name, (kernel, _) in variants.items():
                _, seconds = time_compiled(kernel, (free, centres))  # compiled by the check above
                writer.add(benchmark="heuristic_kernel", kernel=name, num_envs=arguments.num_envs,
                           block=f"{2 * RADIUS + 1}x{2 * RADIUS + 1}", repeat=repeat,
                           us_per_env=seconds / arguments.num_envs * 1e6)
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
