"""The scenario an agent is trained or scored in: scene family and split, goals, the goal rule, the body, the noise.

``ScenarioConfig`` is what ``python -m jaxcam.train`` and ``python -m jaxcam.evaluate`` share: both nest it
(its options are flat on both command lines: ``--family``, ``--split``, ``--num-goals``, ``--found-rule``,
``--embodiment``, ``--forward-noise``, ``--turn-noise-degrees``, ``--depth-noise``, ``--pose-noise``) and
validate it here, once. ``jaxcam.agents.create(agent, scenario)`` turns it and an agent's name into the env.

Its ``found_rule`` default, None, leaves the goal rule to the agent (``Agent.found_rule``: the planner agents call
FOUND themselves, ``config.PLANNER_FOUND_RULE``; the end-to-end ones get the oracle): the default of every table and
training run made by the CLIs and the experiments (``jaxcam.make`` keeps ``EpisodeConfig``'s own default).
``for_agent(agent)`` is the scenario with that rule written in.
"""

from __future__ import annotations

import dataclasses

from jaxcam.config import EMBODIMENTS, FOUND_RULES, _require
from jaxcam.scenes.families import check_family

# Option names of the noise fields on the command lines, each a field of the core config part
# ``registry.NOISE_FIELDS`` names.
NOISE_FIELDS = ("forward_noise", "turn_noise_degrees", "depth_noise", "pose_noise")


@dataclasses.dataclass(frozen=True)
class ScenarioConfig:
    """Where and under which rules an agent plays: the scenes, the goals, who calls FOUND, the body, the noise."""

    family: str = "houseexpo"
    """Scene family: houseexpo (real plans), procgen (procedural houses), transfer (open plan, test only) or
    large (bigger procedural houses, test only)."""
    split: str = "test"
    """Split of the family: train, val or test (transfer and large: test only)."""
    num_goals: int = 3
    """N of N-ON: 1, 2 or 3 goals per episode, found in order."""
    found_rule: str | None = None
    """Who calls FOUND: oracle (automatic within 1.5 m of the goal, the paper's text) or agent (the planner calls
    it: path to the seen goal under 0.4 m, planning failed or 5 collisions in a row; a call farther than 1.5 m
    fails the episode; the reference code); default: the agent's (agent for planner agents, oracle for end-to-end
    ones)."""
    embodiment: str = "grid"
    """The move step: grid (exact grid kinematics) or mjx (a MuJoCo-MJX base with a panning camera; needs
    pip install jaxcam[mjx]; the tables then report the camera motor's energy)."""
    forward_noise: float = 0.0
    """Actuation: std in metres of each FORWARD's length error (WorldConfig.forward_noise; 0: off)."""
    turn_noise_degrees: float = 0.0
    """Actuation: std in degrees of each step's heading error (WorldConfig.turn_noise_degrees; 0: off)."""
    depth_noise: float = 0.0
    """Std in metres of the noise on each depth reading (SensorConfig.depth_noise; 0: off)."""
    pose_noise: float = 0.0
    """Std in metres per axis of the mapper's position error (MapConfig.pose_noise; 0: off)."""

    def replace(self, **changes) -> ScenarioConfig:
        return dataclasses.replace(self, **changes)

    def for_agent(self, agent) -> ScenarioConfig:
        """This scenario with the goal rule decided: ``found_rule``, or the default of ``agent`` (an ``Agent``,
        or anything with an ``agent`` attribute such as an ``AgentPolicy``)."""
        if self.found_rule is not None:
            return self
        return self.replace(found_rule=getattr(agent, "agent", agent).found_rule)

    @property
    def noise(self) -> dict:
        """The noise fields that are on, as ``registry.make`` keywords."""
        return {name: getattr(self, name) for name in NOISE_FIELDS if getattr(self, name)}

    def validate(self) -> ScenarioConfig:
        """ValueError naming the option (``--num-goals``, ...) of the first field no env can use."""
        check_family(self.family, self.split, family_option="--family", split_option="--split")
        _require(self.num_goals in (1, 2, 3), f"--num-goals must be 1, 2 or 3, got {self.num_goals}")
        _require(self.found_rule in (None, *FOUND_RULES),
                 f"--found-rule must be one of {', '.join(FOUND_RULES)}, got {self.found_rule!r}")
        _require(self.embodiment in EMBODIMENTS,
                 f"--embodiment must be one of {', '.join(EMBODIMENTS)}, got {self.embodiment!r}")
        for name in NOISE_FIELDS:
            value = getattr(self, name)
            _require(value >= 0, f"--{name.replace('_', '-')} must be >= 0, got {value}; 0 turns it off")
        return self

    def options(self, always=()) -> str:
        """The command-line options that make this scenario's goal rule, body and noise, " --found-rule agent
        --pose-noise 0.08" (those at their defaults left out unless named in ``always``); family, split and goal
        count are the caller's to write."""
        default = ScenarioConfig()
        names = ("found_rule", "embodiment", *NOISE_FIELDS)
        return "".join(f" --{name.replace('_', '-')} {getattr(self, name)}" for name in names
                       if getattr(self, name) is not None
                       and (name in always or getattr(self, name) != getattr(default, name)))

    def describe(self) -> str:
        """"houseexpo/test, 3-ON" and, where they are not the defaults, the goal rule, the body and the noise."""
        words = [f"{self.family}/{self.split}, {self.num_goals}-ON"]
        if self.found_rule is not None:
            words.append(f"FOUND by the {self.found_rule} rule")
        if self.embodiment != "grid":
            words.append(f"{self.embodiment} body")
        words += [f"{name.replace('_', ' ')} {value:g}" for name, value in self.noise.items()]
        return ", ".join(words)
