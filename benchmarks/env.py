"""Throughput of the full environment step: MultiON + occant planner + heuristic camera.

Usage::

    python -m benchmarks.env                                   # CPU: 16..256 envs + NumPy baseline
    python -m benchmarks.env --batches 1024 4096 16384 --no-baseline   # on a GPU

One step is everything an evaluation or a camera-training rollout pays for: the planner's
navigation action, the rule-based camera, the move, the depth scan, the anticipated mapper,
goal visibility, FOUND, both rewards, the heuristic module and the planner's wavefront
rounds, with auto-reset folded in. It is timed inside one jitted ``lax.scan`` over
``--steps`` steps. The baseline in the same run is ``benchmarks.numpy_baseline``, the same
step written with NumPy and SciPy one env at a time, over the same number of steps from the
episodes' start (its later steps cost more than its first: the map and its Dijkstra grow), timed
``--baseline-repeats`` times and reported as the median; the table reports the ratio.
Appends to ``benchmarks/results/env.md`` and ``env.jsonl``.

``--num-buckets 1 3`` times the same step on size-bucketed banks (``jaxcam.buckets``) beside
the padded one (1) in the same run: the envs are dealt to the buckets in proportion to their
episodes and each bucket steps on its own grid. ``cells_per_env`` is the mean grid an env
steps on; ``bytes_per_env_step`` is XLA's cost analysis of one compiled step (bytes accessed
divided by the envs), and ``bandwidth_bound_steps_per_second`` what a card moving
``--bandwidth`` bytes/s (default an H100's 3.35 TB/s) makes of it: the memory-bound ceiling
beside the measured rate. XLA's analysis counts a loop's body once and an in-place scatter
whole (``benchmarks/traffic.py``); ``traffic_per_env_step`` reads the compiled step (its state
updated in place, as in the rollout's scan) kernel by kernel instead, loops times their trip
counts, and ``traffic_bound_steps_per_second`` is the ceiling that makes.

``--planners exact:1 incremental:2`` (the default) times today's exact planner on the map's cells
beside the incremental one on the 2x coarser planning grid (``AgentConfig.planner``,
``planning_stride``).

``--sweep-kernels xla pallas`` times the step once per ``geodesic.SweepLayout.sweep_kernel`` in the same run: the
planner's sweep round as XLA loops over blocks of lines, or as two Pallas kernels that each run a grid's two sweeps
along its lines in one program (written for a GPU, where Triton compiles them; on a CPU Pallas interprets them,
slowly).

``--measured-chunks`` adds ``measured_traffic_per_env_step``: the skips' chunk loops (``geodesic.active_only``) have
no trip count XLA knows, so ``traffic_per_env_step`` counts each once; this traces the rollout once more with
``geodesic.recording_chunks`` and counts each loop at the mean chunks it ran over the ``--steps`` steps; those
means, per skip (its caller's line) and bucket (its carried array), go to ``benchmarks/results/chunks.md``.

``--devices 1 2`` times the step on one device and with the envs spread over two, each device stepping its
own share alone (``jaxcam.distributed.PerDeviceEnv``, as training and evaluation do with a mesh). On a CPU
each core becomes a device only with ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` set before the
run (the row's variant names the devices).

``--active-chunks 0 1`` times the step once per ``geodesic.SweepLayout.active_chunks`` in the same run, the
backend's other settings kept: the chunks the skips of the settled builds' sweep and of the heuristic's
wavefront run in (0 leaves nothing out). The default times the backend's own layout once.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import itertools

import jax
import numpy as np

from benchmarks.harness import ResultWriter, bytes_accessed, device_memory_bytes, keeping_rows, time_compiled
from benchmarks.traffic import chunk_loop_trips, traffic
from jaxcam import buckets, distributed, geodesic
from jaxcam.agents import PlannerCameraEnv
from jaxcam.config import PLANNERS, AgentConfig
from jaxcam.evaluate import rule_camera
from jaxcam.registry import make

COLUMNS = ["benchmark", "variant", "num_envs", "grid", "num_buckets", "cells_per_env", "steps_per_second",
           "us_per_env_step", "compile_seconds", "device_memory_mb", "speedup_vs_numpy", "bytes_per_env_step",
           "bandwidth_bound_steps_per_second", "traffic_per_env_step", "traffic_bound_steps_per_second",
           "measured_traffic_per_env_step"]
# ``--measured-chunks``' second table (chunks.md): the mean chunks each skip's loop ran in the rollout.
CHUNK_COLUMNS = ["benchmark", "variant", "num_envs", "caller", "carried", "calls", "mean_chunks", "chunks"]
H100_BANDWIDTH = 3.35e12  # bytes/s of an H100 SXM's HBM3 (NVIDIA's data sheet)


def build(family: str, split: str, num_scenes: int | None, num_episodes: int, planners=("incremental:2",)):
    """({"PLANNER:STRIDE": the occant planner env}, params) on one bank (``parse_planner``)."""
    env, params = make(family=family, split=split, num_scenes=num_scenes, num_episodes=num_episodes,
                       mapper="anticipated", reward="camera")
    return {text: PlannerCameraEnv(env, "occant", parse_planner(text)) for text in planners}, params


def parse_planner(text: str) -> AgentConfig:
    """``"exact:1"`` -> AgentConfig(planner="exact", planning_stride=1); the stride defaults to AgentConfig's."""
    planner, _, stride = text.partition(":")
    if planner not in PLANNERS or stride not in ("", "1", "2"):
        raise ValueError(f"a planner is PLANNER:STRIDE with PLANNER in {PLANNERS} and STRIDE 1 or 2, got {text!r}")
    return AgentConfig(planner=planner, planning_stride=int(stride or AgentConfig.planning_stride))


