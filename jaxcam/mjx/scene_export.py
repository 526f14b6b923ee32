"""A ``Scene`` as MJCF: wall cells merged into boxes, goals as capsules or boxes, materials.

``wall_boxes`` merges the obstacle cells greedily into rectangles: each row's runs of obstacle
cells are strips, and a strip that continues the same columns as an open rectangle of the row above
extends it downwards; every other open rectangle closes. The boxes cover the obstacle cells exactly
and do not overlap (tests/test_mjx.py checks both); a HouseExpo plan's few hundred thousand cells
become a few hundred boxes. The work is linear in the runs, and a scene that would need more than
``MjxConfig.max_boxes`` boxes (or has more than ``max_cells`` cells) is refused as soon as that is
known, never exported slowly.

``scene_mjcf`` writes the boxes (group 0) with a frame of four boxes around the grid (cells outside
the grid are obstacles, SPEC 12), the goals of an episode (group 1, no collision: objects do not
block motion, SPEC 3) as capsules or boxes, since ``mjx.ray`` skips cylinders, and at least one
material, without which ``mjx.ray`` fails. Walls stand from the floor to ``wall_height``, so a ray at
``camera_height`` meets exactly the cell faces that ``jaxcam.sensors.cast_rays`` meets.

Frames: MJCF x, y are the grid's x, y (cell (row i, col j) covers x in [j, j+1) * cell, y in
[i, i+1) * cell); z is up.
"""

from __future__ import annotations

import numpy as np

from jaxcam.config import MjxConfig, SensorConfig
from jaxcam.sensors import GOAL_COLORS

FRAME_THICKNESS = 1.0  # metres of the boxes around the grid (what is outside is obstacle)
WALL_RGBA = "0.80 0.75 0.63 1"
AGENT_GROUP, GOAL_GROUP, WALL_GROUP = 2, 1, 0


class ExportError(ValueError):
    """A scene that cannot be exported (too many cells or boxes), with the limit and the fix."""


def wall_boxes(occupancy, config: MjxConfig = MjxConfig()) -> np.ndarray:
    """int32[B, 4] (row, col, rows, cols): rectangles of obstacle cells covering ``occupancy`` exactly.

    occupancy: bool[H, W], True = obstacle. Raises ``ExportError`` past ``config.max_cells`` cells or
    ``config.max_boxes`` boxes.
    """
    occupancy = np.asarray(occupancy, dtype=bool)
    if occupancy.ndim != 2:
        raise ExportError(f"occupancy must be a 2-D grid [H, W], got shape {occupancy.shape}")
    if occupancy.size > config.max_cells:
        raise ExportError(f"the scene has {occupancy.size} cells, more than MjxConfig.max_cells = {config.max_cells}; "
                          "export a cropped scene (Scene.cropped) or raise max_cells")
    padded = np.zeros((occupancy.shape[0], occupancy.shape[1] + 2), np.int8)
    padded[:, 1:-1] = occupancy
    edges = np.diff(padded, axis=1)
    closed: list[tuple[int, int, int, int]] = []
    open_boxes: dict[tuple[int, int], list[int]] = {}  # (first col, end col) -> [first row, rows]
    for row in range(occupancy.shape[0]):
        starts = np.flatnonzero(edges[row] == 1)
        ends = np.flatnonzero(edges[row] == -1)
        continued: dict[tuple[int, int], list[int]] = {}
        for run in zip(starts.tolist(), ends.tolist(), strict=True):
            box = open_boxes.pop(run, None)
            if box is None:
                box = [row, 0]
            box[1] += 1
            continued[run] = box
        closed.extend((first_row, start, rows, end - start) for (start, end), (first_row, rows) in open_boxes.items())
        open_boxes = continued
        if len(closed) + len(open_boxes) > config.max_boxes:
            raise ExportError(f"the scene needs more than MjxConfig.max_boxes = {config.max_boxes} wall boxes "
                              f"(by row {row} of {occupancy.shape[0]}); raise max_boxes or export a simpler scene")
    closed.extend((first_row, start, rows, end - start) for (start, end), (first_row, rows) in open_boxes.items())
    return np.array(sorted(closed), np.int32).reshape(-1, 4)


