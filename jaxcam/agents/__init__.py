"""Agents: a navigation policy paired with a camera policy (paper Sec. 4.2 and 4.4).

An agent is named ``"<navigation>+<camera>"``, e.g. ``occant+heuristic``: the planners
(``oracle``, ``fbe``, ``occant``) run inside ``PlannerCameraEnv`` and the rule-based cameras
(``fixed``, ``random``, ``swing``, ``heuristic``) act on its observation. The learned camera
``expo`` (``jaxcam.agents.networks``) is trained by ``python -m jaxcam.train`` and loaded
from a run directory (``jaxcam.agents.learned``; ``load_agent(run_dir)`` as an ``AgentPolicy``).

``create("occant+heuristic", scenario)`` makes the env of any agent (``jaxcam.agents.factory``, Brax's
``envs.create``): the one place an agent's name becomes its env.
"""

from __future__ import annotations

from jaxcam.agents.agent import LEARNED_CAMERAS, PLANNER_CAMERAS, Agent
from jaxcam.agents.cameras import (
    CAMERA_POLICIES,
    CameraInput,
    CameraPolicy,
    CameraState,
    camera_action,
    initial_camera_state,
    rule_camera,
)
from jaxcam.agents.end_to_end import END_TO_END_CAMERAS, END_TO_END_NAVIGATION
from jaxcam.agents.factory import AgentPolicy, create, load_agent
from jaxcam.agents.planners import MAPPER_OF, NAVIGATION_POLICIES, PlannerState, plan
from jaxcam.agents.wrapper import PlannerCameraEnv, PlannerEnvState

__all__ = [
    "CAMERA_POLICIES",
    "END_TO_END_CAMERAS",
    "END_TO_END_NAVIGATION",
    "LEARNED_CAMERAS",
    "PLANNER_CAMERAS",
    "MAPPER_OF",
    "NAVIGATION_POLICIES",
    "Agent",
    "AgentPolicy",
    "CameraInput",
    "CameraPolicy",
    "CameraState",
    "PlannerCameraEnv",
    "PlannerEnvState",
    "PlannerState",
    "camera_action",
    "create",
    "initial_camera_state",
    "load_agent",
    "plan",
    "rule_camera",
]
