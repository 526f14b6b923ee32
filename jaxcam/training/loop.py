"""``train(config)``: run, resume or finish a training run, chunk by chunk of PPO updates.

One code path for one seed or several: the runner state carries a leading seed axis (S = 1 for one
seed), every chunk yields records of each seed and their mean, and the run directory (``RunDirectory``)
puts them where its layout says. A chunk's result only becomes the run's state once its records are
on disk; checkpoints are of such states only, and only of states whose weights are all finite: a chunk
whose loss or weights went NaN or infinite stops the run at the last finite state, saved as the
checkpoint. A Ctrl-C or a SIGTERM saves the state reached and says so; a full disk is one line.
"""

from __future__ import annotations

import math
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxcam import distributed, progress
from jaxcam.training import signals
from jaxcam.training.config import TrainConfig
from jaxcam.training.evaluation import final_evaluation, periodic_evaluator, write_seed_summary
from jaxcam.training.monitoring import LEARNING_CURVES, TensorBoard, learning_curves
from jaxcam.training.run_directory import (
    FINISHED,
    RESUME,
    RunDirectory,
    TrainingFailed,
    is_disk_full,
    update_index,
)
from jaxcam.training.setup import build, initial_runner_state, place

LOSSES = ("total_loss", "value_loss", "policy_loss")  # a record whose loss is not finite stops the run


def train(config: TrainConfig, interrupt_after_chunks: int | None = None) -> dict:
    """Run, resume or finish training; returns a summary dict (``status``: "trained", "evaluated"
    when only the final evaluation was left, "complete" when nothing was). ``interrupt_after_chunks``
    is for tests: it raises KeyboardInterrupt after that many chunks, as a Ctrl-C would."""
    config.validate()
    run_dir = RunDirectory.of(config)
    start = time.perf_counter()
    with run_dir.locked(), signals.terminate_as_interrupt():
        try:
            plan = run_dir.prepare(config)  # before the slow setup: a mismatch or a damaged file is named at once
            if plan == FINISHED:
                return _finish(config, run_dir, start)
            return _train(config, run_dir, plan == RESUME, start, interrupt_after_chunks)
        except OSError as error:
            if is_disk_full(error):
                raise run_dir.disk_full(error) from None
            raise


