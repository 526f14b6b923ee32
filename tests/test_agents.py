"""Planner agents, rule-based cameras, the planner wrapper and the evaluation sweep."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxcam import episodes, evaluate
from jaxcam.agents import Agent, CameraInput, PlannerCameraEnv, camera_action, initial_camera_state
from jaxcam.config import AgentConfig, EpisodeConfig
from jaxcam.env import EnvConfig, EnvParams, MultiON
from jaxcam.kinematics import FORWARD, KEEP, TURN_CAMERA_LEFT, TURN_CAMERA_RIGHT, TURN_LEFT, TURN_RIGHT
from jaxcam.scenes import from_ascii, make_bank

HOUSE = """
########################
#..........#...........#
#..........#...........#
#......................#
#..........#...........#
#..........#####..######
#..........#...........#
#......................#
#..........#...........#
########################
"""


@pytest.fixture(scope="module")
def house():
    text = "\n".join("".join(ch * 4 for ch in line) for line in HOUSE.strip().splitlines() for _ in range(4))
    bank = make_bank([from_ascii(text, name="house")])
    config = EpisodeConfig(num_goals=2)
    episode_set, fields = episodes.sample_episodes(bank.navigable, bank.cell_size, 6, 1, config,
                                                   scene_names=bank.names, chunk_size=6)
    return bank, config, episode_set, fields


def _planner_env(house, navigation, mapper, found_rule="oracle", agent_config=None):
    bank, config, episode_set, fields = house
    core = EnvConfig().core
    core = core.replace(map=core.map.__class__(mapper=mapper))
    config = dataclasses.replace(config, found_rule=found_rule)
    env = MultiON(EnvConfig(core=core, episode=config, auto_reset=False, reward="camera"))
    params = EnvParams(scenes=bank, episodes=episodes.make_bank(episode_set, fields))
    return PlannerCameraEnv(env, navigation, agent_config or AgentConfig()), params


def _sweep(house, agent_name, seed=0, steps=300, found_rule="oracle", agent_config=None):
    agent = Agent.parse(agent_name)
    from jaxcam.agents import MAPPER_OF

    wrapped, params = _planner_env(house, agent.navigation, MAPPER_OF[agent.navigation], found_rule, agent_config)
    camera = evaluate.rule_camera(agent.camera, wrapped.agent_config, 30.0)
    sweep = evaluate.make_sweep(wrapped, camera, steps)
    count = house[2].num_episodes
    keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(seed), i) for i in range(count)])
    record, curves = sweep(params, jnp.arange(count, dtype=jnp.int32), keys, camera.params)
    return jax.tree_util.tree_map(np.asarray, record), jax.tree_util.tree_map(np.asarray, curves)


def test_oracle_finds_every_goal_on_a_hand_made_house(house):
    record, _ = _sweep(house, "oracle+fixed")
    assert record["success"].min() == 1.0
    assert np.all(record["spl"] > 0.5)


def test_reference_goal_rule_walks_each_leg_to_the_goal(house):
    """Under the agent's own FOUND (ref) the oracle walks up to each goal instead of stopping
    1.5 m short: every episode still succeeds, and takes longer."""
    oracle_rule, _ = _sweep(house, "oracle+fixed")
    agent_rule, _ = _sweep(house, "oracle+fixed", found_rule="agent")
    assert agent_rule["success"].min() == 1.0
    assert np.all(agent_rule["episode_length"] > oracle_rule["episode_length"])


def test_planners_find_goals_and_metrics_obey_their_bounds(house):
    for name in ("occant+heuristic", "fbe+random"):
        record, curves = _sweep(house, name)
        assert record["progress"].mean() >= 0.5, name
        assert np.all(record["spl"] <= record["success"] + 1e-6)
        assert np.all(record["ppl"] <= record["progress"] + 1e-6)
        area = curves["explored_area"]
        assert np.all(np.diff(area, axis=1) >= -1e-4), "explored area never shrinks within an episode"


def test_planners_on_a_coarser_planning_grid_find_goals(house):
    coarse = AgentConfig(planning_stride=2)
    for name in ("occant+fixed", "fbe+fixed"):
        record, _ = _sweep(house, name, agent_config=coarse)
        assert record["progress"].mean() >= 0.5, name
        assert np.all(record["spl"] <= record["success"] + 1e-6)


def test_a_refined_coarse_field_is_the_fine_field_within_a_planning_cell():
    """Around a wall as thick as an inflated one (3 cells), the coarse field refined onto the
    map's cells stays within about one planning cell of the exact fine field."""
    from jaxcam import geodesic
    from jaxcam.agents.planners import coarsen, refine

    free = np.ones((37, 45), bool)
    free[10:30, 20:23] = False
    sources = np.zeros_like(free)
    sources[5, 7] = True
    for stride in (2,):
        fine = np.asarray(geodesic.distance_field(free, sources, 1.0))
        coarse = geodesic.distance_field(coarsen(jnp.asarray(free), stride), coarsen(jnp.asarray(sources), stride),
                                         1.0)
        refined = np.where(free, np.asarray(refine(coarse, stride))[: free.shape[0], : free.shape[1]], np.inf)
        finite = np.isfinite(fine)
        np.testing.assert_array_equal(np.isfinite(refined), finite)
        assert np.abs(refined[finite] - fine[finite]).max() <= 1.5 * stride


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), stride=st.sampled_from([2]))
def test_the_local_field_always_has_a_lower_neighbour_off_its_border_and_sources(seed, stride):
    """Every finite cell of the follower's window that is neither on the border nor a source has
    a neighbour it may step to (no corner cutting) of strictly lower value: the follower never
    stops on a plateau (the refined field alone left one at a door's edge)."""
    from jaxcam.agents.planners import LOCAL_RADIUS, coarsen, local_path_field

    rng = np.random.default_rng(seed)
    free = rng.random((40, 40)) > 0.25
    sources = np.zeros_like(free)
    sources[rng.integers(0, 40), rng.integers(0, 40)] = True
    coarse_free = coarsen(jnp.asarray(free), stride)
    coarse = geodesic_field(coarse_free, coarsen(jnp.asarray(sources & free), stride))
    agent_cell = jnp.asarray(rng.integers(0, 40, 2), jnp.int32)
    window = np.asarray(local_path_field(coarse, jnp.asarray(free), jnp.asarray(sources & free), agent_cell, stride))
    size = 2 * LOCAL_RADIUS + 1
    rows, cols = np.arange(size)[:, None] + np.asarray(agent_cell)[0] - LOCAL_RADIUS, \
        np.arange(size)[None, :] + np.asarray(agent_cell)[1] - LOCAL_RADIUS
    inside = (rows >= 0) & (rows < 40) & (cols >= 0) & (cols < 40)
    window_free = np.where(inside, free[np.clip(rows, 0, 39), np.clip(cols, 0, 39)], False)
    window_sources = np.where(inside, sources[np.clip(rows, 0, 39), np.clip(cols, 0, 39)], False)
    padded = np.pad(window, 1, constant_values=np.inf)
    padded_free = np.pad(window_free, 1, constant_values=False)
    for row in range(1, size - 1):
        for col in range(1, size - 1):
            value = window[row, col]
            if not np.isfinite(value) or window_sources[row, col]:
                continue
            lower = False
            for a, b in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)):
                if a and b and not (padded_free[1 + row + a, 1 + col] and padded_free[1 + row, 1 + col + b]):
                    continue
                lower |= padded[1 + row + a, 1 + col + b] < value
            assert lower, (row, col, value)


