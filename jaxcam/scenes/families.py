"""The scene families and their splits: the one list every module checks names against.

- ``houseexpo``: 100 real HouseExpo plans, 61 train / 18 test / 21 val (a fixed hash of the plan id);
- ``procgen``: procedural houses (``ProcgenConfig()``), train / val / test seeds disjoint;
- ``transfer``: an open-plan procedural style (``ProcgenConfig.open_plan()``), test only: transfer
  without fine-tuning (the paper's Gibson);
- ``large``: the procgen style on a grid of four times the area, more rooms and clutter
  (``ProcgenConfig.large()``), test only: the harder test condition.

This module sits low (it needs only ``jaxcam.config``), so that ``episodes``, ``registry``, the CLIs
and the scene loaders all read the same list without importing one another.
"""

from __future__ import annotations

from jaxcam.config import SCENE_SPLITS, ProcgenConfig
from jaxcam.scenes.houseexpo import HOUSEEXPO_SPLITS

FAMILIES = ("houseexpo", "procgen", "transfer", "large")  # new families go last: seeds derive from the index
SPLITS = SCENE_SPLITS  # ("train", "val", "test")
PROCGEN_FAMILIES = {"procgen": ProcgenConfig(), "transfer": ProcgenConfig.open_plan(), "large": ProcgenConfig.large()}
TEST_ONLY_FAMILIES = ("transfer", "large")  # families with no train or val split


def splits_of(family: str) -> tuple[str, ...]:
    """The splits a family has (houseexpo also ``all``: every plan)."""
    if family == "houseexpo":
        return HOUSEEXPO_SPLITS
    return ("test",) if family in TEST_ONLY_FAMILIES else SPLITS


def check_family(family: str, split: str | None = None, *, family_option: str = "family",
                 split_option: str = "split") -> None:
    """ValueError naming the fix unless ``family`` is a scene family (and ``split`` one of its splits);
    the options name the arguments in the message (the CLIs: ``--family``, ``--split``)."""
    if family not in FAMILIES:
        raise ValueError(f"unknown {family_option} {family!r}; use one of {', '.join(FAMILIES)}")
    if split is not None and split not in splits_of(family):
        raise ValueError(f"the {family} family has no {split!r} split; use {split_option} "
                         f"{' or '.join(splits_of(family))}")
