"""Where one training update spends its time: the top XLA operations of a ``jax.profiler`` trace.

Usage::

    python -m benchmarks.profile                                         # CPU: a small update
    python -m benchmarks.profile --num-envs 1024 --num-buckets 1 3 --top 25   # on a GPU

Builds the config ``python -m jaxcam.train`` would (``--agent``, ``--family``, ``--split``,
``--num-envs``, ``--num-steps``, ``--num-buckets``), runs one jitted PPO update to compile,
then traces the next one (``jax.profiler.trace`` with a Perfetto trace) and sums the time of
every XLA operation (events that name an ``hlo_op``; loops and branches, whose time is their
body's, are left out so nothing counts twice). Each operation is named by the innermost jaxcam
source line of the stack the compiled HLO keeps for it (its ``stack_frame_id``), so a fusion of
the planner's wavefront reads as ``geodesic.py:NNN``. The network's layers read as
``networks.py`` lines, PPO's loss and optimiser as ``ppo.py`` lines.
The rows are each operation's share of the traced operation time; ``by_source`` rows sum the
operations of one source line. Appends to ``benchmarks/results/profile.md`` and
``profile.jsonl``.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import tempfile
from pathlib import Path

import jax

from benchmarks.harness import ResultWriter, block, keeping_rows
from benchmarks.traffic import hlo_sources
from jaxcam.ppo import PPOConfig, seed_slice
from jaxcam.training import TrainConfig, build, initial_runner_state

COLUMNS = ["benchmark", "variant", "rank", "operation", "source", "milliseconds", "share"]
CONTROL_FLOW = ("while", "conditional", "call", "command_buffer")  # time of their bodies, counted there

def operation_times(trace_directory: Path) -> collections.Counter:
    """Microseconds per HLO operation in the newest Perfetto trace under ``trace_directory``."""
    files = sorted(trace_directory.glob("**/*.trace.json.gz"), key=lambda path: path.stat().st_mtime)
    if not files:
        raise RuntimeError(f"no Perfetto trace written under {trace_directory}")
    with gzip.open(files[-1]) as handle:
        trace = json.load(handle)
    events = trace["traceEvents"] if isinstance(trace, dict) else trace
    times = collections.Counter()
    for event in events:
        arguments = event.get("args") or {}
        operation = arguments.get("hlo_op")
        if event.get("ph") != "X" or not operation or operation.split(".")[0] in CONTROL_FLOW:
            continue
        times[operation] += float(event.get("dur", 0.0))
    return times


def profile(config: TrainConfig):
    """(operation times in microseconds, {operation: (op_name, source)}) of one traced update."""
    setup = build(config)
    runner_state = initial_runner_state(setup, config)  # seed axis first
    # The update jitted alone (not the chunk's scan): the trace and the HLO text name the same program,
    # the one training runs (one seed unbatched: jaxcam.training.setup.one_seed_program).
    if config.num_seeds == 1:
        runner_state = seed_slice(runner_state, 0)
    update = jax.jit(setup.trainer.pure_update if config.num_seeds == 1 else setup.trainer.pure_update_seeds)
    runner_state, _ = update(runner_state, setup.env_params)  # compiles
    block(runner_state)
    with tempfile.TemporaryDirectory() as directory:
        with jax.profiler.trace(directory, create_perfetto_trace=True):
            runner_state, _ = update(runner_state, setup.env_params)
            block(runner_state)
        times = operation_times(Path(directory))
    hlo = update.lower(runner_state, setup.env_params).compile().as_text()
    return times, hlo_sources(hlo)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent", default="occant+expo")
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--split", default="train")
    parser.add_argument("--num-scenes", type=int, default=0, help="first K scenes of the split (0: all)")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--num-steps", type=int, default=16, help="rollout length (the paper's: 128)")
    parser.add_argument("--num-buckets", type=int, nargs="+", default=[1], help="scene buckets, one profile each")
    parser.add_argument("--top", type=int, default=15, help="operations (and source lines) listed")
    arguments = parser.parse_args(argv)
    writer = ResultWriter("profile", COLUMNS)
    writer.header()
    with keeping_rows(writer):
        for num_buckets in arguments.num_buckets:
            batch = arguments.num_envs * arguments.num_steps
            config = TrainConfig.flat(
                agent=arguments.agent, family=arguments.family, split=arguments.split,
                num_scenes=arguments.num_scenes or None, num_envs=arguments.num_envs, num_steps=arguments.num_steps,
                num_buckets=num_buckets, num_train_episodes=32, total_frames=batch * 4, log_every=batch, eval_every=0,
                final_eval=False, progress=False,
                num_minibatches=min(PPOConfig.num_minibatches, arguments.num_envs)).validate()
            times, sources = profile(config)
            total = sum(times.values()) or 1.0
            variant = (f"{arguments.agent}, {arguments.num_envs} envs x {arguments.num_steps} steps, "
                       f"{num_buckets} bucket(s), {arguments.family}/{arguments.split}")
            for rank, (operation, microseconds) in enumerate(times.most_common(arguments.top), 1):
                op_name, where = sources.get(operation, ("", ""))
                source = f"{where} ({op_name.split('/')[-1]})" if where else op_name or "-"
                writer.add(benchmark="update_operations", variant=variant, rank=rank, operation=operation,
                           source=source, milliseconds=microseconds / 1e3, share=microseconds / total)
            by_source = collections.Counter()
            for operation, microseconds in times.items():
                by_source[sources.get(operation, ("", "unknown"))[1] or "unknown"] += microseconds
            for rank, (where, microseconds) in enumerate(by_source.most_common(arguments.top), 1):
                writer.add(benchmark="by_source", variant=variant, rank=rank, operation="-", source=where,
                           milliseconds=microseconds / 1e3, share=microseconds / total)
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
