"""Agents: a navigation policy paired with a camera policy (SPEC 8).

An agent is named ``"<navigation>+<camera>"``, e.g. ``occant+heuristic``: the planners
(``oracle``, ``fbe``, ``occant``) run inside ``PlannerCameraEnv`` and the rule-based cameras
(``fixed``, ``random``, ``swing``, ``heuristic``) act on its observation.
"""

from __future__ import annotations

from dataclasses import dataclass

from jaxcam.agents.cameras import CAMERA_POLICIES, CameraInput, CameraState, camera_action, initial_camera_state
from jaxcam.agents.planners import MAPPER_OF, NAVIGATION_POLICIES, PlannerState, plan
from jaxcam.agents.wrapper import PlannerCameraEnv, PlannerEnvState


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
        if navigation not in NAVIGATION_POLICIES:
            raise ValueError(f"unknown navigation policy {navigation!r} in agent {text!r}; use one of "
                             f"{', '.join(NAVIGATION_POLICIES)}")
        if camera not in CAMERA_POLICIES:
            raise ValueError(f"unknown camera policy {camera!r} in agent {text!r}; use one of "
                             f"{', '.join(CAMERA_POLICIES)}")
        return cls(navigation, camera)


__all__ = [
    "CAMERA_POLICIES",
    "MAPPER_OF",
    "NAVIGATION_POLICIES",
    "Agent",
    "CameraInput",
    "CameraState",
    "PlannerCameraEnv",
    "PlannerEnvState",
    "PlannerState",
    "camera_action",
    "initial_camera_state",
    "plan",
]
