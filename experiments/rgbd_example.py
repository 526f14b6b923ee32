"""Render docs/images/rgbd_example.png: one RGB-D frame of a small room with two goal cylinders.

Command::

    python -m experiments.rgbd_example

Left: the room from above with the depth-scan rays; then the default 64x64 RGB and depth
(z-depth, metres) and the same camera at 320x240.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from jaxcam.config import CoreConfig  # noqa: E402
from jaxcam.kinematics import Pose  # noqa: E402
from jaxcam.sensors import GOAL_COLOR_NAMES, GOAL_COLORS, depth_scan, object_visibility, render_rgbd, scan_angles  # noqa: E402

# One character = 0.25 m: '#' wall, '.' free.
PLAN = """
##########################
#...........#............#
#...........#............#
#...........#............#
#........................#
#........................#
#.......##...............#
#.......##...............#
#........................#
#...........#............#
#...........#............#
##########################
"""
BLOCK = 0.25
OUT = Path(__file__).resolve().parent.parent / "docs" / "images" / "rgbd_example.png"


def room(cell_size: float) -> np.ndarray:
    coarse = np.array([[c == "#" for c in line] for line in PLAN.strip().splitlines()])
    rows = round(coarse.shape[0] * BLOCK / cell_size)
    cols = round(coarse.shape[1] * BLOCK / cell_size)
    y, x = (np.indices((rows, cols)) + 0.5) * cell_size
    return coarse[np.minimum((y / BLOCK).astype(int), coarse.shape[0] - 1),
                  np.minimum((x / BLOCK).astype(int), coarse.shape[1] - 1)]


def main() -> None:
    config = CoreConfig()
    cell = config.world.cell_size
    occupancy = room(cell)
    pose = Pose.create([0.6, 1.2], body_heading=0, camera_heading=1)  # camera 30 deg left of the body
    goals = np.array([[1.8, 2.4], [4.8, 1.0]], np.float32)
    colors = np.array([GOAL_COLOR_NAMES.index("red"), GOAL_COLOR_NAMES.index("cyan")], np.int32)
    mask = np.ones(2, bool)
    rgb, depth = render_rgbd(occupancy, pose, goals, colors, mask, config)
    visible = np.asarray(object_visibility(occupancy, pose, goals, config))
    large = dataclasses.replace(config, sensor=dataclasses.replace(config.sensor, image_width=320, image_height=240))
    rgb_large, _ = render_rgbd(occupancy, pose, goals, colors, mask, large)
    scan = np.asarray(depth_scan(occupancy, pose, config))
    angles = np.asarray(scan_angles(pose.camera_heading, config.sensor, config.world))

    figure, axes = plt.subplots(1, 4, figsize=(18, 4.4), gridspec_kw={"width_ratios": [1.35, 1, 1, 1.33]})
    height, width = occupancy.shape
    axis = axes[0]
    axis.imshow(occupancy, cmap="gray_r", origin="lower", extent=(0, width * cell, 0, height * cell))
    x, y = np.asarray(pose.position)
    ends = np.stack([x + scan * np.cos(angles), y + scan * np.sin(angles)], -1)
    for end in ends[::4]:
        axis.plot([x, end[0]], [y, end[1]], color="orange", lw=0.6)
    axis.plot(ends[:, 0], ends[:, 1], ".", color="orange", ms=2)
    for goal, color, seen in zip(goals, colors, visible, strict=True):
        axis.add_patch(Circle(goal, config.sensor.goal_radius, color=GOAL_COLORS[color] / 255, ec="k"))
        axis.annotate(f"{GOAL_COLOR_NAMES[color]} ({'visible' if seen else 'hidden'})", goal + 0.2, fontsize=8)
    axis.plot(x, y, "ko", ms=6)
    axis.arrow(x, y, 0.35, 0.0, head_width=0.08, color="k")
    axis.set_title("top-down (x right, y up); depth scan rays", fontsize=9)
    axes[1].imshow(np.asarray(rgb), interpolation="nearest")
    axes[1].set_title("rgb 64x64 (default)", fontsize=9)
    image = axes[2].imshow(np.asarray(depth), cmap="viridis", interpolation="nearest",
                           vmin=config.sensor.min_depth, vmax=config.sensor.max_depth)
    axes[2].set_title("depth 64x64 (z-depth, m)", fontsize=9)
    figure.colorbar(image, ax=axes[2], fraction=0.046)
    axes[3].imshow(np.asarray(rgb_large))
    axes[3].set_title("rgb 320x240 (same camera)", fontsize=9)
    for axis in axes[1:]:
        axis.set_xticks([])
        axis.set_yticks([])
    figure.tight_layout()
    figure.savefig(OUT, dpi=90)
    print(f"goals visible: {visible.tolist()}; written to {OUT}")


if __name__ == "__main__":
    main()