def box_geometry(boxes, cell_size: float, wall_height: float) -> tuple[np.ndarray, np.ndarray]:
    """(centres float64[B, 3], half sizes float64[B, 3]) in metres of ``wall_boxes`` rows."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    row, col, rows, cols = boxes.T
    centres = np.stack([(col + cols / 2) * cell_size, (row + rows / 2) * cell_size,
                        np.full(row.shape, wall_height / 2)], axis=1)
    halves = np.stack([cols * cell_size / 2, rows * cell_size / 2, np.full(row.shape, wall_height / 2)], axis=1)
    return centres, halves


def frame_geometry(shape, cell_size: float, wall_height: float) -> tuple[np.ndarray, np.ndarray]:
    """The four boxes around a grid of ``shape`` cells (outside the grid is obstacle)."""
    height, width = shape[0] * cell_size, shape[1] * cell_size
    t = FRAME_THICKNESS
    z = wall_height / 2
    centres = np.array([[-t / 2, height / 2, z], [width + t / 2, height / 2, z],
                        [width / 2, -t / 2, z], [width / 2, height + t / 2, z]])
    halves = np.array([[t / 2, height / 2 + t, z], [t / 2, height / 2 + t, z],
                       [width / 2 + t, t / 2, z], [width / 2 + t, t / 2, z]])
    return centres, halves


def _vector(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def box_lines(centres, halves, name: str) -> list[str]:
    """MJCF wall geoms (group 0, colliding) of boxes with ``centres`` and half sizes ``halves`` [B, 3]."""
    return [f'    <geom name="{name}{i}" type="box" pos="{_vector(c)}" size="{_vector(h)}" material="wall" '
            f'group="{WALL_GROUP}" contype="1" conaffinity="1"/>' for i, (c, h) in enumerate(zip(centres, halves,
                                                                                                    strict=True))]


def goal_lines(goal_positions, goal_colors, sensor: SensorConfig, shape: str) -> list[str]:
    """MJCF geoms of goals at ``goal_positions`` float[N, 2] (x, y metres), colour indices ``goal_colors``."""
    lines = []
    radius, height = sensor.goal_radius, sensor.goal_height
    for i, (position, color) in enumerate(zip(np.asarray(goal_positions).reshape(-1, 2),
                                              np.asarray(goal_colors).reshape(-1), strict=True)):
        if shape == "capsule":
            size = f"{radius:.6g} {max(height / 2 - radius, 1e-3):.6g}"
        else:
            size = f"{radius:.6g} {radius:.6g} {height / 2:.6g}"
        lines.append(f'    <geom name="goal{i}" type="{shape}" pos="{_vector(position)} {height / 2:.6g}" '
                     f'size="{size}" material="goal_color{int(color)}" group="{GOAL_GROUP}" contype="0" '
                     'conaffinity="0"/>')
    return lines


def _materials() -> list[str]:
    lines = [f'    <material name="wall" rgba="{WALL_RGBA}"/>']
    for index, rgb in enumerate(GOAL_COLORS):
        lines.append(f'    <material name="goal_color{index}" rgba="{_vector(np.asarray(rgb) / 255.0)} 1"/>')
    return lines


def mjcf_document(wall_lines: list[str], extra_world: list[str] = (), extra: list[str] = (),
                  option: str = "", model_name: str = "jaxcam_scene") -> str:
    """An MJCF document with the materials, the wall geoms and whatever else the caller adds."""
    return "\n".join([f'<mujoco model="{model_name}">', *([option] if option else []), "  <asset>", *_materials(),
                      "  </asset>", "  <worldbody>", *wall_lines, *extra_world, "  </worldbody>", *extra,
                      "</mujoco>"]) + "\n"


def scene_mjcf(scene, goal_positions=None, goal_colors=None, *, sensor: SensorConfig = SensorConfig(),
               config: MjxConfig = MjxConfig()) -> str:
    """MJCF text of ``scene`` (a ``jaxcam.scenes.Scene``): merged wall boxes, the grid's frame, and the
    goals of an episode where given (``goal_positions`` float[N, 2] metres, e.g.
    ``kinematics.cell_centres(goal_cells, cell_size)``; ``goal_colors`` int[N] indices of GOAL_COLORS).
    Raises ``ExportError`` for a scene past ``config``'s limits."""
    boxes = wall_boxes(scene.occupancy, config)
    centres, halves = box_geometry(boxes, scene.cell_size, sensor.wall_height)
    frame_centres, frame_halves = frame_geometry(scene.shape, scene.cell_size, sensor.wall_height)
    goals = []
    if goal_positions is not None:
        colors = np.arange(len(goal_positions)) if goal_colors is None else goal_colors
        goals = goal_lines(goal_positions, colors, sensor, config.goal_shape)
    return mjcf_document(box_lines(centres, halves, "wall") + box_lines(frame_centres, frame_halves, "frame"),
                         goals, model_name=f"jaxcam_{scene.name}")
