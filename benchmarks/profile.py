"""Where one training update, or one env step, spends its time: the top XLA operations of a ``jax.profiler`` trace.

Usage::

    python -m benchmarks.profile                                         # CPU: a small update
    python -m benchmarks.profile --num-envs 1024 --num-buckets 1 3 --top 25   # on a GPU
    python -m benchmarks.profile --env-step --num-envs 256 --num-steps 8 --num-buckets 3   # the env step alone
    python -m benchmarks.profile --num-envs 36 --num-steps 128 --num-buckets 3 --network cpu   # the CPU preset's update

Builds the config ``python -m jaxcam.train`` would (``--agent``, ``--family``, ``--split``,
``--num-envs``, ``--num-steps``, ``--num-buckets``; ``--network``: the camera network, the authors' or the CPU
preset's, as in ``benchmarks.train``; ``--planner``), runs one jitted PPO update to compile,
then traces the next one (``jax.profiler.trace`` with a Perfetto trace) and sums the time of
every XLA operation (events that name an ``hlo_op``; loops and branches, whose time is their
body's, are left out so nothing counts twice). Each operation is named by the innermost jaxcam
source line of the stack the compiled HLO keeps for it (its ``stack_frame_id``), so a fusion of
the planner's wavefront reads as ``geodesic.py:NNN``. The network's layers read as
``networks.py`` lines, PPO's loss and optimiser as ``ppo.py`` lines.
The rows are each operation's share of the traced operation time; ``by_source`` rows sum the
operations of one source line.

``--env-step`` traces the step ``benchmarks.env`` times instead (occant planner + heuristic camera,
auto-reset; ``--planner``, default incremental:2), ``--num-steps`` steps in one ``lax.scan`` from the
states of a 24-step rollout, and adds ``by_part`` rows: each operation counted to the part of the step
its stack runs in (the outermost of the heuristic module, the planner, the depth scan, goal visibility,
the mapper, the observation crop and the move; else the innermost jaxcam file: the env's own
bookkeeping, the buckets' concatenation), whatever shared kernel (geodesic.py, grid.py) it calls.
Its milliseconds are per env-step (summed over the CPU's threads).

On a GPU, XLA runs the kernels between loops and branches from command buffers (CUDA graphs), and the trace
names each such kernel by its buffer, ``command_buffer_N``, with no source: they read as ``unknown``. To see
every kernel's source, profile with the buffers off (``XLA_FLAGS=--xla_gpu_enable_command_buffer=``), a
program that launches its kernels one by one and so runs a little differently. Appends to
``benchmarks/results/profile.md`` and ``profile.jsonl``.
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
from benchmarks.traffic import hlo_sources, hlo_stacks, innermost_source
from benchmarks.train import NETWORKS, network_fields, parse_planner
from jaxcam.ppo import PPOConfig, seed_slice
from jaxcam.training import TrainConfig, build, initial_runner_state

COLUMNS = ["benchmark", "variant", "rank", "operation", "source", "milliseconds", "share"]
# (file, function or None for any): the part of the env step an operation whose stack passes there belongs to; the
# outermost match on the stack names it (the planner's follower calls kinematics, the heuristic calls geodesic).
STEP_PARTS = (("heuristic.py", None, "heuristic module"), ("incremental.py", None, "planner"),
              ("planners.py", None, "planner"), ("sensors.py", "depth_scan", "depth scan"),
              ("sensors.py", "object_visibility", "goal visibility"),
              ("mapping.py", "network_crop", "observation crop"), ("mapping.py", None, "mapper + registration"),
              ("kinematics.py", None, "move (kinematics)"),
              ("embodiment.py", None, "move (kinematics)"))
# Loops and branches: the time of their bodies, counted there. (Not a GPU's command buffers: the kernels XLA runs
# from one are named by it in the trace, ``command_buffer_N``, so their time is counted under that name.)
CONTROL_FLOW = ("while", "conditional", "call")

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


def step_part(chain) -> str:
    """The part of the env step of an operation's stack (``hlo_stacks``, innermost first): ``STEP_PARTS``."""
    part = None
    for file_name, text in chain:
        name, function = Path(file_name).name, text.split(" ", 1)[-1]
        for part_file, part_function, label in STEP_PARTS:
            if name == part_file and (part_function is None or function.startswith(part_function)):
                part = label  # keep walking outward: the outermost match wins
                break
    return part or innermost_source(chain) or "unknown"


