"""Training throughput of EXPO + a planner: frames/s of whole PPO updates against the number of envs.

Usage::

    python -m benchmarks.train                                  # CPU: 16 and 64 envs, houseexpo train
    python -m benchmarks.train --batches 128 512 2048 8192      # on a GPU
    python -m benchmarks.train --batches 512 --devices 1 2 4 8  # scaling: 512 envs per device

A measured unit is what ``python -m jaxcam.train`` runs between two progress lines: a compiled
chunk of PPO updates (rollout of ``--num-steps`` steps of every env: planner, env, camera
network; then GAE and the epochs over minibatches). ``compile_seconds`` is the first chunk's
wall time (tracing, compilation and one run), the target being under 60 s; the rate is the
steady state of later chunks. ``rollout_share`` is the part of an update spent collecting the
rollout (the same rollout timed alone), so what remains is the learning. With ``--devices``,
each batch is the number of envs *per device* (the same config on more devices runs more envs,
split by ``jaxcam.distributed``) and ``scaling_efficiency`` is the rate over the device count
times the one-device rate. With ``--num-seeds`` the training seeds run side by side in one program
(``python -m jaxcam.train --num-seeds``): ``num_envs`` is per seed, the rate counts the frames of
all seeds, and ``seed_cost`` is the time of an update against the one-seed update of the same call.
``--num-buckets 1 3`` trains on size-bucketed scene banks (``python -m jaxcam.train --num-buckets``)
beside the padded bank (1, measured first) in the same call; ``bucket_speedup`` is the rate over
the padded bank's at the same envs. ``--networks authors cpu`` measures the authors' camera network
(``ExpoConfig``'s defaults) and the CPU preset's smaller one (``python -m jaxcam.train --preset cpu``) in the
same call; ``network_speedup`` is a row's rate over the first network's with the same envs, buckets,
planner and seeds, and ``1 - rollout_share`` the learning's share of an update.
Appends to ``benchmarks/results/train.md`` and ``train.jsonl``.
"""

from __future__ import annotations

import argparse
import dataclasses

import jax

from benchmarks import env as env_benchmark
from benchmarks.harness import ResultWriter, device_memory_bytes, keeping_rows, time_compiled, time_training_chunks
from jaxcam import geodesic
from jaxcam.agents.networks import ExpoConfig
from jaxcam.ppo import PPOConfig, make_trainer, seed_slice
from jaxcam.training import INFO_KEYS, TrainConfig, build, chunk_runner, initial_runner_state, place
from jaxcam.training.presets import preset

COLUMNS = ["benchmark", "variant", "num_envs", "devices", "grid", "steps_per_second", "us_per_env_step",
           "compile_seconds", "rollout_share", "scaling_efficiency", "num_seeds", "seed_cost", "num_buckets",
           "bucket_speedup", "planner_speedup", "network_speedup", "device_memory_mb"]
# The camera networks --networks names: the authors' (the default) and the CPU preset's.
NETWORKS = {"authors": ExpoConfig(), "cpu": preset("cpu").network}


def with_epochs(setup, unroll_epochs: bool | None):
    """``setup`` with PPO's epochs unrolled or scanned as asked (None: the trainer's own
    choice by backend), to measure the choice ``jaxcam.ppo`` makes (scanned on a GPU)."""
    if unroll_epochs is None or unroll_epochs == setup.trainer.unroll_epochs:
        return setup
    trainer = make_trainer(setup.trainer.config, setup.env, setup.trainer.env_params, setup.network,
                           info_keys=INFO_KEYS, unroll_epochs=unroll_epochs)
    changed = dataclasses.replace(setup, trainer=trainer)
    changed.run_chunk = chunk_runner(changed)
    return changed