def agent_label(agent_config: AgentConfig) -> str:
    """How the rows name a planner (``AgentConfig.planner``) and its planning stride."""
    return f"{agent_config.planner} planner, planning stride {agent_config.planning_stride}"


def bucketed(wrapped, params, num_buckets: int, num_envs: int, devices: int = 1):
    """(BucketedEnv, tuple of bucket params): one bucket holding the padded bank when num_buckets is 1. With
    ``devices`` > 1 the env steps each device's share alone (``distributed.PerDeviceEnv``) and the params are
    on every device."""
    if num_buckets == 1:
        env, bucket_params = buckets.BucketedEnv(wrapped, (num_envs,)), (params,)
    else:
        env, bucket_params = buckets.make_bucketed(wrapped, params, num_buckets, num_envs, devices)
    if devices == 1:
        return env, bucket_params
    mesh = distributed.make_mesh(devices)
    return distributed.PerDeviceEnv(env, mesh), distributed.replicate(bucket_params, mesh)


def step_function(env, camera):
    """(bucket params, carry, key) -> (carry, value): one step of every env (camera, then the env)."""

    def step(params, carry, key):
        observation, state, camera_state = carry
        camera_key, env_key = jax.random.split(key)
        camera_keys = jax.random.split(camera_key, env.total_envs)
        action, camera_state = jax.vmap(camera.act, in_axes=(None, 0, 0, 0))(camera.params, observation,
                                                                              camera_state, camera_keys)
        observation, state, reward, terminated, truncated, info = env.step_batch(
            jax.random.split(env_key, env.total_envs), state, action, params)
        return (observation, state, camera_state), (reward + info["spl"]).mean()

    return step


def initial_carry(env, camera, bucket_params, num_envs: int):
    """The carry of ``step_function`` after a reset of every env (key 0)."""
    keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
    observation, state = jax.jit(env.reset_batch)(keys, bucket_params)
    return observation, state, jax.vmap(lambda _: camera.init())(keys)


