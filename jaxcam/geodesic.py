"""Geodesic distance on the occupancy grid: wavefront kernels and path following (paper Sec. 4.2: in place of A*).

A distance field is the exact shortest-path length (metres) on the 8-connected grid graph of
free cells: an orthogonal step costs one cell, a diagonal step sqrt(2) cells, and a diagonal
step is allowed only when both orthogonal cells beside it are free (no corner cutting). It is
the Bellman fixed point ``d = min(d, min_neighbour(d_neighbour + step))``, which every kernel
here computes exactly.

One kernel per job, the fastest measured at the sizes jaxcam runs, on the CPU and on an H100
(docs/design/geodesic.md): directional Gauss-Seidel sweeps for the full grid (``distance_field``,
``relax_cells``; ``relax_unsettled_cells`` leaves out the fields a round would not change), laid out
per backend by ``sweep_layout`` (XLA loops over blocks of lines, or a round as two Pallas kernels:
``SweepLayout.sweep_kernel``); synchronous relaxations on growing
squares in int16 fixed point for the bounded window (``bounded_distance_field``; float32 only
past the int16 range). The kernels that lost (Jacobi and the log-depth "lines" transform on
the full grid; float32 and full-window relaxations for the window) are gone; their figures
stay in the notes and in benchmarks/results.

All functions work on ONE environment and are jit- and vmap-able.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import pathlib
import traceback

import jax
import jax.numpy as jnp
from jax import lax
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as plt

from jaxcam.grid import inflate_obstacles, inflation_offsets
from jaxcam.kinematics import FORWARD, TURN_LEFT, TURN_RIGHT, is_clear_segment

SQRT2 = math.sqrt(2.0)
INF = float("inf")

# (row offset, column offset) of the four diagonal neighbours.
_DIAGONALS = ((-1, -1), (-1, 1), (1, -1), (1, 1))
_ORTHOGONALS = ((-1, 0), (1, 0), (0, -1), (0, 1))


def _pad_grid(array: jax.Array, width: int, value) -> jax.Array:
    """Pad the two grid axes (0 and 1) only: kernels also run on [H, W, batch] arrays, with
    the batch as the minor axis (see _batch_minor)."""
    return jnp.pad(array, [(width, width), (width, width)] + [(0, 0)] * (array.ndim - 2), constant_values=value)


def _neighbour(padded: jax.Array, row_offset: int, col_offset: int, shape) -> jax.Array:
    """``out[i, j] = original[i + row_offset, j + col_offset]`` from a 1-cell padded array."""
    height, width = shape[:2]
    return padded[1 + row_offset : 1 + row_offset + height, 1 + col_offset : 1 + col_offset + width]


def _initial_distance(free: jax.Array, sources: jax.Array) -> jax.Array:
    return jnp.where(free & sources, jnp.float32(0.0), jnp.float32(INF))


def _until_converged(relax_round, start: jax.Array) -> jax.Array:
    """``relax_round`` applied until a whole round lowers no value (at most H * W rounds).

    Under vmap it runs until every environment has converged."""
    max_rounds = start.shape[0] * start.shape[1]

    def condition(carry):
        _, changed, iteration = carry
        return changed & (iteration < max_rounds)

    def body(carry):
        value, _, iteration = carry
        relaxed = relax_round(value)
        return relaxed, jnp.any(relaxed < value), iteration + 1

    value, _, _ = lax.while_loop(condition, body, (start, jnp.bool_(True), jnp.int32(0)))
    return value


# Bits of a cell in the packed step grid (``_step_bits``): the cell is free, and per diagonal direction
# of ``_DIAGONALS`` the diagonal step into the cell from that neighbour is open.
_FREE_BIT = 1
_DIAGONAL_BITS = {direction: 2 << index for index, direction in enumerate(_DIAGONALS)}


def _step_bits(free: jax.Array) -> jax.Array:
    """What the sweeps read of ``free``, one byte per cell, uint8[H, W]: ``_FREE_BIT`` and, per
    diagonal direction ``(a, b)``, ``_DIAGONAL_BITS[(a, b)]`` when the step from ``(i + a, j + b)``
    to ``(i, j)`` cuts no corner (both orthogonal cells ``(i + a, j)`` and ``(i, j + b)`` free).
    Whether the step's start is free is handled by the distances themselves (+inf on every
    non-free cell).

    One byte replaces the free mask and two float32 step costs per sweep that an earlier form
    read: a sweep round moved 248 bytes per cell then (CPU, 196 x 232 planning grid, 64 envs,
    ``benchmarks.traffic``), docs/design/geodesic.md has the figures after.
    """
    padded = _pad_grid(free, 1, False)
    bits = free.astype(jnp.uint8) * jnp.uint8(_FREE_BIT)
    for (row_offset, col_offset), bit in _DIAGONAL_BITS.items():
        allowed = _neighbour(padded, row_offset, 0, free.shape) & _neighbour(padded, 0, col_offset, free.shape)
        bits = bits | jnp.where(allowed, jnp.uint8(bit), jnp.uint8(0))
    return bits


# The four sweeps of a round, (axis, reverse): down, up, right, left. Per sweep, the (row, col)
# directions of the two diagonal steps into line position k from the previous line: from its
# position k - 1 ("low") and k + 1 ("high").
_SWEEPS = ((0, False), (0, True), (1, False), (1, True))
_SWEEP_DIAGONALS = {(0, False): ((-1, -1), (-1, 1)), (0, True): ((1, -1), (1, 1)),
                    (1, False): ((-1, -1), (1, -1)), (1, True): ((-1, 1), (1, 1))}


def _line(array: jax.Array, index, axis: int) -> jax.Array:
    return lax.index_in_dim(array, index, axis, keepdims=False)


def _sweep(distance, free, axis: int, reverse: bool, lines_per_block: int = 1, bits=None, original_axis=None):
    """One Gauss-Seidel pass over the lines of ``axis`` (0: rows, 1: columns) in order: each
    line takes the already updated previous line's three neighbours (straight: 1 cell; the two
    diagonals: sqrt(2) cells, allowed only when both orthogonal cells beside the step are free).
    Vectorised along the line; sequential over lines.

    ``bits``: the packed step grid (``_step_bits``, in the sweep's orientation), read from memory
    in place of ``free`` (None then); None derives the diagonal steps line by line from ``free``'s
    window (the previous line's cell and the current line's neighbour), which computes more
    (``SweepLayout.precomputed_costs``). ``original_axis``: the axis the sweep runs along in the
    grid's own orientation, when ``distance`` is a transposed copy (which diagonal bits it reads).

    A fori_loop updating the carried grid in place, not a scan stacking lines: under vmap the
    scan version copied the whole batch of grids on every line (measured 2-3x slower).
    ``lines_per_block`` lines per loop iteration, as one block: read the block and the line before
    it as one window, update the block's lines one after the other, write only them back with one
    update; the lines left over after the whole blocks are one smaller block. On a GPU each loop
    iteration pays a fixed latency that dwarfs a line's work. (``fori_loop(unroll=k)`` instead made
    XLA copy the whole grid inside the loop: 5-6x slower on the CPU. Carrying the block's last
    line to the next iteration instead of reading it back measured 3.3x slower on one CPU core:
    docs/design/geodesic.md.)
    """
    length = distance.shape[axis]
    if length < 2:
        return distance
    lines_per_block = min(lines_per_block, length - 1)
    full_blocks, tail = divmod(length - 1, lines_per_block)
    line_shape = distance.shape[1 - axis : 2 - axis] + distance.shape[2:]
    padding = jnp.full((1,) + line_shape[1:], INF, distance.dtype)
    closed = jnp.zeros((1,) + line_shape[1:], bool)

    sweep = (axis if original_axis is None else original_axis, reverse)
    low_bit, high_bit = (_DIAGONAL_BITS[direction] for direction in _SWEEP_DIAGONALS[sweep])
    step_grid = free if bits is None else bits

    def relax_line(previous, current, current_free, low_open, high_open):
        diagonal = previous + jnp.float32(SQRT2)
        from_low = jnp.where(low_open, jnp.concatenate([padding, diagonal[:-1]]), INF)
        from_high = jnp.where(high_open, jnp.concatenate([diagonal[1:], padding]), INF)
        best = jnp.minimum(jnp.minimum(current, previous + 1.0), jnp.minimum(from_low, from_high))
        return jnp.where(current_free, best, INF)

    def derived_steps(previous_free, current_free):
        low_open = previous_free & jnp.concatenate([closed, current_free[:-1]])
        high_open = previous_free & jnp.concatenate([current_free[1:], closed])
        return current_free, low_open, high_open

    def read_steps(line_bits):
        return tuple((line_bits & jnp.uint8(bit)) != 0 for bit in (_FREE_BIT, low_bit, high_bit))

    def relax_block(start, count: int, grid):
        """Relax the ``count`` lines from sweep position ``start`` on, given the line before them."""
        first = length - start - count if reverse else start  # the block's lowest index along axis
        # One window of the block and the line before it (above it when reversed): where the window
        # starts, where the block starts in it, and where the line before is in it.
        low, offset, edge = (first, 0, count) if reverse else (first - 1, 1, 0)
        window = lax.dynamic_slice_in_dim(grid, low, count + 1, axis)
        step_window = lax.dynamic_slice_in_dim(step_grid, low, count + 1, axis)
        values = lax.slice_in_dim(window, offset, offset + count, axis=axis)
        step_lines = lax.slice_in_dim(step_window, offset, offset + count, axis=axis)
        previous = _line(window, edge, axis)
        previous_free = _line(step_window, edge, axis) if bits is None else None
        new_lines = {}
        for position in (range(count - 1, -1, -1) if reverse else range(count)):
            step_line = _line(step_lines, position, axis)
            steps = derived_steps(previous_free, step_line) if bits is None else read_steps(step_line)
            previous = relax_line(previous, _line(values, position, axis), *steps)
            previous_free = step_line
            new_lines[position] = previous
        block_values = jnp.stack([new_lines[position] for position in range(count)], axis=axis)
        return lax.dynamic_update_slice_in_dim(grid, block_values, first, axis)

    distance = lax.fori_loop(
        0, full_blocks, lambda block, grid: relax_block(1 + block * lines_per_block, lines_per_block, grid), distance)
    return relax_block(1 + full_blocks * lines_per_block, tail, distance) if tail else distance


def _sweep_grids(free: jax.Array, layout: SweepLayout) -> dict:
    """What the sweeps of a round read besides the distances, made once per call: per sweep
    ``(free, bits)``, its free grid or its packed step grid (``_step_bits``, with
    ``layout.precomputed_costs``; free is None then), in the orientation it runs in (the column
    sweeps on a transposed copy with ``layout.transposed_columns``)."""
    steps = _step_bits(free) if layout.precomputed_costs else free
    grids = {}
    for axis, reverse in _SWEEPS:
        oriented = jnp.swapaxes(steps, 0, 1) if axis == 1 and layout.transposed_columns else steps
        grids[(axis, reverse)] = (None, oriented) if layout.precomputed_costs else (oriented, None)
    return grids


def _sweep_round(distance, grids: dict, layout: SweepLayout):
    """Down, up, right, left: any path whose steps all advance along one of those directions
    (the free-space geodesics of every octant) is found by one round. ``grids``: ``_sweep_grids``."""
    for axis, reverse in _SWEEPS:
        free, bits = grids[(axis, reverse)]
        if axis == 1 and layout.transposed_columns:
            distance = jnp.swapaxes(distance, 0, 1)
            distance = _sweep(distance, free, 0, reverse, layout.rows_per_iteration, bits, original_axis=1)
            distance = jnp.swapaxes(distance, 0, 1)
        else:
            distance = _sweep(distance, free, axis, reverse, layout.rows_per_iteration, bits)
    return distance


def _distance_cells_sweep(free: jax.Array, sources: jax.Array) -> jax.Array:
    """Directional sweeps (fast sweeping) until a whole round changes nothing.

    The converged field runs its rounds on transposed copies with the precomputed step grid, one line
    per loop iteration, whatever the backend's ``relax_cells`` layout: the copies are made once
    for all its rounds (CPU, 16 random 392 x 464 grids: 647 ms against 930 ms in place and 1.83 s
    with per-line costs)."""
    layout = dataclasses.replace(sweep_layout(), rows_per_iteration=1, transposed_columns=True, precomputed_costs=True)
    grids = _sweep_grids(free, layout)
    return _until_converged(lambda distance: _sweep_round(distance, grids, layout), _initial_distance(free, sources))


def _batch_minor(kernel):
    """``kernel`` (grids [H, W] -> grid [H, W]) that, under ``jax.vmap``, runs once on
    [H, W, batch] arrays instead of being batched with the batch as the major axis.

    With the batch minor, every neighbour shift moves whole contiguous batch vectors and
    the sweeps' row slices are contiguous; XLA's default vmap layout puts the batch first.
    The kernels are written for any trailing axes (_pad_grid, _sweep).
    """

    @jax.custom_batching.custom_vmap
    def wrapped(*grids):
        return kernel(*grids)

    @wrapped.def_vmap
    def batched(axis_size, in_batched, *grids):
        minor = [
            jnp.moveaxis(grid, 0, -1) if is_batched else jnp.broadcast_to(grid[..., None], grid.shape + (axis_size,))
            for grid, is_batched in zip(grids, in_batched, strict=True)
        ]
        return jnp.moveaxis(kernel(*minor), -1, 0), True

    return wrapped


def _check_free_and_sources(free, sources, name: str = "sources") -> None:
    if free.ndim != 2:
        raise ValueError(f"free must be a 2-D bool grid [H, W], got shape {free.shape}; vmap over batches")
    if sources.shape != free.shape:
        raise ValueError(f"{name} must have the shape of free {free.shape}, got {sources.shape}")


@dataclasses.dataclass(frozen=True)
class SweepLayout:
    """How the full-grid sweeps run on a backend; every layout gives the same values."""

    batch_minor: bool  # under vmap, run on [H, W, batch] arrays (_batch_minor) instead of vmap's batch-major ones
    rows_per_iteration: int  # rows of a ``relax_cells`` sweep updated per loop iteration, as one block
    transposed_columns: bool  # sweep the columns as the rows of a transposed copy (else along axis 1 in place)
    precomputed_costs: bool  # read the packed step grid made once per call (_step_bits; else derive the steps per line)
    # Chunks ``active_only`` splits a vmapped batch into, running only those that hold an active member (the
    # unsettled builds' sweep, the heuristic's wavefront); 0: every member always (nothing left out).
    active_chunks: int = 0
    # "xla": the sweeps as XLA loops over blocks of lines (the fields above); "pallas": a ``relax_cells`` round as
    # two Pallas kernels, the rows' two sweeps in one and the columns' in the other (``_pallas_round``; the other
    # fields are then unused by it). The same values either way.
    sweep_kernel: str = "xla"

    def __post_init__(self):
        if self.sweep_kernel not in ("xla", "pallas"):
            raise ValueError(f"sweep_kernel must be 'xla' or 'pallas', got {self.sweep_kernel!r}")
        if self.sweep_kernel == "pallas" and self.batch_minor:
            raise ValueError("the pallas sweep kernel takes vmap's batch-first layout; use batch_minor=False")

    def label(self) -> str:
        """How benchmark rows name it."""
        if self.sweep_kernel == "pallas":
            return "sweep kernel=pallas" + (f" chunks={self.active_chunks}" if self.active_chunks else "")
        return (f"sweep unroll={self.rows_per_iteration}" + (" transposed" if self.transposed_columns else "")
                + (" costs" if self.precomputed_costs else "")
                + (f" chunks={self.active_chunks}" if self.active_chunks else ""))


_LAYOUT_OVERRIDES: list = []


@contextlib.contextmanager
def layout_override(layout: SweepLayout):
    """Trace the sweeps in ``layout`` instead of the backend's (the benchmarks compare layouts
    with it). It acts on functions traced inside the ``with``: a function jitted and traced
    before keeps its layout."""
    _LAYOUT_OVERRIDES.append(layout)
    try:
        yield
    finally:
        _LAYOUT_OVERRIDES.pop()


def sweep_layout() -> SweepLayout:
    """The sweeps' layout on the default backend, by measurement (docs/design/geodesic.md and
    session 3; benchmarks/results/planner.md).

    CPU (2 cores): the batch-minor layout ran ``distance_field`` 1.1-1.4x faster than vmap's,
    and blocks of rows were 5-6x slower (XLA CPU copied the grid per block): batch-minor, 1
    row. GPU (H100): vmap's layout was 1.4x faster (250 x 250, 1,024 envs: 0.053 against
    0.076 ms per env), and 8-row blocks made the planner step 4.4x faster at 128 envs (21.2 ->
    4.8 ms per call) and 1.3x at 1,024 (32 rows: no better), since each loop iteration pays a
    fixed latency: batch-major, 8 rows. The other kernels measured there lost: the log-depth
    "lines" round took 7.1 and 55.8 ms per planner call (against 4.8 and 21.5), and Jacobi
    needs one round per cell of the longest path (0.279 against 0.053 ms per converged field;
    it won only on 128 x 128 grids at 256 envs).

    The skips of ``active_only`` (the settled builds' sweep, the heuristic's wavefront): on the CPU,
    running only the quarters of the batch that hold an unsettled field made the full step 1.2-1.3x
    faster (256 envs); on the H100 the same chunks made it 0.81x as fast (4,096 envs: 263 against
    327 k env-steps/s, one machine), since each chunk pays the sweep loop's latency again and the
    gathers cost bandwidth, and one chunk (the whole batch behind a branch when any member is
    active) was 0.91x as fast as nothing left out (H200, 4,096 envs: 316 against 348 k, one run):
    4 chunks on the CPU, nothing left out on the GPU.
    """
    if _LAYOUT_OVERRIDES:
        return _LAYOUT_OVERRIDES[-1]
    return backend_sweep_layout(jax.default_backend())


def backend_sweep_layout(backend: str) -> SweepLayout:
    """The measured layout of ``backend`` (``jax.default_backend()``: "cpu", or any accelerator)."""
    if backend == "cpu":
        return SweepLayout(batch_minor=True, rows_per_iteration=1, transposed_columns=False, precomputed_costs=True,
                           active_chunks=4)
    return SweepLayout(batch_minor=False, rows_per_iteration=8, transposed_columns=True, precomputed_costs=True,
                       active_chunks=0)


_DISTANCE_CELLS_BATCH_MINOR = _batch_minor(_distance_cells_sweep)


def distance_field(free, sources, cell_size) -> jax.Array:
    """Exact multi-source geodesic distance, float32[H, W] metres (+inf unreachable / not free).

    free: bool[H, W], True where the agent may stand. sources: bool[H, W]; sources on non-free
    cells are ignored. cell_size: metres per cell. Directional Gauss-Seidel sweeps (down, up,
    right, left) until a round changes nothing: the Bellman fixed point, the Dijkstra
    distances (2-5 rounds on HouseExpo plans). Under vmap the loop runs until every
    environment has converged, in the layout ``sweep_layout`` picks for the backend.

    A concrete cell_size that is not a finite number > 0 raises ValueError. A traced one can not
    be checked: if it is NaN, infinite or <= 0 the whole field is NaN (never plausible-looking
    negative or zero distances).
    """
    free = jnp.asarray(free, dtype=bool)
    sources = jnp.asarray(sources, dtype=bool)
    _check_free_and_sources(free, sources)
    try:
        concrete_cell_size = float(cell_size)
    except (TypeError, jax.errors.ConcretizationTypeError):
        concrete_cell_size = None  # traced (or not a scalar, which the multiplication below reports)
    if concrete_cell_size is not None and not (math.isfinite(concrete_cell_size) and concrete_cell_size > 0):
        raise ValueError(f"cell_size must be a finite number of metres > 0, got {concrete_cell_size}; use e.g. 0.08")
    kernel = _DISTANCE_CELLS_BATCH_MINOR if sweep_layout().batch_minor else _distance_cells_sweep
    scale = jnp.asarray(cell_size, jnp.float32)
    if concrete_cell_size is None:
        scale = jnp.where(jnp.isfinite(scale) & (scale > 0), scale, jnp.nan)
    return kernel(free, sources) * scale


def initial_cells(free, sources) -> jax.Array:
    """The start of a wavefront, float32[H, W] in cells: 0 on free sources, +inf elsewhere.

    With ``relax_cells`` this spreads a distance field over several calls (an anytime planner
    relaxing a few rounds per env step); ``distance_field`` is the converged result.
    """
    free = jnp.asarray(free, dtype=bool)
    sources = jnp.asarray(sources, dtype=bool)
    _check_free_and_sources(free, sources)
    return _initial_distance(free, sources)


def _relax_rounds(distance, free, rounds: int, layout: SweepLayout):
    if layout.sweep_kernel == "pallas":
        bits = _pallas_step_grids(free)
        return lax.fori_loop(0, rounds, lambda _, value: _pallas_round(value, bits), distance)
    grids = _sweep_grids(free, layout)
    return lax.fori_loop(0, rounds, lambda _, value: _sweep_round(value, grids, layout), distance)


# The Pallas round: each of its two kernels runs one grid's two sweeps along its rows (down then up) as a loop over
# the lines inside one program, so a round is two kernel launches where the XLA loops launch a few kernels per block
# of lines (on a GPU each pays a latency that dwarfs a block's work: docs/design/performance.md). A line is held
# padded to a power of two of lanes (Triton's block sizes) plus one cell of +inf on either side, so the diagonal
# neighbours of the previous line are plain reads at offsets 0 and 2, and the kernel runs the same on the CPU in
# Pallas's interpreter.


def _lanes(length: int) -> int:
    return 1 << max(0, (length - 1).bit_length())


def _pad_lines(grid: jax.Array, value) -> jax.Array:
    """grid[L, W] -> [L, lanes(W) + 2]: one cell of ``value`` before each line, the rest after it."""
    return jnp.pad(grid, ((0, 0), (1, _lanes(grid.shape[1]) + 1 - grid.shape[1])), constant_values=value)


def _pallas_step_grids(free: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The packed step grid (``_step_bits``) padded for the row kernel, and its transpose padded for the column
    kernel: made once per ``relax_cells`` call, read by each of its rounds."""
    bits = _step_bits(free)
    return _pad_lines(bits, 0), _pad_lines(jnp.swapaxes(bits, 0, 1), 0)


