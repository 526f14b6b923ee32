"""End-to-end training throughput: frames/s of whole PPO updates against the number of envs, with the
renderer's and the network's shares.

Usage::

    python -m benchmarks.end_to_end                                       # CPU: 4 and 16 envs
    python -m benchmarks.end_to_end --batches 256 1024 4096 --agent multion+expo   # one H100

A measured unit is what ``python -m jaxcam.train --agent ddppo+fixed`` (or any end-to-end agent)
runs between two progress lines: a compiled chunk of PPO updates (rollout of ``--num-steps``
steps of every env: the network's forward pass, the env step with its RGB-D render; then GAE and
the epochs over minibatches). Beside it, in the same run and on the same envs, each part is
timed alone and given as a share of the update's time per rollout step:

- ``rollout_share``: the rollout alone (``Trainer.collect``); the rest of the update is learning;
- ``env_share``: the vmapped env step alone (``EndToEndEnv.step``, fixed actions), render included;
- ``render_share``: the RGB-D render alone (``sensors.render_rgbd`` of every camera of every env);
- ``network_share``: the network's forward pass alone on one step's observations (as in the rollout);
- ``learning_share``: 1 - rollout_share (GAE, the epochs' forward and backward passes, Adam).

Appends to ``benchmarks/results/end_to_end.md`` and ``end_to_end.jsonl``.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from benchmarks.harness import ResultWriter, device_memory_bytes, time_compiled, time_training_chunks
from jaxcam import sensors
from jaxcam.kinematics import cell_centres
from jaxcam.ppo import PPOConfig, seed_slice
from jaxcam.training import TrainConfig, build, initial_runner_state

COLUMNS = ["benchmark", "variant", "num_envs", "grid", "image", "steps_per_second", "us_per_env_step",
           "compile_seconds", "rollout_share", "env_share", "render_share", "network_share", "learning_share",
           "device_memory_mb"]


def render_all(env, params, state):
    """The RGB-D image of every camera of one env (what the env's observation renders)."""
    core = env.config.core
    episode = state.episode_index
    occupancy = params.scenes.occupancy[params.episodes.scene_index[episode]]
    goals = cell_centres(params.episodes.goal_cells[episode], core.world.cell_size)
    remaining = jnp.arange(env.config.episode.num_goals) >= state.goal_index
    return [sensors.render_rgbd(occupancy, pose, goals, params.episodes.goal_colors[episode], remaining, core)
            for pose in env._camera_poses(state.pose)]


def bench(writer, config: TrainConfig, updates_per_chunk: int, repeats: int) -> None:
    setup = build(config)
    trainer, wrapped, params = setup.trainer, setup.env, setup.env_params
    runner_state = initial_runner_state(setup, config)
    runner_state, compile_seconds, update_seconds = time_training_chunks(setup.run_chunk, runner_state,
                                                                         updates_per_chunk, repeats)
    runner_state = seed_slice(runner_state, 0)  # one seed's state (seed axis first) for the parts timed alone
    step_seconds = update_seconds / config.ppo.num_steps  # per rollout step of all envs

    _, rollout_seconds = time_compiled(trainer.collect, (runner_state,), minimum_seconds=0.5, minimum_calls=2)
    num_envs = config.ppo.num_envs
    keys = jax.random.split(jax.random.PRNGKey(1), num_envs)
    actions = jnp.zeros((num_envs,) + tuple(wrapped.action_space(params).shape), jnp.int32)
    env_step = jax.jit(jax.vmap(wrapped.step, in_axes=(0, 0, 0, None)))
    _, env_seconds = time_compiled(env_step, (keys, runner_state.env_state, actions, params), minimum_seconds=0.5,
                                   minimum_calls=3)
    render = jax.jit(jax.vmap(lambda state, bank: render_all(wrapped.env, bank, state), in_axes=(0, None)))
    _, render_seconds = time_compiled(render, (runner_state.env_state.env, params), minimum_seconds=0.5,
                                      minimum_calls=3)
    forward = jax.jit(setup.network.apply)
    _, network_seconds = time_compiled(forward, (runner_state.params, runner_state.hidden, runner_state.observation,
                                                 runner_state.episode_start), minimum_seconds=0.5, minimum_calls=3)
    rate = trainer.config.batch_size / update_seconds
    memory = device_memory_bytes()
    rollout_share = min(1.0, rollout_seconds / update_seconds)
    sensor = wrapped.config.core.sensor
    views = len(wrapped.config.camera_offsets)
    writer.add(benchmark="end_to_end_update", variant=f"{config.agent}, {config.ppo.num_steps}-step rollouts",
               num_envs=num_envs, grid="x".join(str(n) for n in params.scenes.shape) + f" {config.family}",
               image=f"{views}x{sensor.image_height}x{sensor.image_width}", steps_per_second=rate,
               us_per_env_step=1e6 / rate, compile_seconds=compile_seconds, rollout_share=rollout_share,
               env_share=env_seconds / step_seconds, render_share=render_seconds / step_seconds,
               network_share=network_seconds / step_seconds, learning_share=1.0 - rollout_share,
               device_memory_mb=None if memory is None else memory / 2**20)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent", default="ddppo+fixed", help="an end-to-end agent (ddppo/multion + camera)")
    parser.add_argument("--family", default="procgen")
    parser.add_argument("--split", default="train")
    parser.add_argument("--num-scenes", type=int, default=16)
    parser.add_argument("--batches", type=int, nargs="+", default=[4, 16])
    parser.add_argument("--num-steps", type=int, default=PPOConfig.num_steps, help="rollout length per update")
    parser.add_argument("--image-size", type=int, default=None, help="RGB-D rows and columns (default 64)")
    parser.add_argument("--updates-per-chunk", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=2, help="timed chunks after the compiling one")
    parser.add_argument("--num-train-episodes", type=int, default=32)
    arguments = parser.parse_args(argv)
    writer = ResultWriter("end_to_end", COLUMNS)
    writer.header()
    for num_envs in arguments.batches:
        batch = num_envs * arguments.num_steps
        config = TrainConfig.flat(
            agent=arguments.agent, family=arguments.family, split=arguments.split, num_scenes=arguments.num_scenes,
            num_envs=num_envs, num_steps=arguments.num_steps, num_train_episodes=arguments.num_train_episodes,
            total_frames=batch * arguments.updates_per_chunk * (arguments.repeats + 2),
            log_every=batch * arguments.updates_per_chunk, eval_every=0, final_eval=False, progress=False,
            num_minibatches=min(PPOConfig.num_minibatches, num_envs), image_size=arguments.image_size)
        bench(writer, config.validate(), arguments.updates_per_chunk, arguments.repeats)
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
