"""The training stack behind ``python -m jaxcam.train``, one job per module.

- ``config``: ``TrainConfig`` (it nests the PPO, network, agent and end-to-end configs; the options
  stay flat), its validation, reading the ``config.json`` of older runs (``saved_train_fields``), and the
  command line that trains a config (``command_line``);
- ``presets``: the named configs of ``--preset NAME`` (``cpu``: 3 seeds on two CPU cores in 30 minutes);
- ``setup``: what a config builds, cached per process: the env, the network, the ``ppo.Trainer``, the
  compiled chunk of updates (``build``, ``chunk_runner``) and the first runner state, seed axis first;
- ``lock``: one training process per run directory (``flock``; a dead holder's lock is taken over);
- ``journal``: ``metrics.jsonl``, appends that are whole or cut back off, torn and damaged lines found
  and restored from the checkpoint's copy;
- ``monitoring``: TensorBoard scalars and ``learning_curves.png``;
- ``run_directory``: ``RunDirectory``, the run's files and their guarantees (see its docstring);
- ``signals``: Ctrl-C and SIGTERM stop a run alike, held while the records and the checkpoint are written;
- ``evaluation``: the periodic val evaluation, the final test evaluations, the mean over training seeds;
- ``loop``: ``train``, the chunk loop and its records, the stop on non-finite weights, resume and finish;
- ``cli``: ``main``, the options, the exit statuses and the one-line errors.

Each module imports only modules above it in this list.
"""

from jaxcam.training.cli import main, parse_arguments
from jaxcam.training.config import TrainConfig, saved_train_fields, seed_directory_name
from jaxcam.training.evaluation import final_evaluation, write_seed_summary
from jaxcam.training.loop import train
from jaxcam.training.run_directory import RunDirectory, TrainingFailed
from jaxcam.training.setup import INFO_KEYS, build, chunk_runner, initial_runner_state, place, training_env

__all__ = ["INFO_KEYS", "RunDirectory", "TrainConfig", "TrainingFailed", "build", "chunk_runner", "final_evaluation",
           "initial_runner_state", "main", "parse_arguments", "place", "saved_train_fields", "seed_directory_name",
           "train", "training_env", "write_seed_summary"]
