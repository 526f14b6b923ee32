"""The memory-traffic reading of compiled programs (benchmarks.traffic), on programs whose traffic is known."""

import jax
import jax.numpy as jnp
from jax import lax

from benchmarks.traffic import compiled_traffic


def test_a_loop_costs_its_trip_count_times_its_body():
    """XLA's cost analysis counts a loop's body once; the traffic reading multiplies it."""
    grid = jnp.zeros((500, 500), jnp.float32)
    once = compiled_traffic(jax.jit(lambda x: x * 2 + 1, donate_argnums=0), (grid,)).total
    ten = compiled_traffic(jax.jit(lambda x: lax.fori_loop(0, 10, lambda _, v: v * 2 + 1, x), donate_argnums=0),
                           (grid,)).total
    assert once == 2 * grid.size * 4  # read and written once
    assert abs(ten - 10 * once) <= 0.01 * ten


def test_an_in_place_window_write_moves_its_window_not_its_grid():
    """Under vmap a dynamic_update_slice becomes a scatter that XLA's analysis charges whole."""
    maps = jnp.zeros((8, 400, 400), jnp.uint8)
    boxes = jnp.ones((8, 64, 64), jnp.uint8)
    corners = jnp.arange(8, dtype=jnp.int32)
    write = jax.vmap(lambda grid, box, corner: lax.dynamic_update_slice(grid, box, (corner, corner)))
    moved = compiled_traffic(jax.jit(write, donate_argnums=0), (maps, boxes, corners)).total
    assert moved < 4 * boxes.size  # the boxes and the windows they replace, not the 1.28 MB of maps


def test_a_stencil_reads_its_input_once():
    """Nine shifted slices of one padded array read it once, not nine times (here XLA makes the pad a
    kernel of its own: pad read + written, stencil read + written, about 5 passes of the grid)."""
    grid = jnp.zeros((300, 300), jnp.float32)

    def stencil(x):
        padded = jnp.pad(x, 1)
        return sum(padded[1 + a: 301 + a, 1 + b: 301 + b] for a in (-1, 0, 1) for b in (-1, 0, 1))

    moved = compiled_traffic(jax.jit(stencil), (grid,)).total
    assert moved < 6 * grid.size * 4


def test_an_operation_is_named_by_its_jaxcam_line_and_counted_to_the_outermost_part_of_the_step():
    from benchmarks.profile import step_part
    from benchmarks.traffic import hlo_stacks, innermost_source
    from jaxcam import geodesic

    # The stack of a compiled kernel of jaxcam names its jaxcam source line.
    free = jnp.ones((6, 6), bool)
    hlo = jax.jit(lambda free: geodesic.relax_window(jnp.where(free, 0.0, jnp.inf), free, 2)).lower(free)
    stacks = hlo_stacks(hlo.compile().as_text())
    assert any(innermost_source(chain).startswith("geodesic.py:") for _, chain in stacks.values())
    # The planner's follower calls kinematics and geodesic: the outermost part on the stack names it.
    follower = [("/x/jaxcam/kinematics.py", "kinematics.py:222 is_clear_segment"),
                ("/x/jaxcam/geodesic.py", "geodesic.py:863 navigation_action"),
                ("/x/jaxcam/agents/incremental.py", "incremental.py:417 plan"),
                ("/x/jaxcam/env.py", "env.py:89 step")]
    assert step_part(follower) == "planner"
    assert step_part(follower[:1]) == "move (kinematics)"
    assert step_part([("/x/jaxcam/sensors.py", "sensors.py:148 _first_hits"),
                      ("/x/jaxcam/sensors.py", "sensors.py:272 depth_scan")]) == "depth scan"
    assert step_part([("/x/jaxcam/env.py", "env.py:272 MultiON.transition")]) == "env.py:272 MultiON.transition"
    assert step_part([]) == "unknown"


