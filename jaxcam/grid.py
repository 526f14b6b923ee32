"""Occupancy-grid helpers shared by the scenes: obstacle inflation and the largest component.

Two kernels, each in a jittable JAX form (used inside the procedural generator, on device)
and a NumPy/SciPy form (used when loading plans on the host, where every plan has its own
shape and a jitted kernel would recompile for each one). Tests check that the two agree.

- ``inflate_obstacles``: True where a cell centre is not a valid pose for a disc agent of
  ``agent_radius``: some obstacle cell's square lies within the radius (distance <= radius,
  the rule of ``jaxcam.kinematics``). Cells outside the grid count as obstacles. The stencil is
  computed from the two numbers; for 0.10 m and 0.08 m cells it is the 3x3 block.
- ``window_indices``: the grid indices of a window along one axis, read out of an ``arange``
  rather than added to its start (the XLA-on-CPU trap it avoids is in its docstring).
- ``coarse_cells``: floor division of cell indices by a planning stride, a shift where it can be.
- ``SceneOfBank``: one scene of a bank of equal grids, read only where it is used (``grid_cells``,
  ``grid_window``): the sensors and the mapper take it in place of the scene's grid.
- ``largest_component``: the largest connected set of free cells under the geodesic kernel's
  neighbour rule (8-connected, a diagonal step needs both orthogonal neighbours free). Under
  that rule a diagonal step is only allowed where the two-step orthogonal detour exists, so
  the components are exactly the 4-connected components; the host form uses that fact
  (``scipy.ndimage.label`` with the cross structure). Ties between equally large components go
  to the one whose first cell in row-major order comes first (both forms).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax import lax
from scipy import ndimage


@struct.dataclass
class SceneOfBank:
    """Scene ``index`` of ``bank`` (bool[S, H, W]), for the kernels that read a few of its cells.

    ``bank[index]`` under vmap is a gather of every env's whole scene, and when several kernels read it
    (the depth scan, the mapper's box, goal visibility) XLA makes it whole in memory: a copy of each env's
    scene every step (docs/design/performance.md, "Copies of the carried grids"). ``grid_cells`` and
    ``grid_window`` read this from the bank itself, only the cells they take.
    """

    bank: jax.Array
    index: jax.Array

    @property
    def shape(self) -> tuple[int, int]:
        return self.bank.shape[1:]

    @property
    def ndim(self) -> int:
        return 2


def as_grid(grid):
    """A ``SceneOfBank`` as it is, anything else as a bool array."""
    return grid if isinstance(grid, SceneOfBank) else jnp.asarray(grid, bool)


def whole_grid(grid) -> jax.Array:
    """bool[H, W]: the grid made whole (a ``SceneOfBank``'s scene gathered from its bank)."""
    return grid.bank[grid.index] if isinstance(grid, SceneOfBank) else jnp.asarray(grid, bool)


def grid_cells(grid, rows, cols) -> jax.Array:
    """``grid[rows, cols]`` for int32 indices inside the grid (not checked), of a bool grid or a ``SceneOfBank``."""
    if isinstance(grid, SceneOfBank):  # three indices: a flat one overflows int32 past 2^31 cells of bank
        return grid.bank.at[grid.index, rows, cols].get(mode="promise_in_bounds")
    return grid.reshape(-1).at[rows * grid.shape[1] + cols].get(mode="promise_in_bounds")


def grid_window(grid, first, size: tuple[int, int]) -> jax.Array:
    """``lax.dynamic_slice(grid, first, size)`` of a bool grid or a ``SceneOfBank`` (starts clamped alike)."""
    if isinstance(grid, SceneOfBank):
        return lax.dynamic_slice(grid.bank, (grid.index, first[0], first[1]), (1, *size))[0]
    return lax.dynamic_slice(grid, (first[0], first[1]), size)


def inflation_offsets(agent_radius: float, cell_size: float) -> tuple[tuple[int, int], ...]:
    """The (row, col) offsets of the obstacle cells that invalidate a cell centre.

    Offset (di, dj) counts when the distance from the centre of cell (0, 0) to the square of
    cell (di, dj) is at most ``agent_radius``: per axis the gap is max(|d| - 1/2, 0) cells.
    The offset (0, 0) is always included (a centre inside an obstacle is invalid).
    """
    agent_radius = float(agent_radius)
    cell_size = float(cell_size)
    if not cell_size > 0:
        raise ValueError(f"cell_size must be > 0 metres, got {cell_size}; use e.g. 0.08")
    if not agent_radius >= 0:
        raise ValueError(f"agent_radius must be >= 0 metres, got {agent_radius}; use e.g. 0.10")
    reach = math.floor(agent_radius / cell_size + 0.5)
    # A relative tolerance so that exact ties (e.g. radius 0.04 m on 0.08 m cells) count as
    # touching whatever the float rounding of the two numbers.
    limit = agent_radius * (1.0 + 1e-9) + 1e-12
    offsets = []
    for row_offset in range(-reach, reach + 1):
        for col_offset in range(-reach, reach + 1):
            gap_rows = max(abs(row_offset) - 0.5, 0.0) * cell_size
            gap_cols = max(abs(col_offset) - 0.5, 0.0) * cell_size
            if math.hypot(gap_rows, gap_cols) <= limit:
                offsets.append((row_offset, col_offset))
    return tuple(offsets)


def window_indices(start, count: int, length: int) -> jax.Array:
    """int32[count]: ``start + arange(count)``, the indices of a window of ``count`` cells that starts at
    ``start`` on an axis of ``length`` cells (the window inside the axis, ``0 <= start <= length - count``;
    a start past that is clamped, as ``lax.dynamic_slice`` clamps; a window longer than the axis starts at 0).

    The indices are sliced out of ``arange(length)`` rather than added to ``start``: under vmap that makes
    them one small array of their own, where XLA on the CPU otherwise fuses the arithmetic that made
    ``start`` (clips, floor divisions, a few dozen scalar operations) into every element of every mask
    that compares against ``start + arange``: the incremental planner's masks of a 72 x 72 window took
    118 us an env instead of 56 (docs/design/performance.md, "Per-env scalars out of
    the CPU's fusions")."""
    indices = jnp.arange(max(length, count), dtype=jnp.int32)
    return lax.dynamic_slice(indices, (jnp.asarray(start, jnp.int32),), (count,))


def coarse_cells(cells, stride: int) -> jax.Array:
    """int32 ``cells // stride`` (floor division, negative cells included): the block of ``stride`` x
    ``stride`` cells a cell lies in. A power-of-two stride is an arithmetic shift: XLA's floor division
    is some 15 integer operations, which a CPU fusion recomputes in every element that reads the result."""
    cells = jnp.asarray(cells, jnp.int32)
    if stride & (stride - 1) == 0:
        return lax.shift_right_arithmetic(cells, jnp.int32(stride.bit_length() - 1))
    return cells // stride


def _inflate(occupancy, agent_radius: float, cell_size: float, xp):
    offsets = inflation_offsets(agent_radius, cell_size)
    reach = max(max(abs(r), abs(c)) for r, c in offsets)
    height, width = occupancy.shape
    padded = xp.pad(occupancy, reach, constant_values=True)
    blocked = occupancy
    for row_offset, col_offset in offsets:
        blocked = (
            blocked
            | padded[
                reach + row_offset : reach + row_offset + height,
                reach + col_offset : reach + col_offset + width,
            ]
        )
    return blocked


def _check_grid(grid, name: str) -> None:
    if grid.ndim != 2:
        raise ValueError(f"{name} must be a 2-D bool grid [H, W], got shape {grid.shape}; vmap over batches")


def inflate_obstacles(occupancy, agent_radius: float, cell_size: float) -> jax.Array:
    """bool[H, W]: True where a cell centre is NOT a valid pose (JAX, jittable, vmappable).

    occupancy: bool[H, W], True = obstacle. agent_radius and cell_size are static Python
    floats (they fix the stencil); cells outside the grid count as obstacles.
    """
    occupancy = jnp.asarray(occupancy, dtype=bool)
    _check_grid(occupancy, "occupancy")
    return _inflate(occupancy, agent_radius, cell_size, jnp)


def inflate_obstacles_numpy(occupancy, agent_radius: float, cell_size: float) -> np.ndarray:
    """NumPy twin of ``inflate_obstacles`` for host-side loading (any shape, no compile)."""
    occupancy = np.asarray(occupancy, dtype=bool)
    _check_grid(occupancy, "occupancy")
    return _inflate(occupancy, agent_radius, cell_size, np)


def _run_minimum(values: jax.Array, blocked: jax.Array, axis: int) -> jax.Array:
    """The minimum of ``values`` over each run of unblocked cells along ``axis``.

    A segmented scan (reset at blocked cells) forward and one backward; blocked cells keep
    their own value. O(log n) depth with ``lax.associative_scan``.
    """

    def combine(earlier, later):
        earlier_values, earlier_resets = earlier
        later_values, later_resets = later
        return jnp.where(later_resets, later_values, jnp.minimum(earlier_values, later_values)), (
            earlier_resets | later_resets
        )

    forward, _ = lax.associative_scan(combine, (values, blocked), axis=axis)
    backward, _ = lax.associative_scan(combine, (jnp.flip(values, axis), jnp.flip(blocked, axis)), axis=axis)
    return jnp.minimum(forward, jnp.flip(backward, axis))


def component_labels(free) -> tuple[jax.Array, jax.Array]:
    """Connected components of ``free`` under the geodesic neighbour rule (JAX, jittable).

    Returns (labels int32[H, W], iterations int32[]): a free cell's label is the row-major
    index of the first cell of its component; blocked cells get H*W. Components are the
    4-connected ones (see the module docstring). Each iteration takes the minimum label over
    every run of free cells along the rows, then along the columns (segmented scans), then
    jumps pointers twice (a label is a cell index, so label[label] follows the chain).
    Rectangular rooms fill in one iteration and doors cost about one each: measured 3.5
    iterations on average (6 at most) on 64 procedural houses and at most 5 on the HouseExpo
    train plans, against 50 (146) and 222 for min-propagation to the 8 neighbours.
    """
    free = jnp.asarray(free, dtype=bool)
    _check_grid(free, "free")
    height, width = free.shape
    blocked_label = height * width
    blocked = ~free
    indices = jnp.arange(height * width, dtype=jnp.int32).reshape(height, width)
    initial = jnp.where(free, indices, blocked_label)

    def propagate(labels):
        labels = _run_minimum(labels, blocked, axis=1)
        labels = _run_minimum(labels, blocked, axis=0)
        # Pointer jumping: labels only ever point to an earlier cell of the same component.
        flat = jnp.concatenate([labels.reshape(-1), jnp.array([blocked_label], dtype=jnp.int32)])
        for _ in range(2):
            flat = flat.at[:-1].set(flat[flat[:-1]])
        return flat[:-1].reshape(height, width)

    def condition(carry):
        _, changed, _ = carry
        return changed

    def body(carry):
        labels, _, iterations = carry
        updated = propagate(labels)
        return updated, jnp.any(updated != labels), iterations + 1

    start = (initial, jnp.array(True), jnp.array(0, jnp.int32))
    labels, _, iterations = lax.while_loop(condition, body, start)
    return labels, iterations


def largest_component(free) -> jax.Array:
    """bool[H, W]: the largest connected component of ``free`` (JAX, jittable, vmappable).

    Connectivity is the geodesic kernel's (8-connected, a diagonal step needs both orthogonal
    neighbours free). Ties go to the component whose first cell in row-major order comes
    first. All False when nothing is free.
    """
    labels, _ = component_labels(free)
    height, width = labels.shape
    sizes = jnp.zeros(height * width + 1, jnp.int32).at[labels.reshape(-1)].add(1)
    sizes = sizes.at[height * width].set(0)
    best = jnp.argmax(sizes)  # first maximum = smallest label = earliest first cell
    return (labels == best) & (sizes[best] > 0)


def largest_component_numpy(free) -> np.ndarray:
    """NumPy/SciPy twin of ``largest_component`` (same components, same tie rule)."""
    free = np.asarray(free, dtype=bool)
    _check_grid(free, "free")
    # 4-connected labels equal the geodesic rule's components (see the module docstring);
    # scipy numbers them in order of their first cell in row-major order.
    labels, count = ndimage.label(free)
    if count == 0:
        return np.zeros_like(free)
    sizes = np.bincount(labels.reshape(-1), minlength=count + 1)
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def navigable_cells(occupancy, agent_radius: float, cell_size: float) -> jax.Array:
    """bool[H, W]: valid poses in the largest component (JAX, jittable)."""
    return largest_component(~inflate_obstacles(occupancy, agent_radius, cell_size))


def navigable_cells_numpy(occupancy, agent_radius: float, cell_size: float) -> np.ndarray:
    """NumPy twin of ``navigable_cells``."""
    return largest_component_numpy(~inflate_obstacles_numpy(occupancy, agent_radius, cell_size))