def _train(config: TrainConfig, run_dir: RunDirectory, resume: bool, start: float,
           interrupt_after_chunks: int | None) -> dict:
    setup = build(config)
    ppo = setup.trainer.config
    if resume and run_dir.has_checkpoint:
        runner_state = run_dir.load(initial_runner_state(setup, config, shape_only=True))
    else:
        runner_state = initial_runner_state(setup, config)
    done_updates = update_index(runner_state)
    if resume:
        fresh = "" if run_dir.has_checkpoint else ": it stopped before its first checkpoint, its updates are redone"
        print(f"resuming {config.out} at update {done_updates} ({done_updates * ppo.batch_size:,} frames){fresh}",
              file=sys.stderr)
        for note in run_dir.repair_journals(done_updates):
            print(note, file=sys.stderr)
    else:
        run_dir.write_config(config)
    runner_state = place(setup, runner_state)
    if done_updates < ppo.num_updates:
        print(checkpoint_size_line(runner_state, config), file=sys.stderr)
    tensorboard = TensorBoard(run_dir.path)
    evaluator = periodic_evaluator(config, setup) if config.eval_every else None
    last_checkpoint = done_updates
    next_eval = (done_updates * ppo.batch_size // config.eval_every + 1) * config.eval_every if evaluator else None
    compile_seconds = None
    bar = progress.progress_bar(ppo.num_updates * ppo.batch_size, config.progress, "training", unit="frame",
                                initial=done_updates * ppo.batch_size, unit_scale=True)
    chunks = 0
    last_record: dict = {}
    try:
        if done_updates < ppo.num_updates:
            # Compiled ahead of the first chunk, so the bar can say so (and not sit at 0 %), and the chunk
            # records and the bar's rate measure training alone.
            compile_start = time.perf_counter()
            with progress.compiling(bar, "first chunk"):
                setup.run_chunk.compile(runner_state)
            compile_seconds = time.perf_counter() - compile_start
        # ``runner_state`` only ever holds a state whose every update (and due evaluation) is in
        # metrics.jsonl and whose weights are finite: a chunk's result stays in ``next_state`` until then.
        while done_updates < ppo.num_updates:
            count = min(setup.updates_per_chunk, ppo.num_updates - done_updates)
            chunk_start = time.perf_counter()
            next_state, metrics = setup.run_chunk(runner_state, count)
            jax.block_until_ready(next_state.update_index)
            seconds = time.perf_counter() - chunk_start
            records, seed_records = chunk_records(metrics, done_updates, count, ppo.batch_size, seconds)
            failure = divergence(records, next_state.params, config, done_updates, count, ppo.batch_size)
            if failure:
                _stop_diverged(failure, run_dir, runner_state, done_updates, last_checkpoint, ppo.batch_size, config)
            frames = (done_updates + count) * ppo.batch_size
            evaluation, seed_evaluations = None, [[] for _ in seed_records]
            if evaluator is not None and frames >= next_eval:
                stamp = {"update": done_updates + count, "frames": frames}
                # The first one compiles the evaluation too; the bar says what it waits for.
                with progress.waiting(bar, "evaluating on houseexpo val", hide_alarms=config.progress):
                    seed_scores = [evaluator(params) for params in seeds_of(next_state.params)]
                seed_evaluations = [[{**stamp, "eval": row}] for row in seed_scores]
                evaluation = {**stamp, "eval": {name: float(np.mean([row[name] for row in seed_scores]))
                                                for name in seed_scores[0]}}
            with signals.interrupts_held():
                run_dir.log(records + ([evaluation] if evaluation else []),
                            [rows + extra for rows, extra in zip(seed_records, seed_evaluations, strict=True)])
                runner_state, done_updates = next_state, done_updates + count
                if (done_updates - last_checkpoint) * ppo.batch_size >= config.checkpoint_every:
                    run_dir.save(runner_state, frames)
                    last_checkpoint = done_updates
            if evaluation is not None:
                next_eval += config.eval_every
                tensorboard.add(evaluation["eval"], frames, prefix="val")
            for record in records:
                tensorboard.add(record, record["frames"])
            last_record = records[-1]
            bar.update(count * ppo.batch_size)
            bar.set_postfix(fps=f"{last_record['frames_per_second']:,.0f}", ret=f"{last_record['episode_return']:.2f}",
                            success=f"{last_record['success']:.2f}", spl=f"{last_record['spl']:.2f}")
            chunks += 1
            if interrupt_after_chunks is not None and chunks >= interrupt_after_chunks:
                raise KeyboardInterrupt
        with signals.interrupts_held():
            run_dir.save(runner_state, done_updates * ppo.batch_size)
    except KeyboardInterrupt as interrupt:
        bar.close()  # before the message, which a progress bar would cut into
        # A chunk cut short is redone on resume; its records were not written.
        with signals.interrupts_held():
            if done_updates > (run_dir.checkpointed_update or 0):
                run_dir.save(runner_state, done_updates * ppo.batch_size)
        what = "terminated (SIGTERM)" if isinstance(interrupt, signals.Terminated) else "interrupted"
        saved = "metrics and checkpoint saved" if done_updates else "nothing to save yet (no update was done)"
        print(f"{what} at update {done_updates}: {saved} in {config.out}; rerun the same command to resume",
              file=sys.stderr)
        raise
    finally:
        bar.close()
        tensorboard.close()
    summary = {"status": "trained", "frames": done_updates * ppo.batch_size, "updates": done_updates,
               "seconds": time.perf_counter() - start, "compile_seconds": compile_seconds, "last": last_record}
    _draw_learning_curves(run_dir)
    if config.final_eval:
        results = [final_evaluation(seed_config, params, setup.mesh)
                   for seed_config, params in zip(config.seed_configs(), seeds_of(runner_state.params), strict=True)]
        # Several seeds: the run's own table is the mean over them; one seed: its table is the run's.
        summary["final"] = write_seed_summary(config) if run_dir.seed_directories else results[0]
    return summary


def _finish(config: TrainConfig, run_dir: RunDirectory, start: float) -> dict:
    """A run whose training is done: the journals checked against the checkpoint, the learning curves if
    they are missing, the final evaluation of the families each seed lacks; nothing more (no env, no
    trainer, no compilation)."""
    info = run_dir.checkpoint_info()
    for note in run_dir.repair_journals(info["update_index"]):
        print(note, file=sys.stderr)
    if not (run_dir.path / LEARNING_CURVES).exists():
        _draw_learning_curves(run_dir)
    summary = {"status": "complete", "frames": info["frames"], "updates": info["update_index"]}
    evaluated = False
    for seed_config, directory in zip(config.seed_configs(), run_dir.seed_runs, strict=True):
        families = directory.final_families_to_run(seed_config) if config.final_eval else ()
        if families:
            evaluated = True
            summary["final"] = final_evaluation(seed_config, directory.load_policy(seed_config),
                                                distributed.make_mesh(config.devices), families=families)
    if evaluated:
        summary["status"] = "evaluated"
        if run_dir.seed_directories:
            summary["final"] = write_seed_summary(config)
    summary["seconds"] = time.perf_counter() - start
    return summary


def _draw_learning_curves(run_dir: RunDirectory) -> None:
    learning_curves(run_dir.path, [directory.path for directory in run_dir.seed_directories],
                    [f"seed {seed}" for seed in run_dir.seeds])


def checkpoint_size_line(runner_state, config: TrainConfig) -> str:
    """What each checkpoint of the run will weigh (``checkpoint.npz`` holds the whole runner state, uncompressed:
    the weights, Adam's two moments, and every env's state with its map), and how often it is written."""
    def megabytes(tree) -> float:
        return sum(np.dtype(leaf.dtype).itemsize * np.size(leaf) for leaf in jax.tree_util.tree_leaves(tree)) / 1e6

    total, weights, envs = megabytes(runner_state), megabytes(runner_state.params), megabytes(runner_state.env_state)
    return (f"checkpoint: {total:,.1f} MB each (weights {weights:,.1f} MB, the optimiser's state "
            f"{megabytes(runner_state.opt_state):,.1f} MB, the {config.ppo.num_envs} envs' states and maps "
            f"{envs:,.1f} MB), written to {config.out} every {config.checkpoint_every:,} frames and at the end, "
            f"policy.npz {weights:,.1f} MB")


# -------------------------------------------------------------------------- records of a chunk
def seeds_of(tree) -> list:
    """Each seed's part of a pytree with a leading seed axis."""
    count = jax.tree_util.tree_leaves(tree)[0].shape[0]
    return [jax.tree_util.tree_map(lambda leaf, index=index: leaf[index], tree) for index in range(count)]


def chunk_records(metrics, first_update: int, count: int, batch_size: int, seconds: float):
    """(the run's records of a chunk: the mean over the seeds, each seed's records) from the chunk's
    metrics ``[count, seeds]``; for one seed the mean is that seed's numbers, bit for bit."""
    host = jax.tree_util.tree_map(np.asarray, metrics)
    num_seeds = next(iter(host.values())).shape[1]
    mean = {name: value.mean(axis=1) for name, value in host.items()}
    per_seed = [records_of({name: value[:, index] for name, value in host.items()}, first_update, count, batch_size,
                           seconds) for index in range(num_seeds)]
    return records_of(mean, first_update, count, batch_size, seconds), per_seed


def records_of(metrics, first_update: int, count: int, batch_size: int, seconds: float) -> list[dict]:
    """One record per update of a chunk's metrics (``[count]`` each)."""
    records = []
    for row in range(count):
        record = {name: float(value[row]) for name, value in metrics.items()}
        record["update"] = first_update + row + 1
        record["frames"] = record["update"] * batch_size
        record["frames_per_second"] = count * batch_size / seconds
        records.append(record)
    return records


# -------------------------------------------------------------------------- divergence
@jax.jit
def _finite_per_seed(params) -> jax.Array:
    """bool[seeds]: whether every weight of each seed is finite."""
    leaves = [jnp.isfinite(leaf).reshape(leaf.shape[0], -1).all(axis=1)
              for leaf in jax.tree_util.tree_leaves(params) if jnp.issubdtype(leaf.dtype, jnp.inexact)]
    return jnp.stack(leaves).all(axis=0)


def divergence(records, params, config: TrainConfig, done_updates: int, count: int, batch_size: int) -> str | None:
    """What went non-finite in a chunk (its records and the weights it ended with), in words; None if nothing."""
    for record in records:
        if not all(math.isfinite(record[name]) for name in LOSSES):
            return f"the loss became NaN at update {record['update']} (frame {record['frames']:,})"
    finite = np.asarray(_finite_per_seed(params))
    if finite.all():
        return None
    seeds = [seed for seed, ok in zip(config.seeds, finite, strict=True) if not ok]
    which = f" of seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"
    updates = f"update {done_updates + 1}" if count == 1 else f"updates {done_updates + 1}-{done_updates + count}"
    return (f"the weights{which} became NaN or infinite in {updates} (frames up to "
            f"{(done_updates + count) * batch_size:,})")


def _stop_diverged(failure: str, run_dir: RunDirectory, runner_state, done_updates: int, last_checkpoint: int,
                   batch_size: int, config: TrainConfig):
    """Stop at ``runner_state``, the last state with finite weights (its records are on disk): saved as the
    checkpoint if it is past the last one; ``TrainingFailed`` naming the checkpoint that is kept."""
    with signals.interrupts_held():
        if done_updates > last_checkpoint:
            run_dir.save(runner_state, done_updates * batch_size)
    if done_updates:
        kept = (f"training stopped; the last update with finite weights, update {done_updates}, is the checkpoint "
                f"kept in {config.out}")
    else:
        kept = f"training stopped before its first update was kept, so {config.out} holds no checkpoint"
    raise TrainingFailed(f"{failure}; {kept}; try a lower --learning-rate or --max-grad-norm (with --no-resume to "
                         "start over)")
