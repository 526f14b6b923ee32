"""What a training config builds: the env, the network, the PPO trainer and the compiled chunk of updates.

``build(config)`` is cached per process (a resume, or a second run of the same config in one process,
neither rebuilds nor recompiles). The runner state always carries a leading seed axis, ``[S, ...]``
with S = ``--num-seeds`` (one seed is S = 1; PureJaxRL's ``vmap(train)(keys)``): the loop and the run
directory have one code path for one seed and several. Only the compiled update differs: on a GPU several
seeds are vmapped (``ppo.Trainer.pure_update_seeds``), one runs unbatched (``one_seed_program`` says why);
on the CPU each seed runs the unbatched update in turn (``each_seed_program`` says why).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxcam import buckets, distributed, evaluate
from jaxcam.agents import create
from jaxcam.agents.learned import learned_network, policy_of
from jaxcam.ppo import add_seed_axis, make_trainer, seed_slice
from jaxcam.training.config import SCHEDULE_FIELDS, TrainConfig

INFO_KEYS = evaluate.METRICS  # episode metrics of the step's info averaged per update


@dataclasses.dataclass
class Setup:
    config: TrainConfig
    env: object  # PlannerCameraEnv or EndToEndEnv, or a buckets.BucketedEnv of one
    env_params: object
    network: object  # ExpoNetwork or EndToEndNetwork (jaxcam.agents.learned.learned_network)
    trainer: object
    updates_per_chunk: int
    run_chunk: object  # ChunkRunner: (runner_state, count) -> (runner_state, metrics), and .compile(runner_state)
    mesh: object = None  # jax.sharding.Mesh over the devices the envs are spread on


_SETUPS: dict[TrainConfig, Setup] = {}
# Fields that change neither the env, the network nor the compiled chunk (a cached setup serves them).
_UNCOMPILED_FIELDS = SCHEDULE_FIELDS - {"log_every", "devices"}


def build(config: TrainConfig) -> Setup:
    """The env, network, PPO trainer and compiled chunk of a config (cached per process, so a
    resume or a second run of the same config in one process does not rebuild or recompile)."""
    key = dataclasses.replace(config, **{name: getattr(TrainConfig, name) for name in _UNCOMPILED_FIELDS
                                         if hasattr(TrainConfig, name)})
    if key not in _SETUPS:
        _SETUPS[key] = _build(config)
    return _SETUPS[key]


def _build(config: TrainConfig) -> Setup:
    agent = config.parsed_agent
    mesh = distributed.make_mesh(1 if config.num_seeds > 1 else config.devices)
    distributed.check_divisible(config.ppo.num_envs, mesh, "--num-envs")
    ppo = config.ppo
    wrapped, params = buckets.make_bucketed(*training_env(config), config.num_buckets, ppo.num_envs,
                                            mesh.devices.size)
    if mesh.devices.size > 1:  # each device steps its share of the envs alone (distributed.PerDeviceEnv)
        wrapped = distributed.PerDeviceEnv(wrapped, mesh)
    network = learned_network(agent.navigation, agent.camera, config.network, config.end_to_end, config.num_goals)
    trainer = make_trainer(ppo, wrapped, params, network, info_keys=INFO_KEYS)
    updates_per_chunk = max(1, min(ppo.num_updates, config.log_every // ppo.batch_size))
    if mesh.devices.size > 1:
        params = distributed.replicate(params, mesh)
    setup = Setup(config, wrapped, params, network, trainer, updates_per_chunk, None, mesh)
    setup.run_chunk = chunk_runner(setup)
    return setup


def training_env(config: TrainConfig):
    """(env, params) that PPO trains on (``jaxcam.agents.create(..., training=True)``): the planner wrapper with
    the camera reward for a planner agent, the end-to-end wrapper with its variant's reward
    (jaxcam.agents.end_to_end.VARIANTS) otherwise; episodes sampled on the split from --seed, run to
    ``--training-step-budget`` steps (longer than evaluation ones; ref)."""
    return create(config.parsed_agent, config.scenario, num_scenes=config.num_scenes,
                  num_episodes=config.num_train_episodes, seed=config.seed, training=True,
                  step_budget=config.training_step_budget, planner=config.agents, network=config.end_to_end,
                  progress=config.progress, **config.reward_scales())


def policy_template(config: TrainConfig):
    """The untrained policy of ``config``'s agent (its weights traced: evaluations take trained ones)."""
    agent = config.parsed_agent
    return policy_of(learned_network(agent.navigation, agent.camera, config.network, config.end_to_end,
                                     config.num_goals))


