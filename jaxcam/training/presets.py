"""Named starting points of ``python -m jaxcam.train --preset NAME``: a whole ``TrainConfig`` whose every field
can still be changed by the options after it.

``cpu``: EXPO on two CPU cores. Three training seeds in one process (on the CPU one after another), the
authors' camera reward (paper Eq. 1) and PPO rules on the houseexpo train bank, with a network and a step
small enough that training, the final evaluation included, ends within 30 minutes on two cores, and two
changes that made the short run learn: a 10x learning rate and a first policy that keeps the camera with the body
(``--learning-rate 2.5e-4 --initial-stay-probability None`` gives the authors' back). What was shrunk and
what each change measured: docs/design/ppo.md, "The CPU preset". Its comparison with the rule cameras on
200 houseexpo test episodes is ``python -m experiments.cpu_preset``.
"""

from __future__ import annotations

from jaxcam.agents.networks import ExpoConfig
from jaxcam.config import AgentConfig
from jaxcam.ppo import PPOConfig
from jaxcam.training.config import TRAINING_SCENARIO, TrainConfig, command_line

CPU_NUM_ENVS = 12  # per training seed: 3 seeds x 12 = the authors' 36 env-steps per step in all
CPU_NUM_STEPS = 64  # half the authors' rollout: twice the updates per frame (the short run's value needs them)
CPU_UPDATES = 60  # 60 x 12 x 64 = 46,080 frames per seed
CPU_LEARNING_RATE = 2.5e-3  # 10x the authors': at theirs the policy moved by a KL of 3e-4 per update

PRESETS: dict[str, TrainConfig] = {
    "cpu": TrainConfig(
        agent="occant+expo",
        scenario=TRAINING_SCENARIO,
        num_seeds=3,
        num_buckets=3,
        out="runs/expo-cpu",
        ppo=PPOConfig(num_envs=CPU_NUM_ENVS, num_steps=CPU_NUM_STEPS, learning_rate=CPU_LEARNING_RATE,
                      total_frames=CPU_UPDATES * CPU_NUM_ENVS * CPU_NUM_STEPS),
        # Measured at equal frames beside the authors' rate and start (experiments/results/expo_cpu.md): ten
        # times their learning rate, and the first policy near the fixed camera (P(motor still) = 0.9).
        network=ExpoConfig(hidden_size=64, map_channels=(8, 8, 8), map_features=64, initial_stay_probability=0.9),
        agents=AgentConfig(planner="incremental", planning_stride=2),
        log_every=4 * CPU_NUM_ENVS * CPU_NUM_STEPS,
        checkpoint_every=20 * CPU_NUM_ENVS * CPU_NUM_STEPS,
        eval_every=0,
        final_eval_families=("houseexpo",),
        final_eval_episodes=20,
        final_eval_seeds=(0,),
    ),
}


def preset(name: str) -> TrainConfig:
    """The config of preset ``name``; ValueError naming the presets there are."""
    if name not in PRESETS:
        raise ValueError(f"no preset {name!r}; the presets are: {', '.join(sorted(PRESETS))}")
    return PRESETS[name]


def shortest_command(config: TrainConfig) -> str:
    """The shortest command that trains ``config``: from the defaults, or from the preset it differs least from
    (``--preset NAME`` and the options that change it)."""
    commands = [command_line(config)] + [command_line(config, base, f"python -m jaxcam.train --preset {name}")
                                         for name, base in PRESETS.items()]
    return min(commands, key=len)
