"""jaxcam.grid: obstacle inflation against brute force, largest component against a BFS
reference and SciPy, the no-corner-cutting rule, trace counts and vmap."""

from collections import deque

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import sparse
from scipy.sparse import csgraph

from jaxcam import grid

SHAPE = (12, 13)  # one shape for every random grid, so the jitted kernels compile once
grids = hnp.arrays(bool, SHAPE)


def brute_force_inflation(occupancy, agent_radius, cell_size):
    """Invalid where the distance from the cell centre to some obstacle square (cells outside
    the grid included) is <= agent_radius; every pair measured, no stencil."""
    height, width = occupancy.shape
    reach = int(agent_radius / cell_size) + 2
    padded = np.pad(occupancy, reach, constant_values=True)
    rows, cols = np.nonzero(padded)
    low_y, low_x = (rows - reach) * cell_size, (cols - reach) * cell_size
    invalid = np.zeros_like(occupancy)
    for i in range(height):
        for j in range(width):
            x, y = (j + 0.5) * cell_size, (i + 0.5) * cell_size
            gap_x = np.maximum(np.maximum(low_x - x, x - (low_x + cell_size)), 0.0)
            gap_y = np.maximum(np.maximum(low_y - y, y - (low_y + cell_size)), 0.0)
            invalid[i, j] = np.any(np.hypot(gap_x, gap_y) <= agent_radius)
    return invalid


def reference_largest_component(free):
    """BFS with the geodesic kernel's neighbour rule written out; ties -> earliest first cell."""
    height, width = free.shape
    seen = np.zeros_like(free)
    best = np.zeros_like(free)
    best_size = 0
    for start in zip(*np.nonzero(free), strict=True):  # row-major order
        if seen[start]:
            continue
        component = np.zeros_like(free)
        queue = deque([start])
        seen[start] = True
        while queue:
            i, j = queue.popleft()
            component[i, j] = True
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if (di, dj) == (0, 0) or not (0 <= a < height and 0 <= b < width) or not free[a, b]:
                        continue
                    if di and dj and not (free[i + di, j] and free[i, j + dj]):
                        continue  # a diagonal step needs both orthogonal neighbours free
                    if not seen[a, b]:
                        seen[a, b] = True
                        queue.append((a, b))
        if component.sum() > best_size:
            best, best_size = component, component.sum()
    return best


def scipy_components_count(free):
    """Number of components with csgraph on the explicit 8-neighbour rule graph."""
    height, width = free.shape
    index = np.arange(height * width).reshape(height, width)
    edges = []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        for i in range(height):
            for j in range(width):
                a, b = i + di, j + dj
                if not (0 <= a < height and 0 <= b < width) or not (free[i, j] and free[a, b]):
                    continue
                if di and dj and not (free[i + di, j] and free[i, j + dj]):
                    continue
                edges.append((index[i, j], index[a, b]))
    rows = [edge[0] for edge in edges]
    cols = [edge[1] for edge in edges]
    graph = sparse.coo_matrix((np.ones(len(edges)), (rows, cols)), shape=(height * width,) * 2)
    _, labels = csgraph.connected_components(graph, directed=False)
    return len(np.unique(labels[free.reshape(-1)]))


_largest_jit = jax.jit(grid.largest_component)


def test_default_stencil_is_three_by_three():
    offsets = grid.inflation_offsets(0.10, 0.08)
    assert sorted(offsets) == [(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)]
    assert grid.inflation_offsets(0.0, 0.08) == ((0, 0),)
    # 0.13 m on 0.08 m cells: (2, 0) has gap 0.12 m, (2, 1) 0.126 m, (2, 2) 0.17 m, (3, 0) 0.20 m.
    offsets = set(grid.inflation_offsets(0.13, 0.08))
    assert {(2, 0), (0, -2), (2, 1), (-1, 2)} <= offsets
    assert (2, 2) not in offsets and (3, 0) not in offsets and len(offsets) == 21


def test_inflation_treats_outside_as_obstacle():
    free = np.zeros((5, 6), bool)
    invalid = np.asarray(grid.inflate_obstacles(free, 0.10, 0.08))
    expected = np.ones((5, 6), bool)
    expected[1:-1, 1:-1] = False
    np.testing.assert_array_equal(invalid, expected)