def initial_runner_state(setup: Setup, config: TrainConfig, shape_only: bool = False):
    """The runner state before the first update, with its leading seed axis (``config.seeds``; on
    several devices ``place`` spreads it over the setup's mesh). ``shape_only``: its shapes and dtypes
    (``jax.ShapeDtypeStruct``s), without computing it."""
    trainer, params = setup.trainer, setup.env_params
    if config.num_seeds == 1:  # see one_seed_program
        key = jax.random.PRNGKey(config.seed)
        state = jax.eval_shape(trainer.pure_init, key, params) if shape_only else trainer.init(key)
        return add_seed_axis(state)
    keys = jnp.stack([jax.random.PRNGKey(seed) for seed in config.seeds])
    if shape_only:
        return jax.eval_shape(trainer.pure_init_seeds, keys, params)
    return jax.jit(trainer.pure_init_seeds)(keys, params)


def place(setup: Setup, runner_state):
    """``runner_state`` (seed axis first) on the setup's mesh: the per-env parts split over its devices."""
    if setup.mesh.devices.size == 1:
        return runner_state
    return distributed.shard_runner_state(runner_state, setup.mesh, seed_axis=True)


# The seed axis taken off and put back, each by a program of its own (data movement only, exact).
_first_seed = jax.jit(lambda tree: seed_slice(tree, 0))
_as_only_seed = jax.jit(add_seed_axis)
_seed_slices = jax.jit(lambda tree, count: [seed_slice(tree, index) for index in range(count)], static_argnums=1)
_stack_seeds = jax.jit(lambda trees: jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *trees))


def one_seed_program(program):
    """``program`` (``(state, count) -> (state, metrics[count])`` of one seed's unbatched state) as a
    program of a state with a seed axis of one (metrics ``[count, 1]``).

    One seed runs the unbatched update, not ``vmap`` over an axis of size 1, and the axis is taken off
    and put back outside its compiled program: inside it, even that reshape changes XLA's float
    rounding (measured on the tiny run of tests/test_train.py: ``vmap`` moved the weights by 3e-8 after
    4 updates, a reshape inside the program the losses of update 3 by 3e-6). So a one-seed run gives
    the numbers of the runs made before the seed axis was always there, bit for bit."""

    def run(runner_state, count):
        state, metrics = program(_first_seed(runner_state), count)
        return _as_only_seed(state), jax.tree_util.tree_map(lambda values: values[:, None], metrics)

    return run


def each_seed_program(program, num_seeds: int):
    """``program`` of one seed's unbatched state as a program of ``num_seeds`` seeds (seed axis first, metrics
    ``[count, seeds]``) that runs the seeds one after another: the CPU's form of several seeds.

    XLA's CPU backend runs the vmapped seeds' convolution gradients (one batched kernel per seed) 3x slower
    than the same seeds one by one (the preset's map encoder, 3 seeds x 192 crops: 441-454 ms against
    149-151 ms; docs/design/ppo.md, "Several training seeds in one program"); on two cores no idle capacity
    is left for the vmapped step to fill. Seed s gets the single run's unbatched update, so it trains as
    ``--seed s`` alone would up to the vmapped initial state's float rounding."""
    if num_seeds == 1:
        return one_seed_program(program)

    def run(runner_state, count):
        states, rows = [], []
        for state in _seed_slices(runner_state, num_seeds):
            state, metrics = program(state, count)
            states.append(state)
            rows.append(metrics)
        return _stack_seeds(states), jax.tree_util.tree_map(lambda *values: jnp.stack(values, axis=1), *rows)

    return run