def _line_sweeps_kernel(bits_ref, distance_ref, out_ref, *, lanes: int, bit_pairs, barrier: bool):
    """Down then up along the lines (axis 0) of one padded grid: ``_sweep``'s two line sweeps, the same
    operations in the same order, each line from the previous one as updated. ``out_ref`` is ``distance_ref``'s
    buffer (aliased), so it holds the pads and the lines not yet reached; only it is read."""
    del distance_ref  # the same buffer as out_ref
    count = out_ref.shape[0]
    middle, low_side, high_side = pl.ds(1, lanes), pl.ds(0, lanes), pl.ds(2, lanes)

    def relax(line, previous_line, previous, low_bit, high_bit):
        if barrier:  # the previous line's cells, stored by other threads, are read at offsets below
            plt.debug_barrier()
        line_bits = bits_ref[line, middle].astype(jnp.int32)
        from_low = jnp.where((line_bits & low_bit) != 0, out_ref[previous_line, low_side] + jnp.float32(SQRT2), INF)
        from_high = jnp.where((line_bits & high_bit) != 0, out_ref[previous_line, high_side] + jnp.float32(SQRT2),
                              INF)
        best = jnp.minimum(jnp.minimum(out_ref[line, middle], previous + 1.0), jnp.minimum(from_low, from_high))
        value = jnp.where((line_bits & _FREE_BIT) != 0, best, INF)
        out_ref[line, middle] = value
        return value

    (down_low, down_high), (up_low, up_high) = bit_pairs
    last = lax.fori_loop(1, count, lambda line, previous: relax(line, line - 1, previous, down_low, down_high),
                         out_ref[0, middle])
    lax.fori_loop(1, count, lambda step, previous: relax(count - 1 - step, count - step, previous, up_low, up_high),
                  last)


