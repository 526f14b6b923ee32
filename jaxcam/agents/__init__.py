"""Agents: a navigation policy paired with a camera policy (paper Sec. 4.2 and 4.4).

An agent is named ``"<navigation>+<camera>"``, e.g. ``occant+heuristic``: the planners
(``oracle``, ``fbe``, ``occant``) run inside ``PlannerCameraEnv`` and the rule-based cameras
(``fixed``, ``random``, ``swing``, ``heuristic``) act on its observation. The learned camera
``expo`` (``jaxcam.agents.networks``) is trained by ``python -m jaxcam.train`` and loaded
from a run directory (``jaxcam.agents.learned``).
"""

from __future__ import annotations

from dataclasses import dataclass

from jaxcam.agents.cameras import (
    CAMERA_POLICIES,
    CameraInput,
    CameraPolicy,
    CameraState,
    camera_action,
    initial_camera_state,
)
from jaxcam.agents.end_to_end import END_TO_END_CAMERAS, END_TO_END_NAVIGATION, FOUR_CAMERAS
from jaxcam.agents.planners import MAPPER_OF, NAVIGATION_POLICIES, PlannerState, plan
from jaxcam.agents.wrapper import PlannerCameraEnv, PlannerEnvState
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


__all__ = [
    "CAMERA_POLICIES",
    "END_TO_END_CAMERAS",
    "END_TO_END_NAVIGATION",
    "LEARNED_CAMERAS",
    "PLANNER_CAMERAS",
    "MAPPER_OF",
    "NAVIGATION_POLICIES",
    "Agent",
    "CameraInput",
    "CameraPolicy",
    "CameraState",
    "PlannerCameraEnv",
    "PlannerEnvState",
    "PlannerState",
    "camera_action",
    "initial_camera_state",
    "plan",
]
