"""An agent's name, ``"<navigation>+<camera>"``, parsed: which planner or network drives the body, which camera.

``Agent.parse("occant+heuristic")`` names a planner agent with a rule camera, ``occant+expo`` one with the
learned camera, ``occant+four`` one with four fixed cameras, ``multion+expo`` an end-to-end agent; the parse
names what is unknown. ``jaxcam.agents.create`` makes the env an agent acts in.
"""

from __future__ import annotations

from dataclasses import dataclass

from jaxcam.agents.cameras import CAMERA_POLICIES
from jaxcam.agents.end_to_end import END_TO_END_CAMERAS, END_TO_END_NAVIGATION, FOUR_CAMERAS
from jaxcam.agents.planners import NAVIGATION_POLICIES
from jaxcam.config import PLANNER_FOUND_RULE

LEARNED_CAMERAS = ("expo",)
PLANNER_CAMERAS = CAMERA_POLICIES + (FOUR_CAMERAS,) + LEARNED_CAMERAS


@dataclass(frozen=True)
class Agent:
    navigation: str
    camera: str

    @property
    def name(self) -> str:
        return f"{self.navigation}+{self.camera}"

    @classmethod
    def parse(cls, text: str) -> Agent:
        """``"occant+heuristic"`` -> Agent; a ValueError names what is unknown."""
        navigation, _, camera = text.partition("+")
        camera = camera or "fixed"
        if navigation not in NAVIGATION_POLICIES + END_TO_END_NAVIGATION:
            raise ValueError(f"unknown navigation policy {navigation!r} in agent {text!r}; use one of "
                             f"{', '.join(NAVIGATION_POLICIES + END_TO_END_NAVIGATION)}")
        cameras = END_TO_END_CAMERAS if navigation in END_TO_END_NAVIGATION else PLANNER_CAMERAS
        if camera not in cameras:
            raise ValueError(f"unknown camera policy {camera!r} for {navigation} in agent {text!r}; use one of "
                             f"{', '.join(cameras)}")
        return cls(navigation, camera)

    @property
    def end_to_end(self) -> bool:
        """One learned network drives body and camera (ddppo, multion): no planner."""
        return self.navigation in END_TO_END_NAVIGATION

    @property
    def learned(self) -> bool:
        """Trained by python -m jaxcam.train (the EXPO camera on a planner, or any end-to-end agent)."""
        return self.end_to_end or self.camera in LEARNED_CAMERAS

    @property
    def four_cameras(self) -> bool:
        return self.camera == FOUR_CAMERAS

    @property
    def found_rule(self) -> str:
        """Who calls FOUND when no rule is asked for: the planner itself for planner agents
        (``config.PLANNER_FOUND_RULE``, the reference code's), the oracle for end-to-end ones."""
        return "oracle" if self.end_to_end else PLANNER_FOUND_RULE

    @property
    def rule_camera(self) -> str:
        """The rule camera a planner agent runs (``four``: each of its cameras is fixed to the body)."""
        return "fixed" if self.four_cameras else self.camera