def profile_env_step(num_envs: int, num_buckets: int, num_steps: int, planner: str):
    """(operation times in microseconds, {operation: (op_name, stack)}) of ``num_steps`` traced env steps."""
    from benchmarks import env as env_benchmark
    from jaxcam.evaluate import rule_camera

    agents, params = env_benchmark.build("houseexpo", "train", None, 1000, (planner,))
    wrapped = agents[planner]
    camera = rule_camera("heuristic", wrapped.agent_config, wrapped.config.core.world.heading_step_degrees)
    env, bucket_params = env_benchmark.bucketed(wrapped, params, num_buckets, num_envs)
    step = env_benchmark.step_function(env, camera)
    carry = env_benchmark.initial_carry(env, camera, bucket_params, num_envs)
    carry, _ = jax.jit(env_benchmark.rollout_function(step, 24))(bucket_params, carry, jax.random.PRNGKey(1))
    traced = jax.jit(env_benchmark.rollout_function(step, num_steps), donate_argnums=(1,))
    compiled = traced.lower(bucket_params, carry, jax.random.PRNGKey(2)).compile()
    carry, _ = compiled(bucket_params, carry, jax.random.PRNGKey(2))
    block(carry)
    with tempfile.TemporaryDirectory() as directory:
        with jax.profiler.trace(directory, create_perfetto_trace=True):
            carry, _ = compiled(bucket_params, carry, jax.random.PRNGKey(3))
            block(carry)
        times = operation_times(Path(directory))
    scale = 1.0 / (num_envs * num_steps)  # microseconds per env-step
    return collections.Counter({name: value * scale for name, value in times.items()}), hlo_stacks(compiled.as_text())


def env_step_rows(writer, arguments) -> None:
    """The ``--env-step`` rows: the top operations, by source line and by part of the step."""
    for num_buckets in arguments.num_buckets:
        times, stacks = profile_env_step(arguments.num_envs, num_buckets, arguments.num_steps, arguments.planner)
        total = sum(times.values()) or 1.0
        variant = (f"env step (occant {arguments.planner} + heuristic camera), {arguments.num_envs} envs, "
                   f"{num_buckets} bucket(s), houseexpo/train; per env-step")
        sources = {name: innermost_source(chain) or "unknown" for name, (_, chain) in stacks.items()}
        groups = {"step_operations": times, "by_source": collections.Counter(), "by_part": collections.Counter()}
        for operation, microseconds in times.items():
            groups["by_source"][sources.get(operation, "unknown")] += microseconds
            groups["by_part"][step_part(stacks.get(operation, ("", []))[1])] += microseconds
        for benchmark, counter in groups.items():
            for rank, (name, microseconds) in enumerate(counter.most_common(arguments.top), 1):
                operation, source = (name, sources.get(name, "-")) if benchmark == "step_operations" else ("-", name)
                writer.add(benchmark=benchmark, variant=variant, rank=rank, operation=operation, source=source,
                           milliseconds=microseconds / 1e3, share=microseconds / total)


def update_rows(writer, arguments) -> None:
    """The rows of one traced training update per ``--num-buckets``: the top operations and by source line."""
    planner, planning_stride = parse_planner(arguments.planner)
    for num_buckets in arguments.num_buckets:
        batch = arguments.num_envs * arguments.num_steps
        config = TrainConfig.flat(
            **network_fields(NETWORKS[arguments.network]), planner=planner, planning_stride=planning_stride,
            agent=arguments.agent, family=arguments.family, split=arguments.split,
            num_scenes=arguments.num_scenes or None, num_envs=arguments.num_envs, num_steps=arguments.num_steps,
            num_buckets=num_buckets, num_train_episodes=32, total_frames=batch * 4, log_every=batch, eval_every=0,
            final_eval=False, progress=False,
            num_minibatches=min(PPOConfig.num_minibatches, arguments.num_envs)).validate()
        times, sources = profile(config)
        total = sum(times.values()) or 1.0
        variant = (f"{arguments.agent} ({arguments.network} network, planner {arguments.planner}), "
                   f"{arguments.num_envs} envs x {arguments.num_steps} steps, "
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
    parser.add_argument("--env-step", action="store_true",
                        help="trace the env step (occant planner + heuristic camera) instead of a training update")
    parser.add_argument("--planner", default="incremental:2", metavar="PLANNER:STRIDE",
                        help="the planner (benchmarks.env's --planners; default incremental:2)")
    parser.add_argument("--network", default="authors", choices=sorted(NETWORKS),
                        help="the update's camera network (benchmarks.train's --networks)")
    arguments = parser.parse_args(argv)
    writer = ResultWriter("profile", COLUMNS)
    writer.header()
    with keeping_rows(writer):
        (env_step_rows if arguments.env_step else update_rows)(writer, arguments)
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
