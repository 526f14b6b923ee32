"""``python -m jaxcam.train``: train the EXPO camera policy with PPO on top of a planner, or an end-to-end agent.

The camera network (``jaxcam.agents.networks``) learns on ``PlannerCameraEnv`` (the planner
drives the body; the camera policy's only action is the camera's; reward = paper Eq. 1's camera
reward) with ``jaxcam.ppo``. Defaults: EXPO + occant on houseexpo train, 3-ON, 3.69 M frames,
the PPO settings of paper Suppl. E where the authors' code agrees (docs/design/ppo.md); sized for a
GPU (the README's CPU section has a run of minutes). Example::

    python -m jaxcam.train --agent occant+expo --total-frames 2000000 --num-envs 128 --seed 0 \\
        --out runs/expo-occant

An end-to-end agent (``ddppo+fixed``, ``multion+expo``, ...: ``jaxcam.agents.end_to_end``) is one
network on the MultiON env itself, trained on its variant's reward (the paper: 30 M frames)::

    python -m jaxcam.train --agent multion+expo --total-frames 30000000 --num-envs 256 --num-seeds 3 \\
        --out runs/multion-expo

The run directory gets ``config.json``, ``metrics.jsonl`` (one line per PPO update and per
evaluation), ``checkpoint.npz`` (the whole runner state; rerunning the same command resumes
exactly where it stopped), ``policy.npz`` (the camera weights, for ``python -m jaxcam.evaluate
--agents occant+expo --checkpoint DIR``), ``learning_curves.png`` and the final evaluation
tables on houseexpo test and on the transfer family (``final_<family>.md`` / ``.json``).
Ctrl-C or SIGTERM saves a checkpoint first; weights or a loss gone NaN stop the run at the last
finite checkpoint; a second process on the same directory is refused. What the run directory
guarantees is written in ``jaxcam.training.run_directory``.

This module is the entry point; the training stack is the package ``jaxcam.training`` (its
``__init__`` says which module does what), whose public names are also importable from here.
"""

from __future__ import annotations

import sys

from jaxcam.training import (
    RunDirectory,
    TrainConfig,
    TrainingFailed,
    build,
    final_evaluation,
    initial_runner_state,
    main,
    parse_arguments,
    train,
    write_seed_summary,
)

__all__ = ["RunDirectory", "TrainConfig", "TrainingFailed", "build", "final_evaluation", "initial_runner_state",
           "main", "parse_arguments", "train", "write_seed_summary"]

if __name__ == "__main__":
    sys.exit(main())
