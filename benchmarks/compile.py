"""What the first training chunk's compilation spends its time on (issue 27).

Usage::

    python -m benchmarks.compile                                         # CPU: the README's run, both planners
    python -m benchmarks.compile --num-buckets 1 3 --planners exact:1 incremental:2

For the config ``python -m jaxcam.train`` builds (``--agent``, ``--num-envs``, ``--num-steps``,
``--num-buckets``, the planner as ``AgentConfig.planner:planning_stride``), each of these is traced
and compiled on its own, timed apart (``trace_seconds``: jax to HLO; ``compile_seconds``: XLA):

- ``env step``: the vmapped env step alone (planner, env, heuristic, crop), one step;
- ``rollout``: ``Trainer.pure_collect``, the ``--num-steps`` scan of network + env step;
- ``update``: ``Trainer.pure_update``, the rollout, GAE and the epochs over minibatches (unrolled
  on the CPU, as the CPU's chunk runs): the first training chunk on the CPU is one such call;

``hlo_instructions`` counts the optimised module's instructions. The persistent compilation cache
(``jaxcam.compilation_cache``) is off here: the point is the cold compile. Appends to
``benchmarks/results/compile.md`` and ``compile.jsonl``.
"""

from __future__ import annotations

import argparse
import time

import jax

from benchmarks.harness import ResultWriter, keeping_rows
from benchmarks.train import parse_planner
from jaxcam.ppo import PPOConfig, seed_slice
from jaxcam.training import TrainConfig, build, initial_runner_state

COLUMNS = ["benchmark", "part", "variant", "num_envs", "num_steps", "num_buckets", "trace_seconds", "compile_seconds",
           "hlo_instructions"]


def timed_compile(function, arguments) -> tuple[float, float, int]:
    """(trace seconds, XLA compile seconds, instructions of the optimised module) of ``jax.jit(function)``."""
    start = time.perf_counter()
    lowered = jax.jit(function).lower(*arguments)
    traced = time.perf_counter()
    compiled = lowered.compile()
    done = time.perf_counter()
    instructions = sum(1 for line in compiled.as_text().splitlines() if " = " in line and line.startswith("  "))
    return traced - start, done - traced, instructions


def parts(setup, runner_state):
    """{part: (function, arguments)} of a training setup."""
    trainer, env, params = setup.trainer, setup.env, setup.env_params
    step_batch = env.step_batch if hasattr(env, "step_batch") else jax.vmap(env.step, in_axes=(0, 0, 0, None))
    keys = jax.random.split(jax.random.PRNGKey(0), setup.config.ppo.num_envs)
    actions = jax.numpy.zeros(setup.config.ppo.num_envs, jax.numpy.int32)
    return {
        "env step": (lambda keys, states, actions, params: step_batch(keys, states, actions, params),
                     (keys, runner_state.env_state, actions, params)),
        "rollout": (trainer.pure_collect, (runner_state, params)),
        "update (the CPU's first chunk)": (trainer.pure_update, (runner_state, params)),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent", default="occant+expo")
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--split", default="train")
    parser.add_argument("--num-envs", type=int, default=PPOConfig.num_envs)
    parser.add_argument("--num-steps", type=int, default=PPOConfig.num_steps)
    parser.add_argument("--num-buckets", type=int, nargs="+", default=[1])
    parser.add_argument("--planners", nargs="+", default=["exact:1", "incremental:2"], metavar="PLANNER:STRIDE")
    parser.add_argument("--parts", nargs="+", default=None, help="only these parts (default: all)")
    arguments = parser.parse_args(argv)
    writer = ResultWriter("compile", COLUMNS)
    writer.header()
    with keeping_rows(writer):
        for num_buckets in arguments.num_buckets:
            for text in arguments.planners:
                planner, stride = parse_planner(text)
                batch = arguments.num_envs * arguments.num_steps
                config = TrainConfig.flat(
                    agent=arguments.agent, family=arguments.family, split=arguments.split,
                    num_envs=arguments.num_envs, num_steps=arguments.num_steps, num_train_episodes=64,
                    total_frames=batch * 4, log_every=batch, eval_every=0, final_eval=False, progress=False,
                    num_buckets=num_buckets, planner=planner, planning_stride=stride).validate()
                setup = build(config)
                runner_state = seed_slice(initial_runner_state(setup, config), 0)  # one seed: the program train runs
                for name, (function, function_arguments) in parts(setup, runner_state).items():
                    if arguments.parts and not any(part in name for part in arguments.parts):
                        continue
                    trace_seconds, compile_seconds, instructions = timed_compile(function, function_arguments)
                    writer.add(benchmark="compile", part=name, variant=f"{arguments.agent}, {planner} planner, "
                               f"planning stride {stride}", num_envs=arguments.num_envs, num_steps=arguments.num_steps,
                               num_buckets=num_buckets, trace_seconds=trace_seconds, compile_seconds=compile_seconds,
                               hlo_instructions=instructions)
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
