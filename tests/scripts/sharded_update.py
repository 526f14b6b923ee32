"""Run by tests/test_distributed.py in a fresh process with 4 CPU devices (XLA_FLAGS set there).

Prints one JSON line of the parts named on the command line (default all): ``update``, the largest
parameter difference after one PPO update on 1 and on 4 devices with the same 8 envs and how many
devices the env state was spread on; ``evaluation``, an evaluation sweep's metrics and curves on 1 and
on 4 devices; ``bucketed``, how far a bucketed env stepped on each device's share
(``distributed.PerDeviceEnv``) is from the same envs on one device. Alone on the 2-core box the parts
took 128, 58 and 96 s (the bucketed part 154 s on 16 envs of 8 training plans; 8 envs of the two test
plans of tests/test_buckets.py order the envs across buckets and devices alike). The update and bucketed parts
together: 270 s, 180 s with LLVM's optimisation level 0 and the 4-device update started from the 1-device
initial state (tests/test_distributed.py sets both).
"""

import dataclasses
import json
import sys

import jax
import jax.numpy as jnp
import numpy as np

from jaxcam import buckets, distributed, evaluate
from jaxcam.agents import PlannerCameraEnv
from jaxcam.config import AgentConfig
from jaxcam.episodes import subset
from jaxcam.registry import make
from jaxcam.scenario import ScenarioConfig
from jaxcam.training import TrainConfig, build, initial_runner_state, place

CONFIG = TrainConfig.flat(family="procgen", split="train", num_scenes=4, num_train_episodes=8, num_envs=8,
                          num_steps=8, num_minibatches=2, update_epochs=1, total_frames=64, log_every=64,
                          eval_every=0, final_eval=False, hidden_size=16, map_channels=(8, 8, 8),
                          map_features=32, progress=False)


def one_update(devices: int, initial):
    """The parameters and loss after one update on ``devices`` from ``initial`` (the one-device setup's initial
    runner state, spread by ``place``: it is the update that is compared, and compiling the initial state again
    on 4 devices cost 10-13 s), and how many devices the env state was spread on."""
    setup = build(dataclasses.replace(CONFIG, devices=devices))
    state = place(setup, initial)  # seed axis first, the envs split along the second
    state, metrics = setup.run_chunk(state, 1)
    spread = len(jax.tree_util.tree_leaves(state.env_state)[0].sharding.device_set)
    parameters = [np.asarray(leaf) for leaf in jax.tree_util.tree_leaves(state.params)]
    return parameters, float(metrics["total_loss"][0, 0]), spread


def evaluation(devices: int):
    episode_set = subset(evaluate.episode_set_for("transfer", "test", 3), 8)
    mesh = distributed.make_mesh(devices)
    # The oracle ends its episodes within the budget, so every metric is taken.
    summary = evaluate.evaluate_agent("oracle+random", ScenarioConfig(family="transfer", split="test"), episode_set,
                                      seeds=(0,), num_steps=300, batch_size=8, progress=False, mesh=mesh)
    return {name: summary[name] for name in evaluate.METRICS}, summary["curves"]


def bucketed_steps(devices: int = 4, steps: int = 6):
    """The largest difference of the observations and rewards over ``steps`` steps of a 2-bucket env, on one
    device and on ``devices`` (each its share of each bucket), the same envs compared, and the devices the
    per-bucket states were spread on."""
    env, params = make(family="houseexpo", split="test", num_scenes=2, num_episodes=8, mapper="anticipated",
                       reward="camera")
    wrapped = PlannerCameraEnv(env, "occant", AgentConfig(planner="incremental", planning_stride=2))
    single, bucket_params = buckets.make_bucketed(wrapped, params, 2, 8, devices)
    mesh = distributed.make_mesh(devices)
    spread = distributed.PerDeviceEnv(single, mesh)
    order = spread.order()  # env i of the spread batch is env order[i] of the one-device batch
    keys = jax.random.split(jax.random.PRNGKey(3), 8)
    one = jax.jit(single.reset_batch)(keys, bucket_params)
    many = jax.jit(spread.reset_batch)(keys[order], distributed.replicate(bucket_params, mesh))
    difference = 0.0
    step_one, step_many = jax.jit(single.step_batch), jax.jit(spread.step_batch)
    for step in range(steps):
        actions = jnp.asarray(np.arange(8) % 3, jnp.int32)
        step_keys = jax.random.split(jax.random.PRNGKey(10 + step), 8)
        observation_one, state_one, reward_one, *_ = step_one(step_keys, one[1], actions, bucket_params)
        observation_many, state_many, reward_many, *_ = step_many(step_keys[order], many[1], actions[order],
                                                                  bucket_params)
        for a, b in zip(jax.tree_util.tree_leaves((observation_one, reward_one)),
                        jax.tree_util.tree_leaves((observation_many, reward_many)), strict=True):
            difference = max(difference, float(np.max(np.abs(np.asarray(a, np.float64)[order]
                                                              - np.asarray(b, np.float64)))))
        one, many = (observation_one, state_one), (observation_many, state_many)
    states_spread = len(jax.tree_util.tree_leaves(many[1])[0].sharding.device_set)
    return difference, states_spread


PARTS = ("update", "evaluation", "bucketed")


def main(parts=PARTS):
    report = {"devices": len(jax.devices())}
    if "update" in parts:
        one_device = dataclasses.replace(CONFIG, devices=1)
        initial = initial_runner_state(build(one_device), one_device)
        single, single_loss, _ = one_update(1, initial)
        sharded, sharded_loss, spread = one_update(4, initial)
        difference = max(float(np.max(np.abs(a - b))) for a, b in zip(single, sharded, strict=True))
        report |= {"spread": spread, "loss": [single_loss, sharded_loss], "parameter_difference": difference,
                   "parameter_scale": max(float(np.max(np.abs(a))) for a in single)}
    if "evaluation" in parts:
        metrics_one, curves_one = evaluation(1)
        metrics_four, curves_four = evaluation(4)
        report |= {"metrics": [metrics_one, metrics_four],
                   "curve_difference": {name: float(np.max(np.abs(np.subtract(curves_one[name], curves_four[name]))))
                                        for name in curves_one}}
    if "bucketed" in parts:
        report["bucketed_difference"], report["bucketed_spread"] = bucketed_steps()
    print(json.dumps(report))


if __name__ == "__main__":
    main(sys.argv[1:] or PARTS)