def _compiles_pallas_for_gpu() -> bool:
    """Whether the Pallas kernels are traced for Triton (a GPU), else for Pallas's interpreter."""
    return jax.default_backend() == "gpu"


def _line_sweeps(padded: jax.Array, bits: jax.Array, sweeps) -> jax.Array:
    """``_line_sweeps_kernel`` as a Pallas call on one padded grid, updated in place (vmap adds the batch as the
    call's grid); in Pallas's interpreter off a GPU."""
    lanes = padded.shape[1] - 2
    bit_pairs = tuple(tuple(_DIAGONAL_BITS[direction] for direction in _SWEEP_DIAGONALS[sweep]) for sweep in sweeps)
    on_gpu = _compiles_pallas_for_gpu()
    kernel = functools.partial(_line_sweeps_kernel, lanes=lanes, bit_pairs=bit_pairs, barrier=on_gpu)
    return pl.pallas_call(
        kernel, out_shape=jax.ShapeDtypeStruct(padded.shape, padded.dtype), input_output_aliases={1: 0},
        interpret=not on_gpu,
        compiler_params=plt.CompilerParams(num_warps=max(1, min(8, lanes // 128)), num_stages=1) if on_gpu else None,
    )(bits, padded)


def _pallas_round(distance: jax.Array, bits: tuple[jax.Array, jax.Array]) -> jax.Array:
    """One round (down, up, right, left) of one grid [H, W] by the Pallas kernels; ``bits``:
    ``_pallas_step_grids``."""
    rows, columns = distance.shape
    row_bits, column_bits = bits
    lines = _line_sweeps(_pad_lines(distance, INF), row_bits, ((0, False), (0, True)))[:, 1:columns + 1]
    transposed = _pad_lines(jnp.swapaxes(lines, 0, 1), INF)
    return jnp.swapaxes(_line_sweeps(transposed, column_bits, ((1, False), (1, True)))[:, 1:rows + 1], 0, 1)


def _rounds_kernel(distance_cells, free, rounds: int, masked: bool = False):
    """(kernel (distance, free) -> distance of ``rounds`` rounds in the backend's layout, the distances
    with non-free cells at +inf (as given when ``masked``: the caller keeps them so), free as bool), after
    checking the arguments."""
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
        raise ValueError(f"rounds must be a static Python int >= 0, got {rounds!r}")
    distance_cells = jnp.asarray(distance_cells, jnp.float32)
    free = jnp.asarray(free, dtype=bool)
    _check_free_and_sources(free, distance_cells, "distance_cells")
    layout = sweep_layout()
    kernel = functools.partial(_relax_rounds, rounds=rounds, layout=layout)
    kernel = _batch_minor(kernel) if layout.batch_minor else kernel
    return kernel, distance_cells if masked else jnp.where(free, distance_cells, INF), free


def relax_cells(distance_cells, free, rounds: int) -> jax.Array:
    """``rounds`` (static) more relaxation rounds of a wavefront in cells, float32[H, W].

    A round is the four directional Gauss-Seidel sweeps of ``distance_field`` (2-5 rounds
    converge on 128-250 cell HouseExpo plans; a sequential loop over the rows and columns,
    ~2 (H + W) steps), in the layout ``sweep_layout`` picks for the backend. Every value stays
    the length of a real path as long as ``free`` does not lose cells between calls, and
    enough rounds reach the exact field of ``distance_field``; restart from ``initial_cells``
    when the map changes. Non-free cells are set to +inf.
    """
    kernel, masked, free = _rounds_kernel(distance_cells, free, rounds)
    return kernel(masked, free)


def active_chunk_size(batch_size: int) -> int:
    """Members in each chunk ``active_only`` runs under vmap over ``batch_size`` members, in the
    backend's layout (``SweepLayout.active_chunks``; 0 runs them all as one)."""
    return -(-batch_size // max(1, sweep_layout().active_chunks))


_CHUNK_RECORDERS: list = []


@contextlib.contextmanager
def recording_chunks(record):
    """Trace ``active_only``'s chunk loops with a host callback: each call of a traced loop calls
    ``record(site, carry, chunks)`` with ``site`` the "file:line" of its caller (``is_caller_frame``), ``carry`` the
    (dtype name, shape) of the loop's first carried array, and ``chunks`` the chunks it runs that call. For
    ``benchmarks.env --measured-chunks``, which reads how many chunks the skips run in a rollout; the values
    are unchanged."""
    _CHUNK_RECORDERS.append(record)
    try:
        yield
    finally:
        _CHUNK_RECORDERS.pop()


def is_caller_frame(path: str) -> bool:
    """Whether a stack frame's file is a caller of this module's loops as ``recording_chunks`` names them: jaxcam
    outside this module, or a file that is not an installed package, the standard library (jax, contextlib) or a
    frozen module (a test, a script)."""
    path = path.replace("\\", "/")
    if path.endswith("/jaxcam/geodesic.py"):
        return False
    return "/jaxcam/" in path or not ("/site-packages/" in path or "/lib/python3" in path or path.startswith("<"))


def _caller_site() -> str:
    """"file:line" of the innermost caller frame (``is_caller_frame``) on the stack that is tracing."""
    for frame in reversed(traceback.extract_stack()):
        if is_caller_frame(frame.filename):
            return f"{pathlib.PurePath(frame.filename).name}:{frame.lineno}"
    return "?"


def active_only(function, inactive, carried: int = 0):
    """``(*args, active) -> function(*args)`` where ``active`` (a bool), ``inactive(*args)`` where not,
    for a ``function`` too costly to run for every member of a vmapped batch.

    Unbatched, a ``lax.cond``. Under ``jax.vmap`` (a branch per member would run both branches for
    all), ``function`` runs on the active members only: they are sorted first and gathered into
    the backend's ``SweepLayout.active_chunks`` chunks, and only chunks that hold one run (a chunk's
    spare slots read a clipped index and are written nowhere). With none (0), ``function`` runs for
    every member and a select keeps the inactive members' ``inactive`` values. ``inactive`` should be
    cheap: it runs for every member.

    ``carried``: ``function`` and ``inactive`` return tuples whose first ``carried`` items ``inactive``
    returns as its first ``carried`` arguments, unchanged. The chunks then read those arguments from the
    loop's result, which still holds them until each active member's one write, and XLA updates them in
    place: read from the arguments, the result (the same buffer) is copied whole before the loop, a copy
    of every member's grid each call (docs/design/performance.md, "Copies of the carried grids").
    """

    @jax.custom_batching.custom_vmap
    def one(*args_and_active):
        *args, active = args_and_active
        return lax.cond(active, function, inactive, *args)

    @one.def_vmap
    def batched(axis_size, in_batched, *args_and_active):
        *args, active = (value if is_batched else jnp.broadcast_to(value, (axis_size,) + jnp.shape(value))
                         for value, is_batched in zip(args_and_active, in_batched, strict=True))
        fallback = jax.vmap(inactive)(*args)
        everything_batched = jax.tree_util.tree_map(lambda _: True, fallback)
        chunks = sweep_layout().active_chunks

        def keep_inactive(computed):
            return jax.tree_util.tree_map(
                lambda value, kept: jnp.where(active.reshape((axis_size,) + (1,) * (value.ndim - 1)), value, kept),
                computed, fallback)

        if chunks == 0:
            return keep_inactive(jax.vmap(function)(*args)), everything_batched
        chunk = active_chunk_size(axis_size)
        order = jnp.argsort(~active, stable=True).astype(jnp.int32)
        order = jnp.concatenate([order, jnp.full(chunk * chunks - axis_size, axis_size, jnp.int32)])
        count = jnp.count_nonzero(active).astype(jnp.int32)
        chunks_run = (count + chunk - 1) // chunk  # those holding an active member
        if _CHUNK_RECORDERS:
            first = jax.tree_util.tree_leaves(fallback)[0]
            jax.debug.callback(functools.partial(_CHUNK_RECORDERS[-1], _caller_site(),
                                                 (first.dtype.name, tuple(first.shape))), chunks_run)

        def run_chunk(index, result):
            slots = lax.dynamic_slice_in_dim(order, index * chunk, chunk)
            valid = index * chunk + jnp.arange(chunk, dtype=jnp.int32) < count
            inputs = (*(result[:carried] if carried else ()), *args[carried:])  # any result's structure when 0
            computed = jax.vmap(function)(*(jnp.take(value, slots, axis=0, mode="clip") for value in inputs))
            slots = jnp.where(valid, slots, axis_size)  # spare slots write nowhere
            return jax.tree_util.tree_map(lambda kept, value: kept.at[slots].set(value, mode="drop"), result, computed)

        return lax.fori_loop(0, chunks_run, run_chunk, fallback), everything_batched

    return one


def relax_unsettled_cells(distance_cells, free, rounds: int, unsettled, masked: bool = False
                          ) -> tuple[jax.Array, jax.Array]:
    """(distances, lowered): ``relax_cells`` of a field where ``unsettled``, and where not, only its
    non-free cells set to +inf; ``lowered`` (bool) is whether the call lowered any value. ``masked``
    (static): ``distance_cells`` is +inf on every non-free cell already, and the pass that sets them is
    left out (the incremental planner sets them only where ``free`` changed: a pass over the whole
    field every step was 7 % of its step's traffic).

    A field the last call did not lower is a fixed point of the relaxation on that call's ``free``,
    and it stays one on any ``free`` that has lost cells since (its values bound every remaining
    edge), so leaving it out gives the same values, bit for bit, as relaxing it. Under ``jax.vmap``
    only the unsettled fields run (``active_only``, in chunks, on the CPU; the GPU's layout leaves
    none out, which it measured faster): the anytime planner's fields settle in 2-4 of their 8 rounds
    (docs/design/geodesic.md), so most of the rounds it paid for changed nothing.
    """
    kernel, distance_cells, free = _rounds_kernel(distance_cells, free, rounds, masked)

    def relaxed(distance, free):
        after = kernel(distance, free)
        return after, jnp.any(after < distance)

    def left_out(distance, free):
        return distance, jnp.zeros((), bool)

    return active_only(relaxed, left_out, carried=1)(distance_cells, free, jnp.asarray(unsettled, dtype=bool))


def relax_window(distance, free, rounds: int) -> jax.Array:
    """``rounds`` (static) synchronous relaxations of a small grid's distances (cells), float32:
    each cell takes the least of itself and its 8 neighbours plus the step (no corner cutting);
    cells not in ``free`` are +inf. For windows of a few hundred cells, where the sweeps' loop
    would cost more than the work (the planner's local field at a planning stride)."""
    distance = jnp.where(free, jnp.asarray(distance, jnp.float32), INF)
    relax = functools.partial(_relax_padded, free=free, diagonal_allowed=_diagonal_allowed(free),
                              orthogonal_cost=jnp.float32(1.0), diagonal_cost=jnp.float32(SQRT2),
                              infinity=jnp.float32(INF))
    return _relax_in_two_buffers(relax, _pad_grid(distance, 1, INF), rounds)


def centred_window(grid: jax.Array, source_cell: jax.Array, half_size: int, fill) -> jax.Array:
    """``grid[source - half_size : source + half_size + 1]`` in both axes, ``fill`` off the grid.

    A gather of the window alone: padding the whole grid instead would copy H*W cells per
    call, more than the kernel itself costs on a 250 x 250 grid.
    """
    size = 2 * half_size + 1
    height, width = grid.shape
    offsets = jnp.arange(size, dtype=jnp.int32) - half_size
    rows = source_cell[0] + offsets
    cols = source_cell[1] + offsets
    inside = ((rows >= 0) & (rows < height))[:, None] & ((cols >= 0) & (cols < width))[None, :]
    values = grid[jnp.clip(rows, 0, height - 1)[:, None], jnp.clip(cols, 0, width - 1)[None, :]]
    return jnp.where(inside, values, jnp.asarray(fill, grid.dtype))


# Fixed-point step costs for the int16 kernel: (orthogonal, diagonal) with diagonal/orthogonal
# a convergent of sqrt(2) (577/408 and 239/169 are off by 1.5e-6 and 8.8e-6 relative). The
# kernel takes the most precise pair whose largest kept value R * orthogonal stays below the
# int16 "infinity", and falls back to float32 beyond that.
_INT16_STEP_COSTS = ((408, 577), (169, 239))
_INT16_INFINITY = 32767 - 577  # +577 on top of it still fits in int16: no overflow anywhere


def _int16_step_costs(radius_cells: int):
    for orthogonal, diagonal in _INT16_STEP_COSTS:
        if radius_cells * orthogonal < _INT16_INFINITY:
            return orthogonal, diagonal
    return None


def _relax_padded(padded, free, diagonal_allowed, orthogonal_cost, diagonal_cost, infinity):
    """One synchronous relaxation of the interior of ``padded`` (distances with a border of one ``infinity``
    cell): the relaxed interior, ``free``'s shape. Bool masks, no cost arrays (selects on bool masks beat
    adding cost arrays on CPU, measured). Works for float32 and for int16 fixed point."""
    shape = free.shape
    best = jnp.minimum(
        jnp.minimum(_neighbour(padded, -1, 0, shape), _neighbour(padded, 1, 0, shape)),
        jnp.minimum(_neighbour(padded, 0, -1, shape), _neighbour(padded, 0, 1, shape)),
    )
    best = jnp.minimum(_neighbour(padded, 0, 0, shape), best + orthogonal_cost)
    for offset, allowed in zip(_DIAGONALS, diagonal_allowed, strict=True):
        candidate = _neighbour(padded, *offset, shape) + diagonal_cost
        best = jnp.minimum(best, jnp.where(allowed, candidate, infinity))
    return jnp.where(free, best, infinity)


def _diagonal_allowed(free: jax.Array) -> list:
    """Per direction of _DIAGONALS, where a diagonal step into the cell keeps off corners."""
    padded = _pad_grid(free, 1, False)
    return [
        _neighbour(padded, row_offset, 0, free.shape) & _neighbour(padded, 0, col_offset, free.shape)
        for row_offset, col_offset in _DIAGONALS
    ]


def _bounded_ball(block: jax.Array, radius_cells: int, chunks: int, costs, dtype):
    """R synchronous relaxations from the centre of ``block``, on a growing square.

    After k relaxations only cells within Chebyshev distance k of the source can be finite, so
    relaxations k0..k1 need only the square of radius k1: R relaxations in ``chunks`` growing
    squares cost about half of R full-window relaxations (the square's area grows as k^2).
    A path costing <= R cells has <= R steps, so R relaxations make every such cell exact.
    """
    orthogonal_cost, diagonal_cost, infinity = (jnp.asarray(value, dtype) for value in costs)
    centre = radius_cells
    seed = block[centre : centre + 1, centre : centre + 1]
    distance = jnp.where(seed, jnp.asarray(0, dtype), infinity).astype(dtype)
    bounds = [round(radius_cells * index / chunks) for index in range(chunks + 1)]
    for first, last in zip(bounds[:-1], bounds[1:], strict=True):
        if last == first:
            continue
        grown = last - (distance.shape[0] - 1) // 2
        distance = _pad_grid(distance, grown, infinity)
        region_free = block[centre - last : centre + last + 1, centre - last : centre + last + 1]
        allowed = _diagonal_allowed(region_free)
        relax = functools.partial(
            _relax_padded,
            free=region_free,
            diagonal_allowed=allowed,
            orthogonal_cost=orthogonal_cost,
            diagonal_cost=diagonal_cost,
            infinity=infinity,
        )
        distance = _relax_in_two_buffers(relax, _pad_grid(distance, 1, infinity), last - first)
    return distance


def _relax_in_two_buffers(relax, padded, count: int):
    """``count`` (static) relaxations of a grid kept with a border of one +inf cell (``padded``), ``relax``
    mapping a padded grid to its relaxed interior: the interior unpadded after them.

    Two padded buffers take turns, each relaxation reading one and writing the interior of the other in
    place, so no relaxation pads (copies) its input: padding inside every relaxation was the heuristic
    module's largest single cost on the CPU (docs/design/performance.md), and writing back into the buffer
    being read made XLA copy it each time (10x slower)."""
    def twice(_, buffers):
        current, spare = buffers
        spare = lax.dynamic_update_slice(spare, relax(current), (1, 1))
        current = lax.dynamic_update_slice(current, relax(spare), (1, 1))
        return current, spare

    current, spare = lax.fori_loop(0, count // 2, twice, (padded, padded))
    if count % 2:
        current = lax.dynamic_update_slice(spare, relax(current), (1, 1))
    return current[1:-1, 1:-1]


def _bounded_cells(block: jax.Array, radius_cells: int) -> jax.Array:
    """Cells-unit distances from the centre of ``block``, exact where <= R and +inf beyond:
    R relaxations on growing squares, in int16 fixed point while R allows it, float32 beyond.
    At R = 36 the int16 squares measured 1.6x faster than float32 ones and 2.8x faster than
    R full-window relaxations on 2 CPU cores, 1.3-1.4x and 1.9-2.9x on an H100 (1,024 and
    16,384 envs). vmap's layout: the batch-minor one was slower at 1,024 envs on both
    backends (CPU 139 against 88 us per env) and equal at 64 (docs/design/geodesic.md)."""
    chunks = _ball_chunks(radius_cells)
    int16_costs = _int16_step_costs(radius_cells)
    if int16_costs is None:
        cells = _bounded_ball(block, radius_cells, chunks, (1.0, SQRT2, INF), jnp.float32)
        # Values below R + 1 are exact too (such paths have <= R steps): the cut at R + 1e-3
        # only absorbs float rounding.
        return jnp.where(cells <= radius_cells + 1e-3, cells, INF)
    orthogonal, diagonal = int16_costs
    fixed = _bounded_ball(block, radius_cells, chunks, (orthogonal, diagonal, _INT16_INFINITY), jnp.int16)
    return jnp.where(fixed <= radius_cells * orthogonal, fixed.astype(jnp.float32) / orthogonal, INF)


def _ball_chunks(radius_cells: int) -> int:
    """About 4 relaxations per growing square: measured best on CPU (fewer squares waste work
    on not-yet-reached cells, more pay the per-loop overhead). At most 12 squares, which keeps
    the compiled program small for large radii."""
    return max(1, min(12, round(radius_cells / 4)))


def _check_radius(radius_cells) -> None:
    if isinstance(radius_cells, bool) or not isinstance(radius_cells, int) or radius_cells < 1:
        raise ValueError(f"radius_cells must be a static Python int >= 1, got {radius_cells!r}")


def bounded_distance_field(free, source_cell, radius_cells: int, cell_size):
    """Geodesic distance from one cell, inside the (2R+1)^2 window centred on it.

    free: bool[H, W]; source_cell: int32[2] (row, col); radius_cells R: static int;
    cell_size: metres per cell.

    Returns (window float32[2R+1, 2R+1] metres, window_origin int32[2] = source_cell - R, the
    grid cell of window[0, 0]). An entry is the exact geodesic distance on the whole grid
    wherever that distance is at most R cells (R * cell_size metres) and +inf wherever it is
    larger, unreachable or not free; cells off the grid are not free. Exact means equal to
    Dijkstra up to float rounding (int16 fixed point: 1.5e-6 relative for R <= 78, 8.8e-6 for
    R <= 190; float32 beyond).
    """
    _check_radius(radius_cells)
    free = jnp.asarray(free, dtype=bool)
    if free.ndim != 2:
        raise ValueError(f"free must be a 2-D bool grid [H, W], got shape {free.shape}; vmap over batches")
    source_cell = jnp.asarray(source_cell, jnp.int32)
    block = centred_window(free, source_cell, radius_cells, False)
    cells = _bounded_cells(block, radius_cells)
    return cells * jnp.asarray(cell_size, jnp.float32), source_cell - radius_cells


def bounded_distance_from_map(
    global_map,
    source_cell,
    radius_cells: int,
    agent_radius: float,
    cell_size: float,
    *,
    source_free: bool = False,
):
    """``bounded_distance_field(built_map_free(global_map, ...), ...)`` without building the
    whole navigable grid: only the window (plus the inflation margin) of the built map is read
    and inflated, so the cost does not grow with the grid. Same return value.

    global_map: uint8[H, W] (0 unexplored, 1 free, 2 occupied); agent_radius and cell_size are
    static Python floats (they fix the inflation stencil). source_free (static): count the
    source cell as free even where the inflation blocks it (an agent at a valid position can
    stand in a cell whose centre is within its radius of an obstacle corner); a source off
    the grid stays blocked.
    """
    _check_radius(radius_cells)
    global_map = jnp.asarray(global_map)
    if global_map.ndim != 2:
        raise ValueError(f"global_map must be a 2-D uint8 grid [H, W], got shape {global_map.shape}")
    source_cell = jnp.asarray(source_cell, jnp.int32)
    margin = max(max(abs(row), abs(col)) for row, col in inflation_offsets(agent_radius, cell_size))
    # Off the grid reads as occupied, so the inflation treats it as an obstacle.
    occupied = centred_window(global_map, source_cell, radius_cells + margin, 2) == 2
    block = ~_inflate_window(occupied, margin, float(agent_radius), float(cell_size))
    if source_free:
        height, width = global_map.shape
        on_grid = (source_cell[0] >= 0) & (source_cell[0] < height) & (source_cell[1] >= 0) & (source_cell[1] < width)
        centre = jnp.arange(2 * radius_cells + 1) == radius_cells
        block = block | (centre[:, None] & centre[None, :] & on_grid)
    cells = _bounded_cells(block, radius_cells)
    return cells * jnp.asarray(cell_size, jnp.float32), source_cell - radius_cells


def lookup_window(window, window_origin, cells) -> jax.Array:
    """Distances at grid cells int32[..., 2] (row, col) from a bounded window; +inf outside it."""
    window = jnp.asarray(window)
    cells = jnp.asarray(cells, jnp.int32)
    local = cells - jnp.asarray(window_origin, jnp.int32)
    size_rows, size_cols = window.shape
    inside = (local[..., 0] >= 0) & (local[..., 0] < size_rows) & (local[..., 1] >= 0) & (local[..., 1] < size_cols)
    values = window[jnp.clip(local[..., 0], 0, size_rows - 1), jnp.clip(local[..., 1], 0, size_cols - 1)]
    return jnp.where(inside, values, INF)


def _inflation_boxes(agent_radius: float, cell_size: float) -> tuple[tuple[int, int], ...]:
    """The stencil of ``jaxcam.grid.inflation_offsets`` as a union of centred boxes
    (half-height, half-width): the offsets of each row form an interval that narrows away from
    the centre row, so the stencil is the union of one box per distinct interval width."""
    offsets = inflation_offsets(agent_radius, cell_size)
    widths = {}
    for row_offset, col_offset in offsets:
        widths[row_offset] = max(widths.get(row_offset, 0), abs(col_offset))
    boxes = {}
    for row_offset, width in widths.items():
        boxes[width] = max(boxes.get(width, 0), abs(row_offset))
    covered = {
        (row, col)
        for width, height in boxes.items()
        for row in range(-height, height + 1)
        for col in range(-width, width + 1)
    }
    if covered != set(offsets):  # not expected for a disc; would need the shift-or form
        raise ValueError(f"the inflation stencil for radius {agent_radius} is not a union of boxes")
    return tuple((height, width) for width, height in sorted(boxes.items()))


def _inflate_window(occupied: jax.Array, margin: int, agent_radius: float, cell_size: float) -> jax.Array:
    """Inflation of the inner part of a window with ``margin`` cells of context on each side:
    bool[S, S] from bool[S + 2m, S + 2m], exactly ``jaxcam.grid.inflate_obstacles`` there.

    One reduce_window (box maximum) per box of the stencil. The shift-and-or form let XLA fuse
    the window's gather into every shifted read (9 gathers per cell on CPU, measured 4x
    slower for the whole bounded query); a reduce_window reads its input once.
    """
    size = occupied.shape[0] - 2 * margin
    as_bytes = occupied.astype(jnp.uint8)
    blocked = None
    for half_height, half_width in _inflation_boxes(agent_radius, cell_size):
        box = lax.reduce_window(
            as_bytes, jnp.uint8(0), lax.max, (2 * half_height + 1, 2 * half_width + 1), (1, 1), "VALID"
        )
        top, left = margin - half_height, margin - half_width
        box = box[top : top + size, left : left + size] > 0
        blocked = box if blocked is None else blocked | box
    return blocked


def built_map_free(global_map, agent_radius: float, cell_size: float) -> jax.Array:
    """Navigable cells of a built map (0 unexplored, 1 free, 2 occupied): free and unexplored
    cells count as navigable (paper), occupied cells are inflated by the agent radius.

    agent_radius and cell_size are static Python floats (they fix the dilation stencil).
    """
    global_map = jnp.asarray(global_map)
    if global_map.ndim != 2:
        raise ValueError(f"global_map must be a 2-D uint8 grid [H, W], got shape {global_map.shape}")
    return ~inflate_obstacles(global_map == 2, float(agent_radius), float(cell_size))



# The 8 neighbours, orthogonal ones first so that ties prefer a straight step.
_NEIGHBOURS = _ORTHOGONALS + _DIAGONALS


def _neighbourhood(distance: jax.Array, cell: jax.Array):
    """Distances of the 8 neighbours of ``cell`` (+inf off the grid and for diagonals that
    would cut a corner: a diagonal needs both orthogonal cells beside it reachable)."""
    height, width = distance.shape
    offsets = jnp.asarray(_NEIGHBOURS, jnp.int32)
    targets = cell[None, :] + offsets
    inside = (targets[:, 0] >= 0) & (targets[:, 0] < height) & (targets[:, 1] >= 0) & (targets[:, 1] < width)
    values = distance[jnp.clip(targets[:, 0], 0, height - 1), jnp.clip(targets[:, 1], 0, width - 1)]
    values = jnp.where(inside, values, INF)
    # Orthogonal entries are 0 up, 1 down, 2 left, 3 right; diagonals follow in _DIAGONALS order.
    open_orthogonal = jnp.isfinite(values[:4])
    row_open = jnp.where(offsets[4:, 0] < 0, open_orthogonal[0], open_orthogonal[1])
    col_open = jnp.where(offsets[4:, 1] < 0, open_orthogonal[2], open_orthogonal[3])
    values = values.at[4:].set(jnp.where(row_open & col_open, values[4:], INF))
    return targets, values


def _descend(distance: jax.Array, cell: jax.Array, steps: int) -> jax.Array:
    """The cell reached by ``steps`` moves to the lowest neighbour, stopping at a local minimum."""

    def body(_, current):
        targets, values = _neighbourhood(distance, current)
        best = jnp.argmin(values)
        height, width = distance.shape
        inside = (current[0] >= 0) & (current[0] < height) & (current[1] >= 0) & (current[1] < width)
        here = jnp.where(inside, distance[jnp.clip(current[0], 0, height - 1), jnp.clip(current[1], 0, width - 1)], INF)
        return jnp.where(values[best] < here, targets[best], current)

    return lax.fori_loop(0, steps, body, jnp.asarray(cell, jnp.int32))


def descent_target(distance, cell, lookahead_cells: int, cell_size) -> jax.Array:
    """The (x, y) metres of the centre of the cell reached from ``cell`` (int32[2], row, col) by
    ``lookahead_cells`` (static) steps to the neighbour of lowest distance (paper Sec. 4.2), stopping
    early at a local minimum (the goal). Diagonal steps obey the no-corner-cutting rule. From
    a cell of +inf distance (e.g. an agent standing on an inflated cell of a built map) the
    first step goes to the lowest reachable neighbour, if any, which gets the agent back on
    the field.
    """
    distance = jnp.asarray(distance, jnp.float32)
    reached = _descend(distance, jnp.asarray(cell, jnp.int32), int(lookahead_cells))
    return (reached[::-1].astype(jnp.float32) + 0.5) * jnp.asarray(cell_size, jnp.float32)


def _forward_is_clear(distance: jax.Array, position: jax.Array, angles: jax.Array, world) -> jax.Array:
    """bool[K]: whether a FORWARD step along each angle stays on cells of finite distance
    (the swept segment sampled every half cell; off the grid is not clear)."""
    height, width = distance.shape
    samples = max(2, math.ceil(world.forward_step / (0.5 * world.cell_size)) + 1)
    fractions = jnp.linspace(0.0, 1.0, samples, dtype=jnp.float32)
    direction = jnp.stack([jnp.cos(angles), jnp.sin(angles)], axis=-1)  # [K, 2]
    points = position + (jnp.float32(world.forward_step) * fractions)[None, :, None] * direction[:, None, :]
    cells = jnp.floor(points[..., ::-1] / jnp.float32(world.cell_size)).astype(jnp.int32)
    inside = (cells[..., 0] >= 0) & (cells[..., 0] < height) & (cells[..., 1] >= 0) & (cells[..., 1] < width)
    values = distance[jnp.clip(cells[..., 0], 0, height - 1), jnp.clip(cells[..., 1], 0, width - 1)]
    return jnp.all(inside & jnp.isfinite(values), axis=-1)


def _wrap_angle(angle):
    """Into [-pi, pi)."""
    return jnp.mod(angle + math.pi, 2.0 * math.pi) - math.pi


def navigation_action(distance, position, body_heading, core_config, obstacles=None) -> jax.Array:
    """The deterministic path-following controller (``PlannerConfig``; ref), int32 navigation action.

    distance: float32[H, W] metres to the goal (a ``distance_field``); position: float32[2]
    (x, y) metres; body_heading: int32 heading index.

    The path direction points from the agent to ``descent_target`` of its cell
    (``core_config.planner.lookahead_cells`` steps). As in the reference, the agent goes
    FORWARD when that direction is within ``forward_tolerance_degrees`` of the body heading
    and otherwise turns toward it (the shorter way; exactly behind turns right).

    Moves do not slide, so a FORWARD that leaves the navigable set would repeat forever. The
    controller therefore only steps along headings whose FORWARD segment stays on cells of
    finite distance: it aims at the clear heading nearest to the path direction (the current
    heading on ties), and FORWARD is taken only along a clear heading. Because that choice
    depends on the position alone, turning cannot oscillate between two blocked headings in a
    narrow door. Only with no clear heading at all does it fall back to the reference rule.

    When no step lowers the distance the agent is on the goal (distance 0) or cut off (+inf
    here and at every usable neighbour: no path). Both return TURN_LEFT, which never collides
    and, on a built map, sweeps the sensors over new ground.

    obstacles: optional bool[H, W] of the obstacles the agent knows (the ground truth for the
    oracle, the occupied cells of the built map for the planners). A position is continuous,
    so a FORWARD that stays on cells of finite distance can still graze a wall from the edge
    of its cell; with ``obstacles`` a heading is clear only if the exact swept-disc test of
    the kinematics passes too.
    """
    world = core_config.world
    planner = core_config.planner
    heading_count = world.heading_count
    step_angle = math.radians(world.heading_step_degrees)
    distance = jnp.asarray(distance, jnp.float32)
    position = jnp.asarray(position, jnp.float32)
    body_heading = jnp.mod(jnp.asarray(body_heading, jnp.int32), heading_count)
    cell_size = jnp.float32(world.cell_size)
    cell = jnp.floor(position[::-1] / cell_size).astype(jnp.int32)
    reached = _descend(distance, cell, planner.lookahead_cells)
    stuck = jnp.all(reached == cell)
    target = (reached[::-1].astype(jnp.float32) + 0.5) * cell_size
    delta = target - position
    path_angle = jnp.arctan2(delta[1], delta[0])

    headings = jnp.arange(heading_count, dtype=jnp.int32)
    heading_angles = headings.astype(jnp.float32) * jnp.float32(step_angle)
    gaps = jnp.abs(_wrap_angle(path_angle - heading_angles))
    clear = _forward_is_clear(distance, position, heading_angles, world)
    if obstacles is not None:
        ends = position + jnp.float32(world.forward_step) * jnp.stack(
            [jnp.cos(heading_angles), jnp.sin(heading_angles)], axis=-1)
        clear = clear & jax.vmap(lambda end: is_clear_segment(obstacles, position, end, world))(ends)
    # Nearest clear heading; the tiny bonus makes the current heading win ties.
    score = jnp.where(clear, gaps, INF) - jnp.where(headings == body_heading, 1e-4, 0.0)
    best_clear = jnp.argmin(score)
    # Any clear heading beats the reference rule: FORWARD into a wall would repeat forever.
    use_clear = jnp.any(clear)
    tolerance = math.radians(planner.forward_tolerance_degrees)

    # The reference rule, toward the path itself.
    body_angle = body_heading.astype(jnp.float32) * jnp.float32(step_angle)
    difference = _wrap_angle(path_angle - body_angle)
    reference = jnp.where(
        jnp.abs(difference) <= tolerance, FORWARD, jnp.where(difference >= 0.0, TURN_LEFT, TURN_RIGHT)
    )
    # Toward the chosen clear heading: FORWARD once facing it, else the shorter turn.
    turns = jnp.mod(best_clear - body_heading, heading_count)
    toward_clear = jnp.where(turns == 0, FORWARD, jnp.where(turns * 2 < heading_count, TURN_LEFT, TURN_RIGHT))
    current_ok = clear[body_heading] & (jnp.abs(difference) <= tolerance)
    action = jnp.where(current_ok, FORWARD, jnp.where(use_clear, toward_clear, reference))
    return jnp.where(stuck, TURN_LEFT, action).astype(jnp.int32)
