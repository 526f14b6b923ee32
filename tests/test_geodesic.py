"""Tests of jaxcam.geodesic: every kernel against SciPy Dijkstra on the same grid graph, the
bounded window's guarantees, the no-corner-cutting rule, built-map navigability, and the
path-following controller walking a point agent to its goal. The layouts another backend
picks (``geodesic.sweep_layout``) and the bounded kernel's float32 fallback run here too."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
from unittest import mock

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.sparse
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import dijkstra

from jaxcam import geodesic
from jaxcam.config import CoreConfig
from jaxcam.geodesic import SweepLayout

CELL = 0.08
_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


def reference_distance(free: np.ndarray, sources: np.ndarray, cell_size: float = CELL) -> np.ndarray:
    """SciPy Dijkstra on the 8-connected graph of free cells, no corner cutting."""
    height, width = free.shape
    index = np.arange(height * width).reshape(height, width)
    rows, cols, weights = [], [], []
    for row_step, col_step in _STEPS:
        for i in range(height):
            for j in range(width):
                a, b = i + row_step, j + col_step
                if not (0 <= a < height and 0 <= b < width) or not (free[i, j] and free[a, b]):
                    continue
                if row_step and col_step and not (free[a, j] and free[i, b]):
                    continue
                rows.append(index[i, j])
                cols.append(index[a, b])
                weights.append(math.hypot(row_step, col_step) * cell_size)
    graph = scipy.sparse.csr_matrix((weights, (rows, cols)), shape=(height * width, height * width))
    starts = np.flatnonzero(sources & free)
    if starts.size == 0:
        return np.full((height, width), np.inf)
    return dijkstra(graph, indices=starts, min_only=True).reshape(height, width)


def random_grid(seed: int, shape, density: float, source_count: int):
    """Random obstacles, plus a random solid block so that walls and rooms appear too."""
    rng = np.random.default_rng(seed)
    height, width = shape
    free = rng.random((height, width)) >= density
    top, left = rng.integers(0, height), rng.integers(0, width)
    free[top : top + rng.integers(0, height), left : left + rng.integers(0, 3)] = False
    sources = np.zeros((height, width), bool)
    sources.flat[rng.integers(0, height * width, source_count)] = True
    return free, sources


def assert_matches(actual, expected):
    actual = np.asarray(actual)
    np.testing.assert_array_equal(np.isinf(actual), np.isinf(expected))
    finite = np.isfinite(expected)
    np.testing.assert_allclose(actual[finite], expected[finite], rtol=1e-4, atol=1e-6)


# Few distinct shapes: every new shape (or radius) is a new compilation.
SHAPES = ((1, 17), (16, 16), (11, 23))
grid_cases = st.tuples(
    st.integers(0, 2**31 - 1),
    st.sampled_from(SHAPES),
    st.sampled_from([0.0, 0.15, 0.3, 0.45]),
    st.integers(1, 4),
)


# The sweep layouts of the backends (geodesic.sweep_layout), and row blocks that do not
# divide the grid (5) or exceed it (64), each way of sweeping the columns (in place or on a
# transposed copy) and of getting the diagonal costs (precomputed or per line): every layout
# must give the same values.
LAYOUTS = {
    "cpu": geodesic.backend_sweep_layout("cpu"),
    "gpu": geodesic.backend_sweep_layout("gpu"),
    "blocks of 2": SweepLayout(batch_minor=True, rows_per_iteration=2, transposed_columns=True,
                               precomputed_costs=False),
    "blocks of 5": SweepLayout(batch_minor=False, rows_per_iteration=5, transposed_columns=False,
                               precomputed_costs=False),
    "blocks of 64": SweepLayout(batch_minor=True, rows_per_iteration=64, transposed_columns=False,
                                precomputed_costs=True),
    # Nothing left out (the benchmarks' comparison for the skips of geodesic.active_only).
    "every member": dataclasses.replace(geodesic.backend_sweep_layout("cpu"), active_chunks=0),
    # The GPU's layout (batch-major, transposed columns) through geodesic.active_only's chunks (the GPU itself
    # leaves none out), in blocks of 2 lines: XLA's CPU compiler takes 5-8 s per program for the GPU's 8-line
    # blocks (0.5 s for 2, 1 s for 4), and the unsettled kernel's tests compile a dozen; the [gpu] cases test
    # the 8-line values.
    "gpu chunks": dataclasses.replace(geodesic.backend_sweep_layout("gpu"), rows_per_iteration=2, active_chunks=2),
    # The round as two Pallas kernels (in Pallas's interpreter here; Triton on a GPU), nothing left out as on the GPU.
    "pallas": dataclasses.replace(geodesic.backend_sweep_layout("gpu"), sweep_kernel="pallas"),
}
BACKEND_LAYOUTS = ("cpu", "gpu")
# Chunks in both layouts (batch-minor, batch-major); "every member" is the GPU's way (nothing left out).
BACKEND_CHUNKS = ("cpu", "gpu chunks")
# The bounded kernel computes in int16 fixed point up to R = 190 and in float32 beyond.
PRECISIONS = ("int16", "float32")


@contextlib.contextmanager
def chosen(layout: str = "cpu", precision: str = "int16"):
    """Trace as on a backend whose sweep layout is LAYOUTS[layout], with the bounded kernel in
    ``precision`` (float32: as for a radius past the int16 range)."""
    with contextlib.ExitStack() as stack:
        stack.enter_context(geodesic.layout_override(LAYOUTS[layout]))
        if precision == "float32":
            stack.enter_context(mock.patch.object(geodesic, "_int16_step_costs", lambda radius_cells: None))
        yield


def traced_under(function, layout: str = "cpu", precision: str = "int16"):
    """``jax.jit(function)``, traced (and so compiled) under ``chosen(layout, precision)``."""
    jitted = jax.jit(function)

    def call(*arguments):
        with chosen(layout, precision):
            return jitted(*arguments)

    return call


@functools.cache
def jitted_field(layout="cpu"):
    return traced_under(lambda free, sources: geodesic.distance_field(free, sources, CELL), layout)


@functools.cache
def jitted_relax(layout, rounds):
    return traced_under(lambda distance, free: geodesic.relax_cells(distance, free, rounds), layout)


@functools.cache
def jitted_window(precision, radius_cells):
    return traced_under(lambda free, cell: geodesic.bounded_distance_field(free, cell, radius_cells, CELL),
                        precision=precision)


def test_the_layout_follows_the_backend():
    assert geodesic.sweep_layout() == LAYOUTS[BACKEND_LAYOUTS[0 if jax.default_backend() == "cpu" else 1]]


@settings(max_examples=25, deadline=None)
@given(case=grid_cases)
def test_distance_field_equals_dijkstra(case):
    free, sources = random_grid(*case)
    actual = jitted_field()(free, sources)
    assert_matches(actual, reference_distance(free, sources))


def test_distance_field_on_a_maze_needing_many_sweeps():
    # A serpentine corridor: the path turns back 5 times, so sweeps need several rounds.
    free = np.ones((21, 21), bool)
    for wall, row in enumerate(range(3, 21, 4)):
        free[row, :] = False
        free[row, 1 if wall % 2 else -2] = True
    sources = np.zeros_like(free)
    sources[0, 0] = True
    actual = geodesic.distance_field(free, sources, CELL)
    assert_matches(actual, reference_distance(free, sources))
    assert np.asarray(actual)[20, 0] > 60 * CELL


@pytest.mark.parametrize("layout", BACKEND_LAYOUTS)
def test_relax_cells_bounds_from_above_then_converges(layout):
    free, sources = random_grid(11, (16, 16), 0.3, 2)
    truth = reference_distance(free, sources, 1.0)
    relax = jitted_relax(layout, 1)
    current = np.asarray(geodesic.initial_cells(free, sources))
    for _ in range(16 * 16):
        following = np.asarray(relax(current, free))
        finite = np.isfinite(following)
        assert np.all(following[finite] >= truth[finite] * (1 - 1e-6))  # real path lengths only
        assert np.all(following <= current)
        if np.array_equal(following, current):
            break
        current = following
    assert_matches(current * CELL, truth * CELL)


@pytest.mark.parametrize("layout", BACKEND_LAYOUTS)
def test_relax_cells_many_rounds_in_one_call_reach_the_field(layout):
    free = np.ones((21, 21), bool)
    for wall, row in enumerate(range(3, 21, 4)):
        free[row, :] = False
        free[row, 1 if wall % 2 else -2] = True
    sources = np.zeros_like(free)
    sources[0, 0] = sources[20, 20] = True
    relaxed = jitted_relax(layout, 8)(geodesic.initial_cells(free, sources), free)  # 4 suffice
    assert_matches(np.asarray(relaxed) * CELL, reference_distance(free, sources))
    # A converged field, handed back in cells as the planner keeps it, stays bit for bit.
    np.testing.assert_array_equal(np.asarray(jitted_relax(layout, 1)(relaxed, free)), np.asarray(relaxed))


@pytest.mark.parametrize("layout", ["gpu", "blocks of 2", "blocks of 5", "pallas",
                                    pytest.param("blocks of 64", marks=pytest.mark.slow)])
def test_row_blocks_give_the_same_values(layout):
    # Blocks only regroup the row updates; 5 does not divide the 15 rows, 64 exceeds them.
    free, sources = random_grid(7, (16, 13), 0.3, 2)
    start = geodesic.initial_cells(free, sources)
    plain = jitted_relax("cpu", 1)(start, free)
    blocked = jitted_relax(layout, 1)(start, free)
    np.testing.assert_array_equal(np.asarray(blocked), np.asarray(plain))


@functools.cache
def jitted_unsettled(layout, batch_axes):
    """``relax_unsettled_cells`` of one round, vmapped over ``batch_axes`` leading axes (0: one field)."""
    function = lambda distance, free, unsettled: geodesic.relax_unsettled_cells(distance, free, 1, unsettled)  # noqa: E731
    for _ in range(batch_axes):
        function = jax.vmap(function)
    return traced_under(function, layout)


def test_the_backend_layouts_take_both_ways_through_the_unsettled_kernel():
    # The tests below run both backends' layouts, so both ways are checked: chunks on the CPU, every member on
    # the GPU, and chunks in the GPU's batch-major layout.
    assert geodesic.backend_sweep_layout("cpu").active_chunks > 1
    assert geodesic.backend_sweep_layout("gpu").active_chunks == 0
    assert LAYOUTS["gpu chunks"].active_chunks > 1 and not LAYOUTS["gpu chunks"].batch_minor
    assert LAYOUTS["gpu chunks"].transposed_columns


@pytest.mark.parametrize("layout", (*BACKEND_CHUNKS, "every member", "pallas"))
@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), batch=st.sampled_from([1, 5, 9]), share=st.sampled_from([0.0, 0.5, 1.0]))
@example(seed=0, batch=5, share=0.5)
def test_relax_unsettled_cells_relaxes_only_the_unsettled_fields(layout, seed, batch, share):
    # In chunks of a quarter of the batch on the CPU: 5 and 9 leave spare slots in the last chunk, and
    # any number of unsettled fields (none, some, all) may come. The "settled" fields here are starts, not
    # fixed points, so relaxing one (as the GPU's whole-batch round does) must not show.
    rng = np.random.default_rng(seed)
    grids = [random_grid(int(rng.integers(2**31)), (16, 16), 0.3, 2) for _ in range(batch)]
    free = np.stack([grid[0] for grid in grids])
    start = np.stack([np.asarray(geodesic.initial_cells(*grid)) for grid in grids])
    unsettled = rng.random(batch) < share
    if share == 0.5 and batch > 1:
        unsettled[:2] = (True, False)  # some of each
    relaxed = np.stack([np.asarray(jitted_relax(layout, 1)(start[index], free[index])) for index in range(batch)])
    expected = np.where(unsettled[:, None, None], relaxed, np.where(free, start, np.inf))
    values, lowered = jitted_unsettled(layout, 1)(start, free, unsettled)
    np.testing.assert_array_equal(np.asarray(values), expected)
    np.testing.assert_array_equal(np.asarray(lowered), unsettled & np.any(relaxed < start, axis=(1, 2)))
    # Unbatched, and with the batch under a second vmap (the training seeds), the same values.
    one, one_lowered = jitted_unsettled(layout, 0)(start[0], free[0], unsettled[0])
    np.testing.assert_array_equal(np.asarray(one), expected[0])
    assert bool(one_lowered) == bool(lowered[0])
    if batch > 1:
        halves = batch // 2 * 2
        nested, _ = jitted_unsettled(layout, 2)(*(value[:halves].reshape(2, halves // 2, *value.shape[1:])
                                                  for value in (start, free, unsettled)))
        np.testing.assert_array_equal(np.asarray(nested).reshape(expected[:halves].shape), expected[:halves])


@pytest.mark.parametrize("layout", BACKEND_CHUNKS)
def test_a_settled_field_stays_a_fixed_point_when_cells_are_lost(layout):
    # Why the planner may leave a settled build out: a round of it on a free set that lost cells
    # since (new obstacles) changes nothing that the masking alone does not.
    free, sources = random_grid(3, (16, 16), 0.2, 2)
    settled = jitted_relax(layout, 8)(geodesic.initial_cells(free, sources), free)
    fewer = free & (np.random.default_rng(4).random(free.shape) > 0.1)
    relaxed = np.asarray(jitted_relax(layout, 1)(settled, fewer))
    left_out, lowered = jitted_unsettled(layout, 0)(settled, fewer, False)
    np.testing.assert_array_equal(np.asarray(left_out), relaxed)
    assert not bool(lowered)
    # A free set that gained cells is not covered: a round there lowers the new cells.
    assert np.any(np.asarray(jitted_relax(layout, 1)(np.where(fewer, settled, np.inf), free))[free & ~fewer]
                  < np.inf)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), rows=st.integers(1, 20), columns=st.integers(1, 20),
       rounds=st.integers(1, 3))
@example(seed=1, rows=1, columns=9, rounds=1)
@example(seed=2, rows=12, columns=1, rounds=1)
def test_the_pallas_round_gives_the_xla_sweeps_values_bit_for_bit(seed, rows, columns, rounds):
    # Any shape: a width that is not a power of two leaves padded lanes, one line has nothing to sweep. Against
    # the CPU's layout, which compiles fastest (every XLA layout gives the same values: the tests above).
    free, sources = random_grid(seed, (rows, columns), 0.3, 2)
    start = geodesic.initial_cells(free, sources)
    with geodesic.layout_override(LAYOUTS["cpu"]):
        xla = jax.jit(lambda distance, free: geodesic.relax_cells(distance, free, rounds))(start, free)
    with geodesic.layout_override(LAYOUTS["pallas"]):
        pallas = jax.jit(lambda distance, free: geodesic.relax_cells(distance, free, rounds))(start, free)
    np.testing.assert_array_equal(np.asarray(pallas), np.asarray(xla))


def test_the_pallas_round_lowers_for_a_gpu_as_two_triton_kernels():
    # Lowered for CUDA on any machine: Pallas's Triton lowering (block sizes, the barrier, the aliased grid) is
    # checked here; what Triton itself makes of it only a GPU can say.
    free = np.ones((3, 20, 13), bool)
    start = np.full(free.shape, np.inf, np.float32)
    relax = jax.jit(jax.vmap(lambda distance, free: geodesic.relax_cells(distance, free, 1)))
    with mock.patch.object(geodesic, "_compiles_pallas_for_gpu", lambda: True), \
            geodesic.layout_override(LAYOUTS["pallas"]):
        text = relax.trace(start, free).lower(lowering_platforms=("cuda",)).as_text()
    assert text.count("__gpu$xla.gpu.triton") == 2 and "num_warps" in text


def test_a_layout_names_its_kernel_and_the_pallas_kernel_needs_the_batch_first():
    with pytest.raises(ValueError, match="sweep_kernel"):
        dataclasses.replace(geodesic.backend_sweep_layout("gpu"), sweep_kernel="cuda")
    with pytest.raises(ValueError, match="batch"):
        dataclasses.replace(geodesic.backend_sweep_layout("cpu"), sweep_kernel="pallas")


def test_relax_cells_rejects_bad_rounds():
    free, sources = random_grid(7, (6, 5), 0.3, 1)
    for rounds in (-1, 1.0, True):
        with pytest.raises(ValueError, match="rounds"):
            geodesic.relax_cells(geodesic.initial_cells(free, sources), free, rounds)


def test_distance_field_ignores_sources_on_obstacles_and_marks_unreachable():
    free = np.array([[1, 1, 0, 1], [1, 1, 0, 1]], bool)
    sources = np.array([[1, 0, 1, 0], [0, 0, 0, 0]], bool)
    distance = np.asarray(geodesic.distance_field(free, sources, CELL))
    assert distance[0, 0] == 0.0
    assert np.isinf(distance[:, 2]).all()  # obstacle column, its source ignored
    assert np.isinf(distance[:, 3]).all()  # cut off by the wall
    assert distance[1, 1] == pytest.approx(math.sqrt(2) * CELL)


def test_no_corner_cutting():
    free = np.array([[1, 0], [0, 1]], bool)
    sources = np.array([[1, 0], [0, 0]], bool)
    distance = np.asarray(geodesic.distance_field(free, sources, CELL))
    assert np.isinf(distance[1, 1])  # only a diagonal connects them, and it cuts two corners
    free = np.array([[1, 1], [0, 1]], bool)
    distance = np.asarray(geodesic.distance_field(free, sources, CELL))
    assert distance[1, 1] == pytest.approx(2 * CELL)  # around the corner, not sqrt(2)
    # The relaxation (which the planner runs) obeys the rule too, in every layout.
    for layout in BACKEND_LAYOUTS:
        relaxed = np.asarray(jitted_relax(layout, 2)(geodesic.initial_cells(free, sources), free))
        assert relaxed[1, 1] == pytest.approx(2.0)


def test_distance_field_rejects_bad_input():
    with pytest.raises(ValueError, match="sources"):
        geodesic.distance_field(np.ones((3, 3), bool), np.ones((3, 4), bool), CELL)
    with pytest.raises(ValueError, match="2-D"):
        geodesic.distance_field(np.ones((2, 3, 3), bool), np.ones((2, 3, 3), bool), CELL)


@pytest.mark.parametrize("cell_size", [math.nan, -1.0, 0.0, math.inf])
def test_distance_field_refuses_a_bad_concrete_cell_size(cell_size):
    free, sources = np.ones((3, 3), bool), np.eye(3, dtype=bool)
    with pytest.raises(ValueError, match="cell_size must be a finite number of metres > 0"):
        geodesic.distance_field(free, sources, cell_size)
    with pytest.raises(ValueError, match="cell_size"):
        geodesic.distance_field(free, sources, np.float32(cell_size))


def test_a_bad_traced_cell_size_gives_nan_everywhere():
    free = np.ones((4, 4), bool)
    free[0, 0] = False  # an obstacle reads +inf with a good cell size, NaN with a bad one
    sources = np.zeros((4, 4), bool)
    sources[2, 2] = True
    field = jax.jit(lambda cell_size: geodesic.distance_field(free, sources, cell_size))
    np.testing.assert_allclose(np.asarray(field(0.5)), reference_distance(free, sources, 0.5), rtol=1e-6)
    for cell_size in (math.nan, -1.0, 0.0, math.inf):
        assert np.isnan(np.asarray(field(cell_size))).all(), cell_size
    batched = jax.vmap(lambda cell_size: geodesic.distance_field(free, sources, cell_size))(jnp.array([0.5, -1.0]))
    np.testing.assert_allclose(np.asarray(batched[0]), reference_distance(free, sources, 0.5), rtol=1e-6)
    assert np.isnan(np.asarray(batched[1])).all()


def expected_window(free, source_cell, radius_cells, cell_size=CELL):
    """The contract, from Dijkstra: exact up to R cells, +inf beyond; window centred."""
    height, width = free.shape
    sources = np.zeros_like(free)
    if 0 <= source_cell[0] < height and 0 <= source_cell[1] < width:
        sources[source_cell[0], source_cell[1]] = True
    truth = reference_distance(free, sources, cell_size)
    margin = radius_cells + 2
    padded = np.pad(truth, margin, constant_values=np.inf)
    top, left = source_cell[0] - radius_cells + margin, source_cell[1] - radius_cells + margin
    window = padded[top : top + 2 * radius_cells + 1, left : left + 2 * radius_cells + 1]
    kept = np.where(window <= radius_cells * cell_size * (1 + 1e-6), window, np.inf)
    return kept, truth


@pytest.mark.parametrize("precision", PRECISIONS)
@settings(max_examples=25, deadline=None)
@given(case=grid_cases, radius_cells=st.sampled_from([2, 9]), source_seed=st.integers(0, 2**31 - 1))
def test_bounded_window_equals_dijkstra_up_to_radius(precision, case, radius_cells, source_seed):
    free, _ = random_grid(*case)
    height, width = free.shape
    rng = np.random.default_rng(source_seed)
    # Sources near and past the edges too: the window must treat off-grid cells as walls.
    source_cell = np.array([rng.integers(-2, height + 2), rng.integers(-2, width + 2)], np.int32)
    window, origin = jitted_window(precision, radius_cells)(free, source_cell)
    expected, truth = expected_window(free, source_cell, radius_cells)
    np.testing.assert_array_equal(np.asarray(origin), source_cell - radius_cells)
    assert_matches(window, expected)
    # Never below the truth, wherever it is finite.
    cells = np.stack(np.meshgrid(np.arange(height), np.arange(width), indexing="ij"), -1)
    looked_up = np.asarray(geodesic.lookup_window(window, origin, cells))
    assert np.all(looked_up >= truth * (1 - 1e-5) - 1e-6)


def test_bounded_window_is_exact_at_the_radius_in_open_space():
    # In an open room a straight line of R steps costs exactly R cells: kept, and exact.
    radius_cells = 12
    free = np.ones((40, 40), bool)
    for precision in PRECISIONS:
        window, origin = jitted_window(precision, radius_cells)(free, np.array([20, 20]))
        window = np.asarray(window)
        assert window[radius_cells, 0] == pytest.approx(radius_cells * CELL, rel=1e-5)
        assert window[0, 0] == np.inf  # 12 diagonal steps cost 17 cells > R
        expected, _ = expected_window(free, (20, 20), radius_cells)
        assert_matches(window, expected)


def test_bounded_window_larger_radius_uses_the_coarser_int16_pair():
    # R = 80 is past 577/408 (80 * 408 overflows the int16 range) and takes 239/169.
    assert geodesic._int16_step_costs(78) == (408, 577)
    assert geodesic._int16_step_costs(80) == (169, 239)
    assert geodesic._int16_step_costs(191) is None  # float32 from here on
    free = np.ones((5, 120), bool)
    free[2, 1:-1] = False
    window, _ = geodesic.bounded_distance_field(free, np.array([0, 3]), 80, CELL)
    expected, _ = expected_window(free, (0, 3), 80)
    assert_matches(window, expected)
    assert np.isfinite(np.asarray(window)).sum() > 150  # along both rows and round the end


def test_bounded_rejects_bad_radius():
    with pytest.raises(ValueError, match="radius_cells"):
        geodesic.bounded_distance_field(np.ones((5, 5), bool), np.array([2, 2]), 0, CELL)
    with pytest.raises(ValueError, match="radius_cells"):
        geodesic.bounded_distance_field(np.ones((5, 5), bool), np.array([2, 2]), 2.5, CELL)


def test_lookup_window_outside_is_inf():
    window = jnp.arange(9.0).reshape(3, 3)
    cells = jnp.array([[10, 20], [11, 21], [9, 20], [13, 20], [10, 23]])
    values = np.asarray(geodesic.lookup_window(window, jnp.array([10, 20]), cells))
    np.testing.assert_array_equal(values, [0.0, 4.0, np.inf, np.inf, np.inf])


def brute_force_inflation(occupancy, agent_radius, cell_size):
    """A cell centre is blocked when any obstacle square (off-grid included) is within r (the
    rule of jaxcam.grid and jaxcam.kinematics: distance <= r)."""
    height, width = occupancy.shape
    reach = int(math.ceil(agent_radius / cell_size)) + 1
    blocked = occupancy.copy()
    for i in range(height):
        for j in range(width):
            for a in range(i - reach, i + reach + 1):
                for b in range(j - reach, j + reach + 1):
                    obstacle = not (0 <= a < height and 0 <= b < width) or occupancy[a, b]
                    gap = math.hypot(max(abs(a - i) - 0.5, 0.0), max(abs(b - j) - 0.5, 0.0)) * cell_size
                    if obstacle and gap <= agent_radius * (1 + 1e-9):
                        blocked[i, j] = True
    return blocked


@pytest.mark.parametrize("agent_radius", [0.0, 0.04, 0.10, 0.19, 0.3])
def test_built_map_free_inflates_occupied_only(agent_radius):
    rng = np.random.default_rng(7)
    global_map = rng.choice(np.array([0, 1, 2], np.uint8), size=(12, 13), p=[0.4, 0.5, 0.1])
    free = np.asarray(geodesic.built_map_free(global_map, agent_radius, CELL))
    np.testing.assert_array_equal(free, ~brute_force_inflation(global_map == 2, agent_radius, CELL))
    # Unexplored counts as navigable: an all-unexplored map is free away from the border.
    assert np.asarray(geodesic.built_map_free(np.zeros((6, 6), np.uint8), 0.1, CELL))[1:-1, 1:-1].all()


@functools.cache
def jitted_from_map_pair(radius_cells, agent_radius):
    def both(global_map, source_cell):
        free = geodesic.built_map_free(global_map, agent_radius, CELL)
        expected = geodesic.bounded_distance_field(free, source_cell, radius_cells, CELL)
        actual = geodesic.bounded_distance_from_map(global_map, source_cell, radius_cells, agent_radius, CELL)
        return expected, actual

    return jax.jit(both)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    radius_cells=st.sampled_from([1, 8]),
    agent_radius=st.sampled_from([0.0, 0.1, 0.3]),
)
def test_bounded_distance_from_map_equals_full_pipeline(seed, radius_cells, agent_radius):
    rng = np.random.default_rng(seed)
    global_map = rng.choice(np.array([0, 1, 2], np.uint8), size=(15, 17), p=[0.3, 0.6, 0.1])
    source_cell = np.array([rng.integers(-1, 16), rng.integers(-1, 18)], np.int32)
    expected, actual = jitted_from_map_pair(radius_cells, agent_radius)(global_map, source_cell)
    np.testing.assert_array_equal(np.asarray(actual[1]), np.asarray(expected[1]))
    np.testing.assert_array_equal(np.asarray(actual[0]), np.asarray(expected[0]))


def test_bounded_distance_from_map_source_free():
    # An agent diagonal to an obstacle corner: its cell centre is inflated, its position valid.
    global_map = np.ones((12, 12), np.uint8)
    global_map[4, 4] = 2
    source = np.array([5, 5])
    blocked, _ = geodesic.bounded_distance_from_map(global_map, source, 4, 0.1, CELL)
    assert np.isinf(np.asarray(blocked)).all()
    window, origin = geodesic.bounded_distance_from_map(global_map, source, 4, 0.1, CELL, source_free=True)
    free = np.array(geodesic.built_map_free(global_map, 0.1, CELL))
    free[5, 5] = True
    expected, _ = expected_window(free, (5, 5), 4)
    assert_matches(window, expected)
    assert np.isfinite(np.asarray(window)).sum() > 20


# ----------------------------------------------------------------------------- path following

ROOMS = """
##########################
#..........#.............#
#..........#.............#
#..........#.............#
#......................###
#..........#.............#
#..........#######..######
#..........#.............#
#..........#.............#
###.########.............#
#........................#
#........................#
##########################
"""

CORRIDOR = """
####################
#..................#
#..................#
################...#
#..................#
#..................#
#...################
#..................#
#..................#
####################
"""


def ascii_free(text: str, scale: int) -> np.ndarray:
    """'#' wall, '.' free; each character becomes scale x scale cells."""
    rows = [line for line in text.strip("\n").splitlines()]
    grid = np.array([[char == "#" for char in line] for line in rows])
    return np.kron(grid, np.ones((scale, scale), bool))


def walk(occupancy, start_xy, start_heading, goal_cell, config, max_steps=400):
    """Simulate a point agent on the inflated grid: FORWARD 0.25 m unless the swept segment
    enters a blocked cell (then it stays and the collision is counted), turns of 30 degrees.
    Returns (steps, collisions) on arrival within one FORWARD of the goal."""
    world = config.world
    free = np.asarray(
        geodesic.built_map_free(np.where(occupancy, 2, 1).astype(np.uint8), world.agent_radius, world.cell_size)
    )
    sources = np.zeros_like(free)
    sources[goal_cell] = True
    distance = geodesic.distance_field(free, sources, world.cell_size)
    field = np.asarray(distance)
    act = jax.jit(lambda position, heading: geodesic.navigation_action(distance, position, heading, config))
    position, heading = np.array(start_xy, np.float32), int(start_heading)
    collisions = 0
    for step in range(max_steps):
        cell = (int(position[1] // world.cell_size), int(position[0] // world.cell_size))
        # Steps of 0.25 m cannot land on one 0.08 m cell: arriving means within one step.
        if field[cell] <= world.forward_step:
            return step, collisions
        action = int(act(jnp.asarray(position), jnp.int32(heading)))
        if action == geodesic.FORWARD:
            angle = math.radians(heading * world.heading_step_degrees)
            moved = position + world.forward_step * np.array([math.cos(angle), math.sin(angle)], np.float32)
            samples = np.linspace(position, moved, 26)
            cells = np.floor(samples[:, ::-1] / world.cell_size).astype(int)
            if free[cells[:, 0], cells[:, 1]].all():
                position = moved
            else:
                collisions += 1
        elif action == geodesic.TURN_LEFT:
            heading = (heading + 1) % world.heading_count
        else:
            heading = (heading - 1) % world.heading_count
    raise AssertionError(f"did not reach {goal_cell} in {max_steps} steps from {start_xy}")


@pytest.mark.parametrize(
    "text, scale, start_xy, heading, goal_cell",
    [
        (ROOMS, 3, (0.4, 0.4), 0, (30, 70)),  # across both doors into the far room
        (ROOMS, 3, (5.5, 2.6), 6, (4, 4)),  # back, facing away
        (CORRIDOR, 3, (0.4, 0.4), 3, (22, 5)),  # along the serpentine, back and forth
        (CORRIDOR, 3, (4.4, 0.4), 5, (22, 5)),
    ],
)
def test_controller_walks_to_the_goal(text, scale, start_xy, heading, goal_cell):
    occupancy = ascii_free(text, scale)
    steps, collisions = walk(occupancy, start_xy, heading, goal_cell, CoreConfig())
    assert collisions <= 2
    assert steps < 400


def test_controller_actions():
    config = CoreConfig()
    free = np.ones((20, 20), bool)
    sources = np.zeros_like(free)
    sources[10, 18] = True  # goal due east (+x) of (10, 10)
    distance = geodesic.distance_field(free, sources, CELL)
    position = jnp.array([10.5 * CELL, 10.5 * CELL])
    controller = jax.jit(lambda field, where, heading: geodesic.navigation_action(field, where, heading, config))
    action = lambda heading, where=position, field=distance: int(  # noqa: E731
        controller(field, where, jnp.int32(heading))
    )
    assert action(0) == geodesic.FORWARD
    assert action(1) == geodesic.TURN_RIGHT  # heading 30 deg, path at 0: turn right (negative)
    assert action(11) == geodesic.TURN_LEFT
    assert action(3) == geodesic.TURN_RIGHT
    # On the goal: turn in place. Cut off (+inf everywhere around): the same fallback.
    assert action(0, jnp.array([18.5 * CELL, 10.5 * CELL])) == geodesic.TURN_LEFT
    walled = jnp.full((20, 20), jnp.inf)
    assert action(0, position, walled) == geodesic.TURN_LEFT


def test_descent_target_and_off_field_escape():
    free = np.ones((9, 9), bool)
    free[4, 2:7] = False
    sources = np.zeros_like(free)
    sources[8, 4] = True
    distance = geodesic.distance_field(free, sources, CELL)
    # From above the wall the descent goes around it, never through it.
    target = np.asarray(geodesic.descent_target(distance, jnp.array([2, 4]), 20, CELL))
    np.testing.assert_allclose(target, [4.5 * CELL, 8.5 * CELL], rtol=1e-6)
    # Standing on a blocked cell (+inf), the first step leaves for the lowest open neighbour.
    target = np.asarray(geodesic.descent_target(distance, jnp.array([4, 4]), 1, CELL))
    assert target[1] == pytest.approx(5.5 * CELL)


# ----------------------------------------------------------------------------- jit and vmap


def assert_traces_once(function, first_arguments, second_arguments):
    """Jit ``function`` and call it on two argument sets of equal shapes: one trace only."""
    chex.clear_trace_counter()
    jitted = jax.jit(chex.assert_max_traces(function, n=1))
    jax.block_until_ready(jitted(*first_arguments))
    jax.block_until_ready(jitted(*second_arguments))


def test_each_entry_point_traces_once():
    free, sources = random_grid(3, (16, 16), 0.2, 2)
    other_free, other_sources = random_grid(4, (16, 16), 0.3, 1)
    config = CoreConfig()
    assert_traces_once(lambda f, s: geodesic.distance_field(f, s, CELL), (free, sources),
                       (other_free, other_sources))
    assert_traces_once(lambda f, c: geodesic.bounded_distance_field(f, c, 5, CELL), (free, jnp.array([3, 4])),
                       (other_free, jnp.array([5, 6])))
    maps = (jnp.zeros((16, 16), jnp.uint8), jnp.ones((16, 16), jnp.uint8))
    assert_traces_once(
        lambda m, c: geodesic.bounded_distance_from_map(m, c, 5, 0.1, CELL),
        (maps[0], jnp.array([3, 4])),
        (maps[1], jnp.array([5, 4])),
    )
    assert_traces_once(lambda m: geodesic.built_map_free(m, 0.1, CELL), (maps[0],), (maps[1],))
    assert_traces_once(
        lambda d, f: geodesic.relax_cells(d, f, 2),
        (geodesic.initial_cells(free, sources), free),
        (geodesic.initial_cells(other_free, other_sources), other_free),
    )
    distance = geodesic.distance_field(free, sources, CELL)
    assert_traces_once(
        lambda d, p, h: geodesic.navigation_action(d, p, h, config),
        (distance, jnp.array([0.3, 0.4]), jnp.int32(0)),
        (distance * 2, jnp.array([0.5, 0.4]), jnp.int32(3)),
    )
    assert_traces_once(
        lambda d, c: geodesic.descent_target(d, c, 4, CELL),
        (distance, jnp.array([1, 2])),
        (distance * 2, jnp.array([3, 2])),
    )
    assert_traces_once(
        geodesic.lookup_window,
        (jnp.zeros((3, 3)), jnp.array([0, 0]), jnp.zeros((4, 2), jnp.int32)),
        (jnp.ones((3, 3)), jnp.array([1, 0]), jnp.ones((4, 2), jnp.int32)),
    )


@pytest.mark.slow
def test_vmap_equals_loop():
    batch = [random_grid(seed, (14, 15), 0.25, 2) for seed in range(5)]
    free = np.stack([case[0] for case in batch])
    sources = np.stack([case[1] for case in batch])
    cells = np.array([[1, 2], [7, 7], [0, 14], [13, 0], [20, 3]], np.int32)
    global_maps = np.where(free, 1, 2).astype(np.uint8)
    positions = np.array([[0.1, 0.2], [0.5, 0.6], [0.9, 0.3], [0.2, 1.0], [1.1, 0.9]], np.float32)
    headings = np.array([0, 3, 6, 9, 11], np.int32)
    config = CoreConfig()

    def compare(function, *arguments, layout="cpu", precision="int16"):
        batched = traced_under(jax.vmap(function), layout, precision)(*arguments)
        single = traced_under(function, layout, precision)
        looped = [single(*(argument[index] for argument in arguments)) for index in range(len(arguments[0]))]
        stacked = jax.tree.map(lambda *leaves: np.stack(leaves), *looped)
        chex.assert_trees_all_close(batched, stacked)

    # The CPU's layout replaces vmap's batching by a batch-minor kernel, the GPU's keeps it:
    # check both.
    for layout in BACKEND_LAYOUTS:
        compare(lambda f, s: geodesic.distance_field(f, s, CELL), free, sources, layout=layout)
    for precision in PRECISIONS:
        compare(lambda f, c: geodesic.bounded_distance_field(f, c, 4, CELL), free, cells, precision=precision)
    compare(lambda m, c: geodesic.bounded_distance_from_map(m, c, 4, 0.1, CELL), global_maps, cells)
    # One argument batched, the other shared: the batch-minor rule broadcasts the shared one.
    shared = jax.jit(jax.vmap(lambda s: geodesic.distance_field(free[0], s, CELL)))(sources)
    single = jax.jit(lambda s: geodesic.distance_field(free[0], s, CELL))
    for index in range(len(sources)):
        np.testing.assert_array_equal(shared[index], single(sources[index]))
    compare(lambda m: geodesic.built_map_free(m, 0.1, CELL), global_maps)
    starts = jax.vmap(geodesic.initial_cells)(free, sources)
    for layout in BACKEND_LAYOUTS:
        compare(lambda d, f: geodesic.relax_cells(d, f, 2), starts, free, layout=layout)
    distances = jax.vmap(lambda f, s: geodesic.distance_field(f, s, CELL))(free, sources)
    compare(lambda d, p, h: geodesic.navigation_action(d, p, h, config), distances, positions, headings)
    compare(lambda d, c: geodesic.descent_target(d, c, 3, CELL), distances, cells)
    windows, origins = jax.vmap(lambda f, c: geodesic.bounded_distance_field(f, c, 4, CELL))(free, cells)
    compare(geodesic.lookup_window, windows, origins, np.broadcast_to(cells[None], (5, 5, 2)))
