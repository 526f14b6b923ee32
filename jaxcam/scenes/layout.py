"""Layout statistics of a scene bank, to show that scene families differ (host side, SciPy).

Grid proxies that apply to any family (HouseExpo included), per scene within its extent:

- ``navigable_share``: navigable cells / cells of the scene's grid.
- ``obstacle_share``: obstacle cells / cells.
- ``mean_clearance``: mean distance (m, cell centre to the nearest obstacle cell centre) over
  navigable cells: a room-size proxy (large open rooms score high).
- ``open_area_count``: connected regions of free cells at least
  ``SceneConfig.open_area_clearance`` (0.6 m) from any obstacle, of at least 0.1 m^2: a
  room-count proxy (doors and corridors narrower than 1.2 m separate open areas, wide openings
  merge them).
- ``mean_open_area``: navigable area (m^2) / open_area_count.

With a ``HouseLayout`` from the generator, its exact fields (room and door counts, mean room
area and door width, clutter share) are added.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage

from jaxcam.config import SceneConfig
from jaxcam.scenes.bank import SceneBank

_MIN_OPEN_AREA = 0.1  # m^2: smaller specks above the clearance threshold are not areas


def scene_statistics(
    occupancy, navigable, cell_size: float, scene_config: SceneConfig = SceneConfig()
) -> dict:
    """The grid proxies of one scene (bool[H, W] each); see the module docstring."""
    occupancy = np.asarray(occupancy, dtype=bool)
    navigable = np.asarray(navigable, dtype=bool)
    # Outside the grid is obstacle: a ring of obstacle around the scene.
    free = np.pad(~occupancy, 1, constant_values=False)
    clearance = ndimage.distance_transform_edt(free)[1:-1, 1:-1] * cell_size
    open_cells = clearance >= scene_config.open_area_clearance
    labels, count = ndimage.label(open_cells)
    sizes = np.bincount(labels.reshape(-1), minlength=count + 1)[1:]
    open_areas = int(np.sum(sizes * cell_size**2 >= _MIN_OPEN_AREA))
    navigable_area = float(navigable.sum()) * cell_size**2
    return {
        "navigable_share": float(navigable.mean()),
        "obstacle_share": float(occupancy.mean()),
        "mean_clearance": float(clearance[navigable].mean()) if navigable.any() else 0.0,
        "open_area_count": open_areas,
        "mean_open_area": navigable_area / max(open_areas, 1),
    }


def layout_statistics(bank: SceneBank, layout=None, scene_config: SceneConfig = SceneConfig()) -> dict:
    """dict of name -> float64[S]: the grid proxies of every scene of ``bank`` (cut to its
    extent), plus the exact ``HouseLayout`` fields when ``layout`` is given."""
    occupancy = np.asarray(bank.occupancy)
    navigable = np.asarray(bank.navigable)
    extent = np.asarray(bank.extent)
    rows = []
    for index in range(bank.num_scenes):
        height, width = extent[index]
        rows.append(
            scene_statistics(
                occupancy[index, :height, :width],
                navigable[index, :height, :width],
                bank.cell_size,
                scene_config,
            )
        )
    statistics = {name: np.array([row[name] for row in rows], dtype=np.float64) for name in rows[0]}
    if layout is not None:
        for field in dataclasses.fields(layout):
            name = field.name
            statistics[name] = np.asarray(getattr(layout, name), dtype=np.float64)
    return statistics


def summarize(statistics: dict) -> dict:
    """name -> (mean, standard deviation) over scenes."""
    return {name: (float(np.mean(values)), float(np.std(values))) for name, values in statistics.items()}
