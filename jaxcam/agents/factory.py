"""From an agent's name to the env it acts in (Brax's ``envs.create``), and to the policy it acts by.

``create("occant+heuristic", scenario)`` -> ``(env, params)``: the MultiON env the agent needs (the planner's
mapper, the four-camera rig, the RGB-D image and object map of an end-to-end network) under the scenario
(``jaxcam.scenario.ScenarioConfig``: family, split, goals, goal rule, body, noise), wrapped for the agent: a
planner agent in ``PlannerCameraEnv`` (its action is the camera's), an end-to-end agent in ``EndToEndEnv``.
``training=False`` (evaluation, pictures): one episode per env, no auto-reset, the camera reward for every
agent (so a camera return means the same for all); ``training=True``: auto-reset and the reward the agent
learns from (the camera reward on a planner, the variant's reward end to end). Evaluation, training,
``jaxcam.viz``, the benchmarks and the experiments all make an agent's env here.

``AgentPolicy`` is an agent ready to act: its name, its policy (a rule camera, or trained weights), the
planner's settings and the end-to-end network's; ``load_agent(run_dir)`` reads one from a training run, and
``jaxcam.evaluate.Evaluator`` and ``jaxcam.viz.record_episode`` take one (or a name, for a rule agent).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from jaxcam.agents.agent import Agent
from jaxcam.agents.cameras import CameraPolicy, rule_camera
from jaxcam.agents.end_to_end import EndToEndConfig, EndToEndEnv, env_config
from jaxcam.agents.learned import load_policy, saved_agent, saved_agent_config, saved_end_to_end_config, saved_field
from jaxcam.agents.planners import MAPPER_OF
from jaxcam.agents.wrapper import PlannerCameraEnv
from jaxcam.config import AgentConfig, CoreConfig, EpisodeConfig, MapConfig
from jaxcam.env import EnvConfig
from jaxcam.registry import make
from jaxcam.scenario import ScenarioConfig


@dataclasses.dataclass(frozen=True, eq=False)
class AgentPolicy:
    """An agent ready to act.

    ``agent``: its name parsed; ``policy``: what its camera (end to end: its whole body) acts by, a
    ``CameraPolicy`` whose ``params`` are the trained weights, or None for a rule camera (made for the env's
    heading step by ``camera``); ``planner``: the planner's settings (a trained camera is best scored with
    those it trained with); ``network``: an end-to-end network's (its image size shapes the env); ``label``:
    the name a table gives the row ("": the agent's name); ``num_goals``: the goal count a trained policy
    was trained for (None: any).
    """

    agent: Agent
    policy: CameraPolicy | None = None
    planner: AgentConfig = dataclasses.field(default_factory=AgentConfig)
    network: EndToEndConfig = dataclasses.field(default_factory=EndToEndConfig)
    label: str = ""
    num_goals: int | None = None

    @classmethod
    def of(cls, agent, planner: AgentConfig | None = None) -> AgentPolicy:
        """``agent`` (a name, an ``Agent`` or an ``AgentPolicy``) as an ``AgentPolicy``; a learned agent must
        come with its policy (``load_agent``). ``planner``: the planner's settings of a name or an Agent."""
        if isinstance(agent, AgentPolicy):
            return agent
        agent = Agent.parse(agent) if isinstance(agent, str) else agent
        if agent.learned:
            raise ValueError(f"{agent.name} is learned: pass its trained policy, jaxcam.agents.load_agent(RUN_DIR) "
                             "(python -m jaxcam.evaluate --checkpoint RUN_DIR), RUN_DIR made by python -m jaxcam.train")
        return cls(agent, planner=planner or AgentConfig())

    @property
    def name(self) -> str:
        return self.label or self.agent.name

    def camera(self, heading_step_degrees: float) -> CameraPolicy:
        """The policy the agent acts by: the trained one, or its rule camera at the world's heading step."""
        if self.policy is not None:
            return self.policy
        return rule_camera(self.agent.rule_camera, self.planner, heading_step_degrees)

    def check_scenario(self, scenario: ScenarioConfig) -> None:
        """ValueError if a trained policy is asked to play another goal count than it was trained for."""
        if self.num_goals is not None and scenario.num_goals != self.num_goals:
            raise ValueError(f"{self.name} was trained on {self.num_goals}-ON, not --num-goals {scenario.num_goals}; "
                             f"pass --num-goals {self.num_goals}, or the run directory of a {scenario.num_goals}-ON "
                             "training")


def load_agent(run_dir, greedy: bool = False) -> AgentPolicy:
    """The trained agent of a ``python -m jaxcam.train`` run directory (one seed's: ``OUT/seed-<s>`` of a
    several-seed run), with the planner and network settings it trained with; ``greedy``: it takes its most
    likely action instead of sampling. ValueError naming the fix for a directory that holds no such policy."""
    policy, saved = load_policy(run_dir, greedy=greedy)
    agent = Agent.parse(saved_agent(saved))
    return AgentPolicy(agent, policy, planner=saved_agent_config(saved), network=saved_end_to_end_config(saved),
                       label=f"{agent.name} ({Path(run_dir).name})", num_goals=saved_field(saved, "num_goals", 3))


def create(agent, scenario: ScenarioConfig | None = None, *, episode_set=None, num_episodes: int = 256, seed: int = 0,
           num_scenes: int | None = None, scenes=None, training: bool = False, step_budget: int | None = None,
           planner: AgentConfig | None = None, network: EndToEndConfig | None = None, observe_rgbd: bool = False,
           progress: bool = False, **overrides):
    """``(env, params)`` of ``agent`` (a name such as ``"occant+expo"``, an ``Agent`` or an ``AgentPolicy``)
    in ``scenario`` (default ``ScenarioConfig()``).

    Episodes: the saved ``episode_set`` (its goal count must be the scenario's), or ``num_episodes`` sampled
    from ``seed`` on the first ``num_scenes`` scenes of the split (or on ``scenes``, a bank of your own).
    ``training``: see the module docstring; ``step_budget``: the episodes' step budget (None: the world's
    500). ``planner`` / ``network``: the planner's and the end-to-end network's settings (None: the
    ``AgentPolicy``'s, or the defaults). ``observe_rgbd``: a planner agent's env renders the RGB-D image too
    (pictures). ``overrides``: fields of ``EnvConfig`` or ``EnvParams`` for ``jaxcam.make`` (e.g. the reward
    scales ``heuristic_scale=0.0``).
    """
    played = agent if isinstance(agent, AgentPolicy) else None
    agent = played.agent if played else (Agent.parse(agent) if isinstance(agent, str) else agent)
    planner = planner or (played.planner if played else AgentConfig())
    network = network or (played.network if played else EndToEndConfig())
    scenario = (scenario or ScenarioConfig()).validate().for_agent(agent)  # found_rule None: the agent's default
    if agent.end_to_end:
        config = env_config(agent.navigation, agent.camera, network, scenario.num_goals,
                            found_rule=scenario.found_rule, reward=None if training else "camera",
                            auto_reset=training)
    else:
        config = EnvConfig(core=CoreConfig(map=MapConfig(mapper=MAPPER_OF[agent.navigation])),
                           episode=EpisodeConfig(num_goals=scenario.num_goals, found_rule=scenario.found_rule),
                           auto_reset=training, reward="camera", observe_rgbd=observe_rgbd,
                           four_cameras=agent.four_cameras)
    if step_budget is not None:
        world = dataclasses.replace(config.core.world, step_budget=step_budget)
        config = config.replace(core=config.core.replace(world=world))
    env, params = make(family=scenario.family, split=scenario.split, num_scenes=num_scenes, episode_set=episode_set,
                       num_episodes=num_episodes, seed=seed, config=config, progress=progress,
                       embodiment=scenario.embodiment, scenes=scenes, **scenario.noise, **overrides)
    if agent.end_to_end:
        return EndToEndEnv(env, agent.camera), params
    return PlannerCameraEnv(env, agent.navigation, planner), params