def chunk_runner(setup: Setup) -> ChunkRunner:
    """``(runner_state, count) -> (runner_state, metrics[count, seeds])``: ``count <= K`` PPO updates
    of every seed (the runner state seed axis first; on a GPU several seeds vmapped, one by
    ``one_seed_program``; on the CPU each seed in turn, ``each_seed_program``); its
    ``compile(runner_state)`` compiles ahead of the first chunk (``ChunkRunner``).

    On a GPU one jitted ``lax.scan`` of K (``updates_per_chunk``) updates serves every chunk,
    the shorter last one included: updates past ``count`` are skipped by a real branch (the
    predicate is not batched). On the CPU the updates are jitted one by one instead: XLA's CPU
    backend runs the network's convolution gradients 5-25x slower inside a loop or a branch
    than at the top level of a program (measured, docs/design/ppo.md), the same reason PPO unrolls its
    epochs there.
    """
    trainer, size = setup.trainer, setup.updates_per_chunk
    num_seeds = setup.config.num_seeds
    if trainer.unroll_epochs:  # the CPU: one seed's update, each seed in turn (each_seed_program)
        update = AheadOfTime(jax.jit(trainer.pure_update))

        def run_one_by_one(runner_state, count):
            rows = []
            for _ in range(count):
                runner_state, metrics = update(runner_state, setup.env_params)
                rows.append(metrics)
            return runner_state, jax.tree_util.tree_map(lambda *values: jnp.stack(values), *rows)

        def compile_update(runner_state):
            update.compile(runner_state, setup.env_params)

        return ChunkRunner(each_seed_program(run_one_by_one, num_seeds),
                           lambda runner_state: compile_update(_first_seed(runner_state)))
    one_seed = num_seeds == 1
    pure_update = trainer.pure_update if one_seed else trainer.pure_update_seeds

    def run(runner_state, env_params, count):
        def update(state):
            return pure_update(state, env_params)

        metrics_shape = jax.eval_shape(update, runner_state)[1]

        def body(state, index):
            return jax.lax.cond(index < count, update,
                                lambda s: (s, jax.tree_util.tree_map(lambda m: jnp.zeros(m.shape, m.dtype),
                                                                     metrics_shape)), state)

        return jax.lax.scan(body, runner_state, jnp.arange(size))

    # No buffer donation: a Ctrl-C lands while a chunk runs, and the state it started from must
    # still be readable then to be saved (the runner state is small next to the GPU's memory).
    compiled = AheadOfTime(jax.jit(run))

    def run_chunk(runner_state, count):
        return compiled(runner_state, setup.env_params, jnp.int32(count))

    def compile_chunk(runner_state):
        compiled.compile(runner_state, setup.env_params, jnp.int32(size))

    if one_seed:
        return ChunkRunner(one_seed_program(run_chunk), lambda runner_state: compile_chunk(_first_seed(runner_state)))
    return ChunkRunner(run_chunk, compile_chunk)


class AheadOfTime:
    """A jitted function compiled once, ahead of its first call when asked (``compile(*arguments)``), so that
    a caller can announce and time the compilation apart from the run (``jaxcam.progress.compiling``); every
    call then runs that compiled program."""

    def __init__(self, jitted):
        self.jitted, self.executable = jitted, None

    def compile(self, *arguments):
        if self.executable is None:
            self.executable = self.jitted.lower(*arguments).compile()
        return self.executable

    def __call__(self, *arguments):
        return self.compile(*arguments)(*arguments)


class ChunkRunner:
    """``runner(runner_state, count)`` -> (runner_state, metrics[count, seeds]); ``runner.compile(runner_state)``
    compiles its program ahead of the first chunk (which otherwise compiles it), once per process."""

    def __init__(self, run, compile_program):
        self._run, self._compile = run, compile_program

    def __call__(self, runner_state, count):
        return self._run(runner_state, count)

    def compile(self, runner_state) -> None:
        self._compile(runner_state)
