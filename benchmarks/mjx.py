"""Throughput of the MJX embodiment against the grid one, in the same run.

Usage::

    python -m benchmarks.mjx                                  # CPU: 4 and 16 envs
    python -m benchmarks.mjx --batches 1024 4096 16384        # on a GPU

Both rows time the same full agent step as ``benchmarks.env`` (occant planner + heuristic camera,
auto-reset folded in) inside one jitted ``lax.scan`` over ``--steps`` steps, on the same scenes and
episodes; only the move step differs: the grid's exact kinematics or ``MjxConfig.substeps`` MJX
physics steps. The table reports env-steps/s, compile time, and the MJX rate as a share of the
grid's (``ratio_vs_grid``); each row records the machine's load average, since the CPU here is
shared. Appends to ``benchmarks/results/mjx.md`` and ``mjx.jsonl``.
"""

from __future__ import annotations

import argparse
import os

import jax

from benchmarks.harness import ResultWriter, device_memory_bytes, time_compiled
from jaxcam.agents import create, rule_camera
from jaxcam.scenario import ScenarioConfig

COLUMNS = ["benchmark", "embodiment", "num_envs", "grid", "steps_per_second", "us_per_env_step", "compile_seconds",
           "device_memory_mb", "ratio_vs_grid", "load_average"]


def build(embodiment: str, family: str, num_scenes: int, num_episodes: int):
    """occant's env (auto-reset, as in training) on ``num_episodes`` episodes sampled on the test scenes."""
    scenario = ScenarioConfig(family=family, split="test", embodiment=embodiment)
    return create("occant+heuristic", scenario, num_scenes=num_scenes, num_episodes=num_episodes, training=True)


def steps_per_second(wrapped, params, num_envs: int, steps: int) -> tuple[float, float]:
    """(env-steps/s, compile seconds) of ``steps`` agent steps of ``num_envs`` envs."""
    camera = rule_camera("heuristic", wrapped.agent_config, wrapped.config.core.world.heading_step_degrees)
    keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
    observation, state = jax.jit(jax.vmap(wrapped.reset, in_axes=(0, None)))(keys, params)
    camera_state = jax.vmap(lambda _: camera.init())(keys)

    def one_env(params, observation, state, camera_state, key):
        camera_key, env_key = jax.random.split(key)
        action, camera_state = camera.act(camera.params, observation, camera_state, camera_key)
        observation, state, reward, terminated, truncated, info = wrapped.step(env_key, state, action, params)
        return observation, state, camera_state, reward + info["spl"]

    @jax.jit
    def rollout(params, carry, key):
        def body(carry, step_key):
            observation, state, camera_state = carry
            observation, state, camera_state, value = jax.vmap(one_env, in_axes=(None, 0, 0, 0, 0))(
                params, observation, state, camera_state, jax.random.split(step_key, num_envs))
            return (observation, state, camera_state), value.mean()

        return jax.lax.scan(body, carry, jax.random.split(key, steps))

    compile_seconds, seconds = time_compiled(rollout, (params, (observation, state, camera_state),
                                                       jax.random.PRNGKey(1)), minimum_calls=2)
    return num_envs * steps / seconds, compile_seconds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="transfer", help="scene family (default transfer: 128x128 houses)")
    parser.add_argument("--num-scenes", type=int, default=4)
    parser.add_argument("--num-episodes", type=int, default=64)
    parser.add_argument("--batches", type=int, nargs="+", default=[4, 16])
    parser.add_argument("--steps", type=int, default=8)
    arguments = parser.parse_args(argv)
    writer = ResultWriter("mjx", COLUMNS)
    writer.header()
    setups = {name: build(name, arguments.family, arguments.num_scenes, arguments.num_episodes)
              for name in ("grid", "mjx")}
    grid = "x".join(str(n) for n in setups["grid"][1].scenes.shape) + f" {arguments.family}"
    for num_envs in arguments.batches:
        grid_rate = None
        for name, (wrapped, params) in setups.items():
            rate, compile_seconds = steps_per_second(wrapped, params, num_envs, arguments.steps)
            grid_rate = rate if name == "grid" else grid_rate
            memory = device_memory_bytes()
            writer.add(benchmark="agent_step", embodiment=name, num_envs=num_envs, grid=grid,
                       steps_per_second=rate, us_per_env_step=1e6 / rate, compile_seconds=compile_seconds,
                       device_memory_mb=None if memory is None else memory / 2**20, ratio_vs_grid=rate / grid_rate,
                       load_average=os.getloadavg()[0])
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
