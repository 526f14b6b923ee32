"""The camera reward of paper Eq. 1 as the reference code computes it, scored on real rollouts.

The heuristic term measures the angle to a target point fixed before each step, so it rewards
turning toward theta* rather than telescoping to the same sum for every camera (the old form
ranked the fixed camera first). On houseexpo val episodes with the occant planner the camera
that follows theta* must earn the most, the fixed camera next, and the cameras that move
regardless of where the unexplored space lies (spin, random) the least.
"""

import jax
import jax.numpy as jnp

from jaxcam import episodes, evaluate
from jaxcam.agents import Agent, AgentPolicy, CameraPolicy, initial_camera_state
from jaxcam.config import AgentConfig
from jaxcam.scenario import ScenarioConfig

CAMERAS = ("fixed", "heuristic", "spin", "random")


def _switch_camera(agent_config: AgentConfig, heading_step_degrees: float) -> CameraPolicy:
    """All four rule cameras behind one traced index (its params), so the sweep compiles once."""
    policies = [evaluate.rule_camera(name, agent_config, heading_step_degrees) for name in CAMERAS]
    branches = [lambda observation, state, key, policy=policy: policy.act((), observation, state, key)
                for policy in policies]

    def act(index, observation, state, key):
        return jax.lax.switch(index, branches, observation, state, key)

    return CameraPolicy(initial_camera_state, act, jnp.int32(0))


def test_camera_returns_rank_heuristic_above_fixed_above_spin_and_random():
    episode_set = episodes.subset(evaluate.episode_set_for("houseexpo", "val", 3), 4)
    agent_config = AgentConfig()
    camera = _switch_camera(agent_config, 30.0)
    # 150 of the 500 steps keep the test short; the order is the same over whole episodes
    # (16 episodes x 500 steps, seed 0: heuristic 768, fixed 589, spin 25, random -101).
    agent = AgentPolicy(Agent.parse("occant+fixed"), camera, planner=agent_config)
    evaluator = evaluate.Evaluator(agent, ScenarioConfig(family="houseexpo", split="val"), episode_set, num_steps=150,
                                   progress=False)
    returns = {name: evaluator((0,), camera_params=jnp.int32(index))["camera_return"]
               for index, name in enumerate(CAMERAS)}
    assert returns["heuristic"] > returns["fixed"] > max(returns["spin"], returns["random"]), returns