def rollout_function(step, steps: int):
    """(bucket params, carry, key) -> (carry, values): ``steps`` of ``step`` (``step_function``) in one ``lax.scan``."""
    def rollout(params, carry, key):
        return jax.lax.scan(lambda carry, step_key: step(params, carry, step_key), carry, jax.random.split(key, steps))

    return rollout


def layout_setting(active_chunks: int | None, sweep_kernel: str | None = None):
    """(context manager, variant suffix): trace inside it with ``active_chunks`` and ``sweep_kernel`` in place of
    the backend's ``SweepLayout.active_chunks`` and ``sweep_kernel`` (None: the backend's, no suffix)."""
    changes, labels = {}, []
    if active_chunks is not None:
        changes["active_chunks"] = active_chunks
        label = ("nothing left out" if active_chunks == 0
                 else f"skips in {active_chunks} chunk{'s' * (active_chunks > 1)}")
        labels.append(f"{label} (active_chunks={active_chunks})")
    if sweep_kernel is not None:
        changes["sweep_kernel"] = sweep_kernel
        if sweep_kernel == "pallas":  # the kernel takes vmap's batch-first layout (the CPU's is batch-minor)
            changes["batch_minor"] = False
        labels.append(f"sweep kernel {sweep_kernel}")
    if not changes:
        return contextlib.nullcontext(), ""
    layout = dataclasses.replace(geodesic.sweep_layout(), **changes)
    return geodesic.layout_override(layout), "".join(f", {label}" for label in labels)


def measured_chunks(rollout, arguments) -> dict:
    """{(site, carry): [chunks run at each call]} of ``geodesic.active_only``'s chunk loops over one run of
    ``rollout`` (traced here, with ``geodesic.recording_chunks``)."""
    records = collections.defaultdict(list)

    def record(site, carry, chunks):
        records[(site, carry)].append(int(chunks))

    with geodesic.recording_chunks(record):
        jax.block_until_ready(jax.jit(rollout)(*arguments))
    return dict(records)


def bench_jax(writer, wrapped, params, num_envs: int, steps: int, grid: str, num_buckets: int = 1, numpy_rate=None,
              bandwidth: float = H100_BANDWIDTH, variant_suffix: str = "", devices: int = 1,
              measure_chunks: bool = False, chunk_writer=None):
    camera = rule_camera("heuristic", wrapped.agent_config, wrapped.config.core.world.heading_step_degrees)
    env, bucket_params = bucketed(wrapped, params, num_buckets, num_envs, devices)
    carry = initial_carry(env, camera, bucket_params, num_envs)
    step = step_function(env, camera)
    rollout = jax.jit(rollout_function(step, steps))
    compile_seconds, seconds = time_compiled(rollout, (bucket_params, carry, jax.random.PRNGKey(1)))
    rate = num_envs * steps / seconds
    memory = device_memory_bytes()
    step_bytes = bytes_accessed(jax.jit(step), (bucket_params, carry, jax.random.PRNGKey(1)))
    # Both counts are of one device's program (its share of the envs).
    envs_per_device = num_envs // devices
    bytes_per_env = None if step_bytes is None else step_bytes / envs_per_device
    # The step as the rollout's scan runs it (its state updated in place): benchmarks.traffic.
    step_text = jax.jit(step, donate_argnums=(1,)).lower(bucket_params, carry,
                                                         jax.random.PRNGKey(1)).compile().as_text()
    traffic_per_env = traffic(step_text).total / envs_per_device
    measured = None
    if measure_chunks:  # the skips' loops at the chunks they ran in a rollout, not once each
        records = measured_chunks(rollout_function(step, steps), (bucket_params, carry, jax.random.PRNGKey(1)))
        trips, unmatched = chunk_loop_trips(step_text, records)
        chunks = geodesic.sweep_layout().active_chunks
        for (site, (dtype, shape)), counts in sorted(records.items()):
            chunk_writer.add(benchmark="skip_chunks", variant=f"{agent_label(wrapped.agent_config)}{variant_suffix}",
                             num_envs=num_envs, caller=site, carried=f"{dtype}{list(shape)}", calls=len(counts),
                             mean_chunks=sum(counts) / len(counts), chunks=chunks)
        if unmatched:
            print(f"warning: {unmatched} loop(s) of unknown trip count not matched to a recorded chunk loop; "
                  "they count once")
        measured = traffic(step_text, trips).total / envs_per_device
    cells = sum(count * p.scenes.shape[0] * p.scenes.shape[1] for count, p in zip(env.num_envs, bucket_params,
                                                                                  strict=True)) / num_envs
    on_devices = f", on {devices} {jax.devices()[0].platform} devices, each its share" if devices > 1 else ""
    variant = f"occant+heuristic, {agent_label(wrapped.agent_config)}{variant_suffix}{on_devices}"
    writer.add(benchmark="env_step", variant=variant, num_envs=num_envs, grid=grid, num_buckets=num_buckets,
               cells_per_env=cells, steps_per_second=rate, us_per_env_step=1e6 / rate,
               compile_seconds=compile_seconds, device_memory_mb=None if memory is None else memory / 2**20,
               speedup_vs_numpy=None if numpy_rate is None else rate / numpy_rate, bytes_per_env_step=bytes_per_env,
               bandwidth_bound_steps_per_second=None if bytes_per_env is None else bandwidth / bytes_per_env,
               traffic_per_env_step=traffic_per_env, traffic_bound_steps_per_second=bandwidth / traffic_per_env,
               measured_traffic_per_env_step=measured)
    return rate


