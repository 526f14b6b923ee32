"""Scenes: plan loading (PNG/NPY/ASCII), HouseExpo splits, procedural houses, the device bank.

Families (the list: ``families.FAMILIES``; their grids and seeds: ``SceneConfig``):

- ``houseexpo(split, world)``: 100 real plans, 61 train / 18 test / 21 val (fixed hash of the id).
- ``procgen_split(split, num_scenes, world=world)``: procedural houses; train/val/test seeds are disjoint.
- ``procgen_split("test", num_scenes, family="transfer", world=world)``: open-plan houses, test only, whose
  layout statistics differ (``layout_statistics``).

A ``Scene`` lives on the host; ``make_bank`` (or ``bucket_by_size`` when sizes differ a lot)
pads scenes into a ``SceneBank`` on the device that environments index by scene id.
"""

from jaxcam.scenes.bank import Bucket, SceneBank, bank_shape, bucket_by_size, make_bank, padded_cell_count
from jaxcam.scenes.families import FAMILIES, PROCGEN_FAMILIES, SPLITS, TEST_ONLY_FAMILIES, check_family, splits_of
from jaxcam.scenes.houseexpo import HOUSEEXPO_SPLITS, houseexpo, houseexpo_ids, load_houseexpo_plan
from jaxcam.scenes.layout import layout_statistics, scene_statistics, summarize
from jaxcam.scenes.procedural import (
    HouseLayout,
    generate_houses,
    procgen,
    procgen_split,
    split_seeds,
)
from jaxcam.scenes.scene import Scene, downsample, from_ascii, load_plan

__all__ = [
    "FAMILIES",
    "HOUSEEXPO_SPLITS",
    "PROCGEN_FAMILIES",
    "SPLITS",
    "TEST_ONLY_FAMILIES",
    "Bucket",
    "HouseLayout",
    "Scene",
    "SceneBank",
    "bank_shape",
    "bucket_by_size",
    "check_family",
    "downsample",
    "from_ascii",
    "generate_houses",
    "houseexpo",
    "houseexpo_ids",
    "layout_statistics",
    "load_houseexpo_plan",
    "load_plan",
    "make_bank",
    "padded_cell_count",
    "procgen",
    "procgen_split",
    "scene_statistics",
    "splits_of",
    "split_seeds",
    "summarize",
]