def test_a_gather_of_a_gathered_grid_reads_the_cells_it_picks():
    """A scene picked from a bank and then a few of its cells read, in one kernel: the fused code reads those
    cells, not the scene (the move's collision test under vmap: 49 cells of a 300 x 300 scene). Counted as
    the scene, this reads 360 kB."""
    bank = jnp.zeros((6, 300, 300), bool)
    scene_of_episode = jnp.array([1, 2, 3, 4, 5, 0], jnp.int32)
    episodes, corners = jnp.arange(4, dtype=jnp.int32), jnp.arange(4, dtype=jnp.int32) * 10

    def blocked(bank, episode, corner):
        occupancy = bank[scene_of_episode[episode]]
        rows = jnp.clip(corner + jnp.arange(7)[:, None] + jnp.zeros((1, 7), jnp.int32), 0, 299)
        cols = jnp.clip(corner + jnp.arange(7)[None, :] + jnp.zeros((7, 1), jnp.int32), 0, 299)
        return jnp.any(occupancy[rows, cols])

    moved = compiled_traffic(jax.jit(jax.vmap(blocked, in_axes=(None, 0, 0))), (bank, episodes, corners)).total
    assert moved < 4 * 1024  # the 4 x 49 cells and their indices


def test_a_profile_counts_kernels_run_from_a_gpu_command_buffer_and_leaves_loops_out(tmp_path):
    """A GPU trace names the kernels run from a command buffer by the buffer (``command_buffer_N``): they are
    the step's kernels and count; a loop's own span holds its body's kernels and does not."""
    import gzip
    import json

    from benchmarks.profile import operation_times

    events = [{"ph": "X", "dur": 5.0, "args": {"hlo_op": "command_buffer_12"}},
              {"ph": "X", "dur": 7.0, "args": {"hlo_op": "while.3"}},
              {"ph": "X", "dur": 2.0, "args": {"hlo_op": "loop_add_fusion.1"}},
              {"ph": "X", "dur": 1.0, "args": {"hlo_op": "loop_add_fusion.1"}},
              {"ph": "i", "dur": 9.0, "args": {"hlo_op": "command_buffer_12"}}]
    path = tmp_path / "plugins" / "profile" / "run" / "host.trace.json.gz"
    path.parent.mkdir(parents=True)
    with gzip.open(path, "wt") as handle:
        json.dump({"traceEvents": events}, handle)
    assert operation_times(tmp_path) == {"command_buffer_12": 5.0, "loop_add_fusion.1": 3.0}


def test_the_skips_chunk_loops_count_at_the_chunks_they_ran():
    """``geodesic.recording_chunks`` reports how many chunks a skip ran; ``chunk_loop_trips`` hands them to the
    loop of unknown trip count they belong to, so the traffic counts that loop as often as it ran."""
    import collections
    import dataclasses

    import numpy as np

    from benchmarks.traffic import chunk_loop_trips, traffic
    from jaxcam import geodesic

    free = np.ones((8, 12, 12), bool)
    free[:, 5, 2:] = False
    sources = np.zeros_like(free)
    sources[:, 0, 0] = True
    start = jax.vmap(geodesic.initial_cells)(free, sources)
    unsettled = np.array([True, False, True, False, False, True, False, False])  # 3 of 8: 2 chunks of 2 run

    def relax(distance, free, unsettled):
        return geodesic.relax_unsettled_cells(distance, free, 1, unsettled)

    records = collections.defaultdict(list)
    relax_batch = jax.jit(jax.vmap(relax))
    with geodesic.layout_override(dataclasses.replace(geodesic.backend_sweep_layout("cpu"), active_chunks=4)):
        with geodesic.recording_chunks(lambda site, carry, chunks: records[(site, carry)].append(int(chunks))):
            jax.block_until_ready(relax_batch(start, free, unsettled))
        text = jax.jit(jax.vmap(relax)).lower(start, free, unsettled).compile().as_text()
    assert list(records.values()) == [[2]]
    trips, unmatched = chunk_loop_trips(text, records)
    assert unmatched == 0 and list(trips.values()) == [2.0]
    assert traffic(text, trips).total > traffic(text).total