def bench_numpy(writer, params, num_envs: int, steps: int, grid: str, repeats: int = 1):
    """The NumPy loop's env-steps per second: the median of ``repeats`` timings of ``steps`` steps from
    the episodes' start (one timing moved by up to 1.8x between runs on the loaded 2-core box)."""
    from benchmarks import numpy_baseline

    episodes = {name: np.asarray(getattr(params.episodes, name)) for name in
                ("scene_index", "start_position", "start_heading", "goal_cells", "goal_colors", "leg_distances",
                 "goal_fields")}
    occupancy, extents = np.asarray(params.scenes.occupancy), np.asarray(params.scenes.extent)
    rate = float(np.median([numpy_baseline.time_numpy_step(occupancy, episodes, num_envs, steps, seed=0,
                                                           extents=extents) for _ in range(repeats)]))
    writer.add(benchmark="env_step", variant="numpy baseline (same step)", num_envs=num_envs, grid=grid,
               steps_per_second=rate, us_per_env_step=1e6 / rate, compile_seconds=0.0, device_memory_mb=None,
               speedup_vs_numpy=1.0)
    return rate


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="transfer", help="scene family (default transfer: 128x128 houses)")
    parser.add_argument("--split", default="test", help="split of the family (default test; houseexpo train: "
                                                        "the training bank)")
    parser.add_argument("--num-scenes", type=int, default=16, help="first K scenes of the split (0: all)")
    parser.add_argument("--num-episodes", type=int, default=256)
    parser.add_argument("--batches", type=int, nargs="+", default=[16, 64, 256])
    parser.add_argument("--num-buckets", type=int, nargs="+", default=[1],
                        help="scene buckets to time, each in the same run (1: the padded bank; e.g. 1 3)")
    parser.add_argument("--steps", type=int, default=32)
    parser.add_argument("--planners", nargs="+", default=["exact:1", "incremental:2"], metavar="PLANNER:STRIDE",
                        help="planners to time, as AgentConfig.planner:planning_stride (default exact:1, today's "
                             "reference that recomputes every mask over the grid, and incremental:2)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the NumPy baseline")
    parser.add_argument("--baseline-envs", type=int, default=16, help="envs for the NumPy baseline (default 16)")
    parser.add_argument("--baseline-steps", type=int, default=None,
                        help="steps of the NumPy baseline (default --steps: the same work from the episodes' start)")
    parser.add_argument("--baseline-repeats", type=int, default=3,
                        help="timings of the NumPy baseline; the median is reported (default 3)")
    parser.add_argument("--active-chunks", type=int, nargs="+", default=None,
                        help="geodesic.SweepLayout.active_chunks values to time, each in the same run (0: nothing "
                             "left out; default the backend's layout)")
    parser.add_argument("--sweep-kernels", nargs="+", choices=("xla", "pallas"), default=None,
                        help="geodesic.SweepLayout.sweep_kernel values to time, each in the same run (xla: the "
                             "sweeps as XLA loops over blocks of lines; pallas: a round as two Pallas kernels, for a "
                             "GPU: off one it runs in Pallas's interpreter; default the backend's layout)")
    parser.add_argument("--measured-chunks", action="store_true",
                        help="add measured_traffic_per_env_step: the traffic with the skips' chunk loops counted at "
                             "the chunks they ran in a rollout of --steps steps (traffic_per_env_step counts each "
                             "once); one more compile per row")
    parser.add_argument("--devices", type=int, nargs="+", default=[1],
                        help="devices to spread the envs over, each in the same run (default 1; on a CPU set "
                             "XLA_FLAGS=--xla_force_host_platform_device_count=N first)")
    parser.add_argument("--bandwidth", type=float, default=H100_BANDWIDTH,
                        help="memory bandwidth in bytes/s for the memory-bound ceiling (default an H100's 3.35e12)")
    arguments = parser.parse_args(argv)
    if any(chunks < 0 for chunks in arguments.active_chunks or []):
        parser.error(f"--active-chunks must be >= 0 (0: nothing left out), got {arguments.active_chunks}")
    available = len(jax.devices())
    if any(not 1 <= devices <= available for devices in arguments.devices):
        parser.error(f"--devices must be in [1, {available}] (the devices JAX sees), got {arguments.devices}; on a CPU "
                     f"set XLA_FLAGS=--xla_force_host_platform_device_count={max(arguments.devices)} before the run")
    if any(num_envs % devices for num_envs in arguments.batches for devices in arguments.devices):
        parser.error(f"every --batches value must be a multiple of every --devices value, got {arguments.batches} "
                     f"and {arguments.devices}")
    writer = ResultWriter("env", COLUMNS)
    writer.header()
    chunk_writer = ResultWriter("chunks", CHUNK_COLUMNS) if arguments.measured_chunks else None
    if chunk_writer is not None:
        chunk_writer.header()
    agents, params = build(arguments.family, arguments.split, arguments.num_scenes or None, arguments.num_episodes,
                           arguments.planners)
    grid = "x".join(str(n) for n in params.scenes.shape) + f" {arguments.family}/{arguments.split}"
    with keeping_rows(writer):
        numpy_rate = None
        if not arguments.no_baseline:
            # A NumPy loop's rate does not depend on the batch (one env after the other).
            baseline_steps = arguments.baseline_steps or arguments.steps
            numpy_rate = bench_numpy(writer, params, arguments.baseline_envs, baseline_steps, grid,
                                     arguments.baseline_repeats)
        for num_envs in arguments.batches:
            for num_buckets in arguments.num_buckets:
                for agent in agents.values():
                    for active_chunks, sweep_kernel in itertools.product(arguments.active_chunks or [None],
                                                                         arguments.sweep_kernels or [None]):
                        for devices in arguments.devices:
                            setting, suffix = layout_setting(active_chunks, sweep_kernel)
                            with setting:  # the step is traced, compiled and timed inside it
                                bench_jax(writer, agent, params, num_envs, arguments.steps, grid, num_buckets,
                                          numpy_rate, arguments.bandwidth, suffix, devices,
                                          arguments.measured_chunks, chunk_writer)
    markdown, _ = writer.write()
    print(f"written to {markdown}")
    if chunk_writer is not None:
        print(f"written to {chunk_writer.write()[0]}")


if __name__ == "__main__":
    main()