@settings(max_examples=40, deadline=None)
@given(
    occupancy=grids,
    agent_radius=st.floats(0.0, 0.35),
    cell_size=st.sampled_from([0.05, 0.08, 0.1]),
)
def test_inflation_matches_brute_force(occupancy, agent_radius, cell_size):
    expected = brute_force_inflation(occupancy, agent_radius, cell_size)
    np.testing.assert_array_equal(
        np.asarray(grid.inflate_obstacles(occupancy, agent_radius, cell_size)), expected
    )
    np.testing.assert_array_equal(grid.inflate_obstacles_numpy(occupancy, agent_radius, cell_size), expected)


@settings(max_examples=50, deadline=None)
@given(free=grids)
def test_largest_component_matches_references(free):
    expected = reference_largest_component(free)
    np.testing.assert_array_equal(np.asarray(_largest_jit(free)), expected)
    np.testing.assert_array_equal(grid.largest_component_numpy(free), expected)
    labels, _ = jax.jit(grid.component_labels)(free)
    assert len(np.unique(np.asarray(labels)[free])) == scipy_components_count(free)


def test_diagonal_only_contact_does_not_connect():
    free = np.zeros((6, 6), bool)
    free[0:2, 0:2] = True  # 4 cells
    free[2:5, 2:5] = True  # 9 cells, touching the first block only at a corner
    largest = np.asarray(_largest_jit(free))
    np.testing.assert_array_equal(largest, free & (np.arange(6)[:, None] >= 2))
    # Opening one orthogonal neighbour joins them (through that neighbour).
    free[1, 2] = True
    assert np.asarray(_largest_jit(free)).sum() == 14
    assert grid.largest_component_numpy(free).sum() == 14


def test_ties_go_to_the_first_component_in_row_major_order():
    free = np.zeros((5, 5), bool)
    free[3:5, 0:2] = True  # first cell (3, 0)
    free[0:2, 3:5] = True  # first cell (0, 3): earlier in row-major order
    expected = np.zeros_like(free)
    expected[0:2, 3:5] = True
    np.testing.assert_array_equal(np.asarray(_largest_jit(free)), expected)
    np.testing.assert_array_equal(grid.largest_component_numpy(free), expected)


def test_nothing_free_gives_nothing():
    assert not np.asarray(_largest_jit(np.zeros(SHAPE, bool))).any()
    assert not grid.largest_component_numpy(np.zeros(SHAPE, bool)).any()


def test_pointer_jumping_needs_few_iterations_on_a_snake():
    size = 41
    free = np.zeros((size, size), bool)
    free[::2, :] = True
    for turn, row in enumerate(range(1, size, 2)):
        free[row, size - 1 if turn % 2 == 0 else 0] = True
    labels, iterations = jax.jit(grid.component_labels)(free)
    assert len(np.unique(np.asarray(labels)[free])) == 1
    # Plain propagation needs one iteration per cell of the path (881 here).
    assert int(iterations) < free.sum() // 10


def test_kernels_trace_once_and_vmap_equals_loop():
    rng = np.random.default_rng(0)
    batch = rng.random((4, *SHAPE)) < 0.35
    inflate = jax.jit(
        chex.assert_max_traces(lambda occupancy: grid.inflate_obstacles(occupancy, 0.1, 0.08), n=1)
    )
    largest = jax.jit(chex.assert_max_traces(grid.largest_component, n=1))
    for occupancy in batch:
        inflate(occupancy)
        largest(~occupancy)
    batched_inflate = jax.vmap(lambda occupancy: grid.inflate_obstacles(occupancy, 0.1, 0.08))(batch)
    batched_largest = jax.vmap(grid.largest_component)(jnp.asarray(~batch))
    for index, occupancy in enumerate(batch):
        np.testing.assert_array_equal(np.asarray(batched_inflate[index]), np.asarray(inflate(occupancy)))
        np.testing.assert_array_equal(np.asarray(batched_largest[index]), np.asarray(largest(~occupancy)))