def bench(writer, config: TrainConfig, updates_per_chunk: int, repeats: int, single_device_rate=None,
          unroll_epochs: bool | None = None, one_seed_update_seconds=None, padded_rate=None,
          reference_rate=None, network_rates=None) -> tuple[float, float]:
    """Measure one config; (frames/s, seconds per update). ``network_rates``: the first network's rate per
    (envs, buckets, planner, seeds), filled by the first network's rows and read by the others'."""
    setup = with_epochs(build(config), unroll_epochs)
    trainer = setup.trainer
    runner_state = place(setup, initial_runner_state(setup, config))  # seed axis first
    devices = setup.mesh.devices.size
    runner_state, compile_seconds, seconds = time_training_chunks(setup.run_chunk, runner_state, updates_per_chunk,
                                                                  repeats)
    rollout_seconds = 0.0
    if devices == 1 and config.num_seeds == 1:  # the rollout alone, to split the update's time (not sharded)
        _, rollout_seconds = time_compiled(trainer.collect, (seed_slice(runner_state, 0),), minimum_seconds=0.5,
                                           minimum_calls=2)
    rate = trainer.config.batch_size * config.num_seeds / seconds
    memory = device_memory_bytes()
    banks = setup.env_params if isinstance(setup.env_params, tuple) else (setup.env_params,)
    shapes = " + ".join("x".join(str(n) for n in bank.scenes.shape) for bank in banks)
    grid = f"{shapes} {config.family}/{config.split}"
    epochs = "unrolled" if trainer.unroll_epochs else "scanned"
    agents, network = config.agents, config.network
    convs = "/".join(map(str, network.map_channels))
    variant = (f"{config.agent} ({agents.planner} planner, planning stride {agents.planning_stride}, "
               f"{geodesic.sweep_layout().label()}), {config.ppo.num_steps}-step rollouts, epochs {epochs}, GRU "
               f"{network.hidden_size}, map convs {convs}, FC {network.map_features}")
    same = (config.ppo.num_envs, config.num_buckets, agents.planner, agents.planning_stride, config.num_seeds)
    network_speedup = None
    if network_rates is not None:
        network_speedup = rate / network_rates[same] if same in network_rates else None
        network_rates.setdefault(same, rate)
    writer.add(benchmark="train_update", variant=variant,
               num_envs=config.ppo.num_envs, devices=devices, grid=grid, steps_per_second=rate,
               us_per_env_step=1e6 / rate, compile_seconds=compile_seconds,
               rollout_share=min(1.0, rollout_seconds / seconds) if rollout_seconds else None,
               scaling_efficiency=None if single_device_rate is None else rate / (devices * single_device_rate),
               num_seeds=config.num_seeds,
               seed_cost=None if one_seed_update_seconds is None else seconds / one_seed_update_seconds,
               num_buckets=config.num_buckets, bucket_speedup=None if padded_rate is None else rate / padded_rate,
               planner_speedup=None if reference_rate is None else rate / reference_rate,
               network_speedup=network_speedup,
               device_memory_mb=None if memory is None else memory / 2**20)
    # Each row compiles programs of its own. Kept, they add up: on the CPU the eighth row of
    # `--networks authors cpu --num-buckets 1 3 --planners exact:1 incremental:2` died with LLVM's
    # "Unable to allocate section memory" with 23 GB free (presumably the kernel's map count).
    del setup, trainer, runner_state
    jax.clear_caches()
    return rate, seconds


def parse_planner(text: str) -> tuple[str, int]:
    """``"exact:1"`` -> ("exact", 1): an AgentConfig.planner and planning_stride."""
    agent_config = env_benchmark.parse_planner(text)
    return agent_config.planner, agent_config.planning_stride


def network_fields(network: ExpoConfig) -> dict:
    """The flat TrainConfig fields of a camera network's shape."""
    return {"hidden_size": network.hidden_size, "map_channels": network.map_channels,
            "map_features": network.map_features}


