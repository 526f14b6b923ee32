"""The reference check of the generic PPO: gymnax CartPole-v1 with PureJaxRL's CartPole settings.

Command::

    python -m experiments.ppo_cartpole

Trains ``jaxcam.ppo`` (MLP 64 x 2 tanh; 4 envs, 128 steps, 4 epochs, 4 minibatches, lr 2.5e-4
annealed, clip 0.2, entropy 0.01, gamma 0.99, lambda 0.95, max grad norm 0.5, value coefficient
0.5; 500,000 frames) for seeds 0..4, one after the other with one compiled program, and
prints a markdown table: frames until the mean return of the training episodes that finished in
the last 10 updates first reaches 475 (and from when it stays there), that mean at the end, the
final stochastic and greedy policies' mean return over 32 fresh episodes, and wall and compile
seconds. Writes OUT.md,
OUT.json (with the command, the commit and the device) and OUT.png (learning curves).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import jax
import numpy as np

from benchmarks.harness import commit, device_description
from jaxcam.ppo import (
    MLPActorCritic,
    PPOConfig,
    action_dimensions,
    evaluate_policy,
    make_trainer,
    windowed_episode_return,
)

CARTPOLE_CONFIG = PPOConfig(num_envs=4, num_steps=128, total_frames=500_000, update_epochs=4, num_minibatches=4,
                            learning_rate=2.5e-4, learning_rate_decay_updates=None, normalize_advantages=True,
                            gamma=0.99, gae_lambda=0.95, clip_epsilon=0.2, entropy_coefficient=0.01,
                            value_coefficient=0.5, max_grad_norm=0.5, clip_decay=False,
                            bootstrap_truncated=True)  # PureJaxRL's constant clip; truncation bootstrapped
TARGET_RETURN = 475.0
WINDOW = 10  # updates (5,120 frames) of finished training episodes averaged per point
EVALUATION_ENVS = 32


def run_seed(compiled_train, env, env_params, network, seed: int) -> dict:
    start = time.perf_counter()
    runner_state, metrics = compiled_train(jax.random.key(seed), env_params)
    jax.block_until_ready(metrics)
    wall_seconds = time.perf_counter() - start
    windowed = windowed_episode_return(metrics["episode_return"], metrics["episodes_done"], WINDOW)
    frames = np.asarray(metrics["frames"])[WINDOW - 1:]
    reached = np.flatnonzero(windowed >= TARGET_RETURN)
    below = np.flatnonzero(windowed < TARGET_RETURN)
    # The first point after the last dip: from there on the windowed mean never falls below the target.
    if below.size and below[-1] == windowed.size - 1:
        stays_from = None
    else:
        stays_from = int(frames[below[-1] + 1 if below.size else 0])
    evaluation_key = jax.random.key(10_000 + seed)
    stochastic, stochastic_count = evaluate_policy(evaluation_key, runner_state.params, env, env_params, network,
                                                   EVALUATION_ENVS, env_params.max_steps_in_episode)
    greedy, greedy_count = evaluate_policy(evaluation_key, runner_state.params, env, env_params, network,
                                           EVALUATION_ENVS, env_params.max_steps_in_episode, greedy=True)
    return {
        "seed": seed,
        "frames_to_target": int(frames[reached[0]]) if reached.size else None,
        "frames_to_stay_above_target": stays_from,
        "final_mean_return": float(windowed[-1]),
        "final_stochastic_return": float(stochastic),
        "final_stochastic_episodes": int(stochastic_count),
        "final_greedy_return": float(greedy),
        "final_greedy_episodes": int(greedy_count),
        "wall_seconds": wall_seconds,
        "total_frames": int(np.asarray(metrics["frames"])[-1]),
        "curve": {"frames": frames.tolist(), "mean_return": windowed.tolist()},
    }


# What a seed's run learns: fixed by the code, the seed, the JAX version and the CPU's float rounding (the
# times are the machine's).
LEARNING_FIELDS = ("frames_to_target", "frames_to_stay_above_target", "final_mean_return", "final_stochastic_return",
                   "final_greedy_return")


def differences(record: dict, committed: dict) -> list[str]:
    """What ``record`` (a run's OUT.json) learned otherwise than ``committed`` (the committed table's), seed by seed:
    empty when it reproduces it."""
    theirs = {row["seed"]: row for row in committed["results"]}
    found = []
    for row in record["results"]:
        other = theirs.get(row["seed"])
        if other is None:
            found.append(f"seed {row['seed']} is not in the committed table")
            continue
        found += [f"seed {row['seed']} {name}: {row[name]} here, {other.get(name)} committed"
                  for name in LEARNING_FIELDS if row[name] != other.get(name)]
    return found


def markdown(results: list[dict], header: str) -> str:
    lines = [header, "",
             "| seed | frames to 475 | stays >= 475 from | final mean return | final stochastic | final greedy "
             "| wall s | compile s |",
             "|---|---|---|---|---|---|---|---|"]
    for row in results:
        reached = f"{row['frames_to_target']:,}" if row["frames_to_target"] is not None else "not reached"
        stays = (f"{row['frames_to_stay_above_target']:,}" if row["frames_to_stay_above_target"] is not None
                 else "not at the end")
        lines.append(f"| {row['seed']} | {reached} | {stays} | {row['final_mean_return']:.1f} | "
                     f"{row['final_stochastic_return']:.1f} | {row['final_greedy_return']:.1f} | "
                     f"{row['wall_seconds']:.1f} | {row['compile_seconds']:.1f} |")
    return "\n".join(lines) + "\n"


def learning_curves(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7, 4))
    for row in results:
        axes.plot(row["curve"]["frames"], row["curve"]["mean_return"], label=f"seed {row['seed']}", linewidth=1.2)
    axes.axhline(TARGET_RETURN, color="grey", linestyle="--", linewidth=0.8, label="475")
    axes.set_xlabel("frames")
    axes.set_ylabel(f"mean return (finished episodes, last {WINDOW} updates)")
    axes.set_title("jaxcam.ppo on gymnax CartPole-v1 (PureJaxRL settings)")
    axes.legend(loc="lower right", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--out", default="experiments/results/ppo_cartpole")
    arguments = parser.parse_args(argv)
    command = " ".join(shlex.quote(part) for part in ["python", "-m", "experiments.ppo_cartpole",
                                                       *(sys.argv[1:] if argv is None else argv)])
    import gymnax

    env, env_params = gymnax.make("CartPole-v1")
    network = MLPActorCritic(action_dimensions(env.action_space(env_params)))
    trainer = make_trainer(CARTPOLE_CONFIG, env, env_params, network)
    start = time.perf_counter()
    # One compilation serves every seed (same shapes); its time is reported apart from the runs.
    compiled_train = jax.jit(trainer.pure_train).lower(jax.random.key(0), env_params).compile()
    compile_seconds = time.perf_counter() - start
    results = []
    for seed in arguments.seeds:
        row = run_seed(compiled_train, env, env_params, network, seed)
        row["compile_seconds"] = compile_seconds if not results else 0.0
        results.append(row)
        print(f"seed {seed}: {row['frames_to_target']} frames to {TARGET_RETURN:.0f}, "
              f"final {row['final_mean_return']:.1f}, {row['wall_seconds']:.1f} s", flush=True)
    device = device_description()
    revision = commit()
    header = (f"jaxcam.ppo on gymnax CartPole-v1, PureJaxRL's CartPole settings, {CARTPOLE_CONFIG.total_frames:,} "
              f"frames per seed (seeds {', '.join(map(str, arguments.seeds))}: jax.random.key(seed)); device {device}, "
              f"jax {jax.__version__}; commit {revision}. The learning columns are fixed by the code, the seed, the "
              "JAX version and the CPU (its float rounding); the times are the machine's.\n\n"
              f"Command: `{command}`\n\n"
              f"'frames to 475' and 'final mean return': mean return of the (stochastic) training episodes that "
              f"finished in the last {WINDOW} updates ({WINDOW * CARTPOLE_CONFIG.batch_size:,} frames); 'stays >= 475 "
              f"from': the frame after which that mean never drops below 475 again. 'final "
              f"stochastic/greedy': the final policy sampled / argmax on {EVALUATION_ENVS} fresh envs for "
              f"{env_params.max_steps_in_episode} steps (mean over the episodes that ended). 'compile s' is one "
              f"compilation shared by all seeds (0 after the first); 'wall s' excludes it.")
    table = markdown(results, header)
    print(table)
    out = Path(arguments.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(table)
    record = {"command": command, "commit": revision, "device": device, "jax": jax.__version__,
              "config": {name: getattr(CARTPOLE_CONFIG, name) for name in CARTPOLE_CONFIG.__dataclass_fields__},
              "target_return": TARGET_RETURN, "window_updates": WINDOW, "compile_seconds": compile_seconds,
              "results": results}
    out.with_suffix(".json").write_text(json.dumps(record, indent=1) + "\n")
    learning_curves(results, out.with_suffix(".png"))


if __name__ == "__main__":
    main()