def geodesic_field(free, sources):
    from jaxcam import geodesic

    return geodesic.distance_field(free, sources, 1.0)


def test_evaluation_with_one_seed_is_bit_identical_on_rerun(house):
    first, _ = _sweep(house, "fbe+random", seed=3, steps=60)
    second, _ = _sweep(house, "fbe+random", seed=3, steps=60)
    for name in first:
        np.testing.assert_array_equal(first[name], second[name])


def _input(relative, upcoming, angle=0.0):
    return CameraInput(relative_heading=jnp.int32(relative), upcoming_navigation_action=jnp.int32(upcoming),
                       heuristic_relative_angle=jnp.float32(angle), key=jax.random.PRNGKey(0))


def test_fixed_camera_follows_the_body_without_the_motor():
    state = initial_camera_state()
    assert int(camera_action("fixed", _input(0, FORWARD), state, 30.0, AgentConfig())[0]) == KEEP
    assert int(camera_action("fixed", _input(0, TURN_LEFT), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_LEFT
    assert int(camera_action("fixed", _input(0, TURN_RIGHT), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_RIGHT


def test_swing_stays_within_ninety_degrees_and_reverses():
    state = initial_camera_state()
    relative = 0
    seen = []
    for _ in range(30):
        action, state = camera_action("swing", _input(relative, FORWARD), state, 30.0, AgentConfig())
        relative = (relative + {KEEP: 0, TURN_CAMERA_LEFT: 1, TURN_CAMERA_RIGHT: -1}[int(action)]) % 12
        signed = relative - 12 if relative > 6 else relative
        seen.append(signed)
        assert abs(signed) <= 3
    assert max(seen) == 3 and min(seen) == -3


def test_heuristic_camera_turns_toward_theta_star():
    state = initial_camera_state()
    assert int(camera_action("heuristic", _input(0, FORWARD, 0.8), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_LEFT
    assert int(camera_action("heuristic", _input(0, FORWARD, -0.8), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_RIGHT
    assert int(camera_action("heuristic", _input(0, FORWARD, 0.2), state, 30.0, AgentConfig())[0]) == KEEP


def test_spin_turns_left_in_the_world_whatever_the_body_does():
    state = initial_camera_state()
    for upcoming in (FORWARD, TURN_LEFT, TURN_RIGHT):
        assert int(camera_action("spin", _input(2, upcoming, -0.8), state, 30.0, AgentConfig())[0]) == TURN_CAMERA_LEFT


def test_unknown_names_are_clear_errors():
    with pytest.raises(ValueError, match="navigation policy"):
        Agent.parse("astar+fixed")
    with pytest.raises(ValueError, match="camera policy"):
        Agent.parse("fbe+spiral")


def test_planner_needs_its_mapper(house):
    with pytest.raises(ValueError, match="anticipated"):
        _planner_env(house, "occant", "depth")


@pytest.mark.parametrize(
    "arguments, words",
    [
        (["--agents", "astar+fixed"], "navigation policy"),
        (["--num-goals", "4"], "--num-goals"),
        (["--family", "transfer", "--split", "train"], "no shipped episode set"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(arguments, words, capsys):
    assert evaluate.main(arguments + ["--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert words in error and "\n" not in error and "Traceback" not in error


def test_cli_rejects_an_episode_set_for_another_n(tmp_path, capsys):
    path = evaluate.episode_set_for("transfer", "test", 2).save(tmp_path / "two.npz")
    assert evaluate.main(["--family", "transfer", "--episodes", str(path), "--num-goals", "3", "--no-progress"]) == 2
    assert "N=2" in capsys.readouterr().err


def test_cli_scores_an_agent_and_writes_tables(tmp_path, capsys):
    out = tmp_path / "table"
    code = evaluate.main(["--agents", "oracle+fixed", "--family", "transfer", "--num-goals", "1", "--num-episodes",
                          "4", "--seeds", "0", "--steps", "120", "--out", str(out), "--no-progress"])
    assert code == 0
    assert "oracle+fixed" in out.with_suffix(".md").read_text()
    result = json.loads(out.with_suffix(".json").read_text())["results"][0]
    assert result["found_rule"] == "oracle" and len(result["per_episode"]["spl"]) == 4
    # The reference's goal rule, by name on the command line and in the table's header.
    code = evaluate.main(["--agents", "oracle+fixed", "--family", "transfer", "--num-goals", "1", "--num-episodes",
                          "4", "--seeds", "0", "--steps", "120", "--out", str(out), "--no-progress",
                          "--found-rule", "agent"])
    assert code == 0 and "called by the agent" in out.with_suffix(".md").read_text()