def test_bad_grids_are_refused():
    with pytest.raises(ValueError, match="2-D"):
        grid.largest_component(np.zeros((2, 3, 4), bool))
    with pytest.raises(ValueError, match="agent_radius"):
        grid.inflate_obstacles(np.zeros((3, 3), bool), -0.1, 0.08)
    with pytest.raises(ValueError, match="cell_size"):
        grid.inflate_obstacles_numpy(np.zeros((3, 3), bool), 0.1, 0.0)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 12), st.integers(1, 12))
def test_window_indices_are_start_plus_arange_inside_the_axis(start, count):
    """window_indices is start + arange(count) for a window inside the axis, vmapped as well, and a
    start past the axis' end is clamped the way lax.dynamic_slice clamps."""
    length = 12
    inside = min(start, length - count)
    np.testing.assert_array_equal(np.asarray(grid.window_indices(inside, count, length)), inside + np.arange(count))
    np.testing.assert_array_equal(np.asarray(grid.window_indices(start, count, length)),
                                  min(start, length - count) + np.arange(count))
    starts = jnp.array([0, inside, length - count], jnp.int32)
    batched = jax.vmap(lambda first: grid.window_indices(first, count, length))(starts)
    np.testing.assert_array_equal(np.asarray(batched), np.asarray(starts)[:, None] + np.arange(count))


@pytest.mark.parametrize("stride", [1, 2, 3, 4, 8])
def test_coarse_cells_is_floor_division(stride):
    cells = jnp.arange(-20, 21, dtype=jnp.int32)
    np.testing.assert_array_equal(np.asarray(grid.coarse_cells(cells, stride)), np.arange(-20, 21) // stride)


def test_a_scene_of_a_bank_senses_and_maps_what_its_grid_does():
    """The sensors and the mapper read a ``SceneOfBank`` (the env's scene, read from the bank where it is used)
    exactly as the scene's own grid, under vmap as the env runs them (the default mapper: every mapper reads
    its box through ``grid_window`` alike, and each more costs 5 s of compiling)."""
    from jaxcam import mapping, sensors
    from jaxcam.config import CoreConfig
    from jaxcam.grid import SceneOfBank
    from jaxcam.kinematics import Pose

    rng = np.random.default_rng(3)
    bank = rng.random((5, 120, 136)) < 0.08
    bank[:, :, :2] = bank[:, :, -2:] = bank[:, :2, :] = bank[:, -2:, :] = True
    bank = jnp.asarray(bank)
    scenes = jnp.array([4, 0, 2, 2], jnp.int32)
    poses = Pose(position=jnp.asarray(rng.uniform(0.4, 5.5, (4, 2)), jnp.float32),
                 body_heading=jnp.zeros(4, jnp.int32), camera_heading=jnp.array([0, 3, 7, 11], jnp.int32))
    goals = rng.uniform(0.3, 5.8, (4, 3, 2))
    angles = np.radians(np.asarray(poses.camera_heading) * CoreConfig().world.heading_step_degrees)
    goals[:, 0] = np.asarray(poses.position) + 0.1 * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    goals = jnp.asarray(goals, jnp.float32)  # the first goal of each just in front of its camera
    config = CoreConfig()

    def sense(occupancy, pose, goal_positions):
        depths = sensors.depth_scan(occupancy, pose, config)
        global_map = jnp.zeros(occupancy.shape, jnp.uint8)
        mapped = mapping.update_global_map_with_gain(occupancy, global_map, pose, depths, jax.random.PRNGKey(1), config)
        return depths, mapped, sensors.object_visibility(occupancy, pose, goal_positions, config)

    whole = jax.jit(jax.vmap(lambda scene, pose, goal: sense(bank[scene], pose, goal)))(scenes, poses, goals)
    viewed = jax.jit(jax.vmap(lambda scene, pose, goal: sense(SceneOfBank(bank, scene), pose, goal)))(
        scenes, poses, goals)
    chex.assert_trees_all_equal(whole, viewed)
    assert np.asarray(whole[1][0]).any() and np.asarray(whole[2]).any() and not np.asarray(whole[2]).all()