def training_config(arguments, num_envs: int, devices: int, **changes) -> TrainConfig:
    """The TrainConfig of one measured row (``changes``: more flat TrainConfig fields)."""
    batch = num_envs * arguments.num_steps
    return TrainConfig.flat(
        agent=arguments.agent, family=arguments.family, split=arguments.split,
        num_envs=num_envs, num_steps=arguments.num_steps, num_train_episodes=arguments.num_train_episodes,
        total_frames=batch * arguments.updates_per_chunk * (arguments.repeats + 2),
        log_every=batch * arguments.updates_per_chunk, eval_every=0, final_eval=False, progress=False,
        num_minibatches=min(PPOConfig.num_minibatches, num_envs), devices=devices, **changes).validate()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent", default="occant+expo")
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--split", default="train")
    parser.add_argument("--batches", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--num-steps", type=int, default=PPOConfig.num_steps, help="rollout length per update")
    parser.add_argument("--updates-per-chunk", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2, help="timed chunks after the compiling one")
    parser.add_argument("--unroll", choices=["auto", "yes", "no", "both"], default="auto",
                        help="PPO epochs unrolled or scanned (auto: unrolled on the CPU); both: measure each")
    parser.add_argument("--devices", type=int, nargs="+", default=[1],
                        help="device counts to measure; batches are then envs per device (default 1)")
    parser.add_argument("--num-seeds", type=int, nargs="+", default=[1],
                        help="training seeds side by side (one device); 1 is measured first as the baseline")
    parser.add_argument("--num-buckets", type=int, nargs="+", default=[1],
                        help="scene buckets (jaxcam.buckets) to train on, one device; 1 (the padded bank) first")
    parser.add_argument("--planners", nargs="+", default=None, metavar="PLANNER:STRIDE",
                        help="planners to train with, each as AgentConfig.planner:planning_stride (e.g. exact:1 "
                             "incremental:2); the first is the reference of planner_speedup (default: AgentConfig's)")
    parser.add_argument("--networks", nargs="+", default=["authors"], choices=sorted(NETWORKS),
                        help="camera networks to train (authors: ExpoConfig's defaults; cpu: the --preset cpu "
                             "network); the first is the reference of network_speedup")
    parser.add_argument("--num-train-episodes", type=int, default=32,
                        help="episode bank size (the step cost does not depend on it; sampling does)")
    arguments = parser.parse_args(argv)
    writer = ResultWriter("train", COLUMNS)
    writer.header()
    unroll_choices = {"auto": [None], "yes": [True], "no": [False], "both": [True, False]}[arguments.unroll]
    combinations = [(n, u) for n in arguments.batches for u in unroll_choices]
    planners = [parse_planner(text) for text in arguments.planners] if arguments.planners else [None]
    network_rates: dict = {}
    with keeping_rows(writer):
        for (num_envs, unroll), name in ((combination, name) for name in arguments.networks
                                         for combination in combinations):
            shape = network_fields(NETWORKS[name])
            if arguments.planners:  # each planner on one device, the first the reference of the others
                for num_buckets in arguments.num_buckets:
                    reference_rate = None
                    for planner, stride in planners:
                        one_seed_seconds = None  # the update of one seed, the reference of seed_cost
                        for num_seeds in sorted(set(arguments.num_seeds)):
                            config = training_config(arguments, num_envs, 1, planner=planner, planning_stride=stride,
                                                     num_buckets=num_buckets, num_seeds=num_seeds, **shape)
                            rate, seconds = bench(writer, config, arguments.updates_per_chunk, arguments.repeats, None,
                                                  unroll, one_seed_seconds if num_seeds > 1 else None,
                                                  reference_rate=reference_rate if num_seeds == 1 else None,
                                                  network_rates=network_rates)
                            if num_seeds == 1:
                                one_seed_seconds = seconds
                                reference_rate = rate if reference_rate is None else reference_rate
                continue
            per_device = num_envs
            single_device_rate = None
            for devices in arguments.devices:
                config = training_config(arguments, per_device * devices, devices, **shape)
                rate, update_seconds = bench(writer, config, arguments.updates_per_chunk, arguments.repeats,
                                             single_device_rate, unroll, network_rates=network_rates)
                if devices == 1:
                    single_device_rate = rate
                    for num_seeds in sorted(set(arguments.num_seeds) - {1}):
                        bench(writer, dataclasses.replace(config, num_seeds=num_seeds).validate(),
                              arguments.updates_per_chunk, arguments.repeats, None, unroll, update_seconds,
                              network_rates=network_rates)
                    for num_buckets in sorted(set(arguments.num_buckets) - {1}):
                        bench(writer, dataclasses.replace(config, num_buckets=num_buckets).validate(),
                              arguments.updates_per_chunk, arguments.repeats, None, unroll, padded_rate=rate,
                              network_rates=network_rates)
    markdown, _ = writer.write()
    print(f"written to {markdown}")


if __name__ == "__main__":
    main()
