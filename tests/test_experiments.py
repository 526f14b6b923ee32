"""The experiment scripts that turn runs into tables: missing runs are named, never filled in."""

import json

import numpy as np
import pytest

from experiments import camera_reward_terms, expo_tables


def _table_body(text):
    """A written table without the command line that made it."""
    return text.split("\n\n", 2)[2]


def _summary(agent, family, spl, **extra):
    row = {"agent": agent, "family": family, "split": "test", "num_goals": 3, "num_episodes": 1000,
           "seeds": [0, 1, 2, 3, 4], "num_steps": 500}
    for metric in expo_tables.METRICS:
        row[metric], row[f"{metric}_std"] = spl, 0.5
    return {**row, **extra}


def test_expo_tables_name_missing_runs_and_list_every_run(tmp_path):
    runs, results = tmp_path / "runs", tmp_path / "results"
    run = runs / "expo-occant"
    run.mkdir(parents=True)
    (run / "config.json").write_text("{}")
    (run / "metrics.jsonl").write_text(json.dumps({"frames": 16384, "episode_return": -10.0, "success": 0.5,
                                                   "spl": 0.4, "motor_use": 0.6, "episodes_done": 3}) + "\n")
    (run / "final_houseexpo.json").write_text(json.dumps(
        {"results": [_summary("occant+expo", "houseexpo", 57.6, camera_return=-81.1)]}))
    results.mkdir()
    (results / "table3_houseexpo.json").write_text(json.dumps(
        {"results": [_summary("occant+fixed", "houseexpo", 69.1), _summary("oracle+fixed", "houseexpo", 100.0)]}))

    assert expo_tables.main(["--runs", str(runs), "--results", str(results)]) == 0

    table1 = (results / "table1_planners.md").read_text()
    assert "| occant + EXPO | 57.6 ± 0.5" in table1
    assert "| fbe + EXPO | not run" in table1  # never filled in
    assert "| occant (fixed camera) | 69.1 ± 0.5" in table1
    all_runs = (results / "all_runs.md").read_text()
    assert "| expo-occant | `--agent occant+expo` | 57.6 | 57.6 | 57.6 | -81.1 | not run |" in all_runs
    assert "occant+fixed (rule-based)" in all_runs and "oracle" not in all_runs
    assert (results / "runs" / "expo-occant" / "final_houseexpo.json").exists()
    # Rebuilding from the copies kept as evidence gives the same tables.
    assert expo_tables.main(["--runs", str(results / "runs"), "--results", str(results)]) == 0
    assert _table_body((results / "table1_planners.md").read_text()) == _table_body(table1)


def test_expo_tables_set_the_seeded_run_beside_rule_cameras_on_its_own_episodes(tmp_path):
    runs, results = tmp_path / "runs", tmp_path / "results"
    run = runs / expo_tables.SEEDED_RUN
    same = {"num_episodes": 2, "seeds": [0, 1], "episode_set": "abc", "camera_return": 600.0, "camera_return_std": 1.0}
    for seed, spls in enumerate(([0.8, 0.6], [0.9, 0.7], [1.0, 0.8])):
        (run / f"seed-{seed}").mkdir(parents=True)
        (run / f"seed-{seed}" / "final_houseexpo.json").write_text(json.dumps({"results": [_summary(
            "occant+expo", "houseexpo", 100 * np.mean(spls), **same,
            per_episode={"spl": spls, "success": [1.0, 1.0]})]}))
    (run / "config.json").write_text("{}")
    (run / "metrics.jsonl").write_text(json.dumps({"frames": 16384, "episode_return": 10.0, "success": 0.5,
                                                   "spl": 0.4, "motor_use": 0.2, "episodes_done": 3}) + "\n")
    (run / "final_houseexpo.json").write_text(json.dumps(
        {"results": [_summary("occant+expo (3 training seeds)", "houseexpo", 80.0, **same, training_seeds=[0, 1, 2])]}))
    results.mkdir()
    fixed = _summary("occant+fixed", "houseexpo", 55.0, **same, per_episode={"spl": [0.7, 0.4], "success": [1.0, 0.0]})
    other = _summary("occant+heuristic", "houseexpo", 50.0, **{**same, "episode_set": "other"})
    fbe_fixed = _summary("fbe+fixed", "houseexpo", 45.0, **same, per_episode={"spl": [0.5, 0.5], "success": [1.0, 0.0]})
    (results / "expo_3seeds_baseline_houseexpo.json").write_text(json.dumps({"results": [fixed, other, fbe_fixed]}))

    assert expo_tables.main(["--runs", str(runs), "--results", str(results)]) == 0

    text = (results / "expo_3seeds.md").read_text()
    # SPL per episode: the seeds' mean 0.9 and 0.7 against 0.7 and 0.4: +20 and +30 points, mean +25, s.e. 5.
    assert "| **occant+expo, 3 training seeds** | 80.0 ± 0.5" in text and "| +25.0 ± 5.0 | +50.0 ± 50.0 | - |" in text
    assert "| occant+expo, training seed 2 | 90.0 ± 0.5" in text and "| +35.0 ± 5.0 |" in text
    assert "| occant+fixed | 55.0 ± 0.5" in text and "| - | - | - |" in text
    assert "occant+heuristic" not in text  # evaluated on other episodes: left out, never compared
    assert "## EXPO + occant: large test\n\nnot run" in text
    assert "## EXPO + fbe: houseexpo test\n\nnot run" in text and "fbe+fixed" not in text  # each planner its own rules
    assert (results / "runs" / expo_tables.SEEDED_RUN / "seed-1" / "final_houseexpo.json").exists()
    assert (results / "expo_3seeds.png").stat().st_size > 0 and not (results / "expo_fbe_3seeds.png").exists()

    # The fbe run is set beside fbe's fixed camera, not occant's: 0.8 and 0.6 against 0.5 and 0.5.
    _seeded_run(runs, expo_tables.SEEDED_RUNS["fbe"], [18.0, 19.0, 20.0], [[0.8, 0.6]] * 3)
    assert expo_tables.main(["--runs", str(runs), "--results", str(results)]) == 0
    fbe = (results / "expo_3seeds.md").read_text().split("## EXPO + fbe: houseexpo test")[1].split("##")[0]
    assert "| fbe+fixed | 45.0 ± 0.5" in fbe and "| **fbe+expo, 3 training seeds** |" in fbe
    assert "| +20.0 ± 10.0 |" in fbe and "occant+" not in fbe
    assert (results / "expo_fbe_3seeds.png").stat().st_size > 0


def _seeded_run(runs, name, motor_uses, spls, episode_set="abc"):
    """A 3-seed run's final houseexpo files: each seed's motor use and per-episode SPL, and their summary."""
    same = {"num_episodes": 2, "seeds": [0, 1], "episode_set": episode_set, "camera_return": 600.0,
            "camera_return_std": 1.0}
    for seed, (motor_use, spl) in enumerate(zip(motor_uses, spls, strict=True)):
        (runs / name / f"seed-{seed}").mkdir(parents=True)
        row = _summary("occant+expo", "houseexpo", 100 * np.mean(spl), **same,
                       per_episode={"spl": spl, "success": [1.0, 1.0]})
        row["motor_use"] = motor_use
        (runs / name / f"seed-{seed}" / "final_houseexpo.json").write_text(json.dumps({"results": [row]}))
    summary = _summary("occant+expo (3 training seeds)", "houseexpo", 70.0, **same, training_seeds=[0, 1, 2])
    summary["motor_use"] = float(np.mean(motor_uses))
    (runs / name / "config.json").write_text("{}")
    (runs / name / "final_houseexpo.json").write_text(json.dumps({"results": [summary]}))


def test_motor_use_compares_the_seeded_runs_with_and_without_the_turn_penalty_on_the_same_episodes(tmp_path):
    runs, results = tmp_path / "runs", tmp_path / "results"
    _seeded_run(runs, expo_tables.SEEDED_RUN, [18.0, 19.0, 20.0], [[0.8, 0.6]] * 3)
    _seeded_run(runs, expo_tables.UNPENALISED_RUN, [30.0, 21.0, 36.0], [[0.9, 0.6], [0.9, 0.6], [0.9, 0.9]])
    results.mkdir()

    assert expo_tables.main(["--runs", str(runs), "--results", str(results)]) == 0

    text = (results / "motor_use.md").read_text()
    assert "| occant+expo, without the turn penalty (3 seeds) | 29.0 ± 0.5" in text and "| 30.0, 21.0, 36.0 |" in text
    assert "x1.53 of that with it" in text  # 29 / 19
    assert "every seed without it is above every seed with it (21.0 against 20.0)" in text
    # SPL per episode, the seeds' mean: 0.9 and 0.7 without against 0.8 and 0.6 with: +10 points each, s.e. 0.
    assert "SPL +10.0 ± 0.0, success +0.0 ± 0.0" in text
    assert (results / "motor_use.png").stat().st_size > 0

    _seeded_run(tmp_path / "other", expo_tables.SEEDED_RUN, [18.0, 19.0, 20.0], [[0.8, 0.6]] * 3)
    _seeded_run(tmp_path / "other", expo_tables.UNPENALISED_RUN, [30.0] * 3, [[0.9, 0.6]] * 3, episode_set="xyz")
    (results / "motor_use.png").unlink()
    assert expo_tables.main(["--runs", str(tmp_path / "other"), "--results", str(results)]) == 0
    assert "not compared: the two runs were evaluated on different episodes" in (results / "motor_use.md").read_text()
    assert not (results / "motor_use.png").exists()  # nor drawn side by side


def test_expo_tables_without_runs_exits_2(tmp_path, capsys):
    assert expo_tables.main(["--runs", str(tmp_path / "none"), "--results", str(tmp_path)]) == 2
    assert "no training run" in capsys.readouterr().err


def test_camera_action_given_navigation_counts_live_steps_only():
    # Two episodes x 4 steps; the second episode ends after 2 steps (its last 2 steps must not count).
    records = {"navigation_action": np.array([[0, 1, 2, 0], [1, 1, 0, 0]]),
               "camera_action": np.array([[0, 1, 2, 1], [1, 0, 2, 2]])}
    live = np.array([[True, True, True, True], [True, True, False, False]])
    table = camera_reward_terms.action_given_navigation(records, live)
    assert table["FORWARD"] == pytest.approx({"share": 100 * 2 / 6, "KEEP": 50.0, "LEFT": 50.0, "RIGHT": 0.0})
    assert table["LEFT"] == pytest.approx({"share": 100 * 3 / 6, "KEEP": 100 / 3, "LEFT": 200 / 3, "RIGHT": 0.0})
    assert table["RIGHT"]["RIGHT"] == 100.0
    row = {"camera_action_given_navigation_action": table, "episode_length": 3.0, "collisions": 0.5}
    text = camera_reward_terms.action_markdown({"fixed": row})
    assert "| fixed | 33 / 50 / 17 | 3 | 0.5 | 50 / 50 / 0 | 33 / 67 / 0 | 0 / 0 / 100 |" in text


def test_headroom_bins_episodes_by_area_and_measures_gains():
    from experiments.headroom import headroom_table

    areas = np.array([10.0, 20.0, 30.0, 40.0])
    fixed = {"agent": "occant+fixed", "per_episode": {"spl": [0.5, 0.5, 0.5, 0.5], "success": [1, 1, 0, 0]}}
    heuristic = {"agent": "occant+heuristic", "per_episode": {"spl": [0.5, 0.5, 0.7, 0.9], "success": [1, 1, 1, 1]}}
    table = headroom_table([fixed, heuristic], areas, 2, lambda agent: agent.split("+")[0] + "+fixed")
    rows = {(row["agent"], row["bin"]): row for row in table["rows"]}
    assert rows[("occant+heuristic", 0)]["episodes"] == 2
    assert rows[("occant+heuristic", 0)]["spl_gain"] == pytest.approx(0.0)
    assert rows[("occant+heuristic", 1)]["spl_gain"] == pytest.approx(30.0)
    assert rows[("occant+heuristic", 1)]["success_gain"] == pytest.approx(100.0)
    assert rows[("occant+fixed", 1)]["spl_gain"] == pytest.approx(0.0)


def test_headroom_refuses_a_table_without_its_baseline(tmp_path, capsys):
    from experiments import headroom

    table = tmp_path / "table.json"
    row = {"agent": "occant+heuristic", "family": "houseexpo", "split": "test", "num_goals": 3, "num_episodes": 4,
           "seeds": [0], "per_episode": {"spl": [0.5] * 4, "success": [1] * 4}}
    table.write_text(json.dumps({"results": [row]}))
    assert headroom.main(["--table", str(table), "--out", str(tmp_path / "headroom")]) == 2
    error = capsys.readouterr().err
    assert "no fixed-camera row" in error and "\n" not in error.strip()
    assert not (tmp_path / "headroom.md").exists()


def test_robustness_settings_and_a_missing_checkpoint(tmp_path, capsys):
    import argparse

    from experiments import robustness

    arguments = argparse.Namespace(forward_noise=0.05, turn_noise_degrees=5.0, depth_noise=0.1, pose_noise=0.08)
    assert robustness.setting_options("grid", arguments) == ("grid", {})
    assert robustness.setting_options("actuation", arguments) == (
        "grid", {"forward_noise": 0.05, "turn_noise_degrees": 5.0})
    assert robustness.setting_options("mjx", arguments) == ("mjx", {})
    assert robustness.main(["--settings", "grid", "--checkpoint", str(tmp_path / "missing"), "--out",
                            str(tmp_path / "rows")]) == 2
    assert "no training run" in capsys.readouterr().err


def _write_seeds(run, curves):
    for seed, values in enumerate(curves):
        folder = run / f"seed-{seed}"
        folder.mkdir(parents=True)
        rows = [{"frames": 1000 * (index + 1), "mean_reward": value, "episode_return": value, "spl": value,
                 "success": value} for index, value in enumerate(values)]
        (folder / "metrics.jsonl").write_text("\n".join(json.dumps(row) for row in rows) + "\n")


def test_bucket_curve_tells_seed_noise_from_a_shift(tmp_path):
    from experiments import bucket_curve

    rng = np.random.default_rng(0)
    padded = rng.normal(0.0, 1.0, (3, 40))
    _write_seeds(tmp_path / "same" / bucket_curve.RUNS[0], padded)
    _write_seeds(tmp_path / "same" / bucket_curve.RUNS[1], rng.normal(0.0, 1.0, (3, 40)))
    _write_seeds(tmp_path / "shifted" / bucket_curve.RUNS[0], padded)
    _write_seeds(tmp_path / "shifted" / bucket_curve.RUNS[1], rng.normal(5.0, 1.0, (3, 40)))
    same = bucket_curve.compare(*(bucket_curve.read_seeds(tmp_path / "same" / name) for name in bucket_curve.RUNS))
    shifted = bucket_curve.compare(*(bucket_curve.read_seeds(tmp_path / "shifted" / name)
                                     for name in bucket_curve.RUNS))
    assert len(same["spl"]["points"]) == 40 and same["spl"]["seeds"] == [3, 3]
    assert same["spl"]["within_noise_share"] > 0.8
    assert shifted["spl"]["within_noise_share"] < 0.2
    assert bucket_curve.main(["--runs", str(tmp_path / "same"), "--out", str(tmp_path / "curve")]) == 0
    assert "within seed noise" in (tmp_path / "curve.md").read_text()
    assert bucket_curve.main(["--runs", str(tmp_path / "missing"), "--out", str(tmp_path / "curve")]) == 2


def test_the_training_runs_files_parse():
    import shlex

    from jaxcam.training import parse_arguments

    for runs_file in ("experiments/expo_runs.txt", "experiments/end_to_end_runs.txt"):
        for line in open(runs_file):
            if line.strip() and not line.startswith("#"):
                name, *options = shlex.split(line)
                parse_arguments(["--out", f"runs/{name}", *options]).validate()


@pytest.mark.slow  # two evaluation sweeps compiled; the planners' equivalence is test_agents.py's
def test_step_cost_scores_both_planners_on_the_same_episodes(tmp_path):
    """experiments.step_cost end to end on two episodes: each planner's row, and the incremental one's
    change against the exact one. On the procgen family: its 128-cell houses step faster than HouseExpo's plans
    (48 against 75 s for this test alone on the 2-core box)."""
    from experiments import step_cost

    out = tmp_path / "step_cost"
    assert step_cost.main(["--agents", "occant+fixed", "--planners", "exact:1", "incremental:2", "--num-episodes",
                           "2", "--batch-size", "2", "--family", "procgen", "--out", str(out)]) == 0
    rows = json.loads(out.with_suffix(".json").read_text())
    assert [(row["agent"], row["planner"]) for row in rows] == [("occant+fixed", "exact:1"),
                                                               ("occant+fixed", "incremental:2")]
    assert all(row["found_rule"] == "agent" for row in rows) and rows[1]["spl_change"] is not None
    assert "| occant+fixed | incremental:2 |" in out.with_suffix(".md").read_text()


def _preset_summary(agent, **metrics):
    row = {"agent": agent, "num_goals": 3, "num_episodes": 2, "episode_set": "abc", "num_steps": 500,
           "device": "cpu", "found_rule": "agent"}
    for name in ("camera_return", "spl", "success", "motor_use"):
        row[name], row[f"{name}_std"] = metrics.get(name, 0.0), 0.0
    return row


def test_cpu_preset_rows_are_means_over_training_seeds_and_judged_against_fixed():
    from experiments import cpu_preset

    fixed = _preset_summary("occant+fixed", camera_return=600.0, spl=70.0)
    seeds = [dict(_preset_summary(f"occant+expo (r/seed-{seed})", camera_return=value, spl=spl), run="r",
                  training_seed=f"seed-{seed}") for seed, value, spl in ((0, 700.0, 60.0), (1, 500.0, 80.0))]
    row = cpu_preset.run_row("r", seeds)
    assert row["camera_return"] == 600.0 and row["camera_return_std"] == 100.0 and row["spl"] == 70.0
    assert cpu_preset.verdict(row, fixed) == "not held"  # equal is not above
    assert cpu_preset.verdict({**row, "spl": 71.0}, fixed) == "held in SPL only"
    assert cpu_preset.verdict({**row, "spl": 71.0, "camera_return": 601.0}, fixed) == "held"
    table = cpu_preset.markdown([fixed], {"r": seeds}, [0], [0, 1], "python -m experiments.cpu_preset --runs r")
    assert "| **EXPO (r, 2 training seeds)** | 600.0 ± 100.0 | 70.0 ± 10.0 |" in table
    assert "| r/seed-1 | 500.0 ± 0.0 | 80.0 ± 0.0 |" in table


def test_cpu_preset_refuses_a_run_without_a_policy(tmp_path, capsys):
    from experiments import cpu_preset

    assert cpu_preset.main(["--runs", str(tmp_path), "--out", str(tmp_path / "table")]) == 2
    assert "holds no trained policy" in capsys.readouterr().err


def _training_start(directory, entropies, motor_uses, returns):
    directory.mkdir(parents=True)
    records = [{"update": index + 1, "frames": 100 * (index + 1), "entropy": entropy, "motor_use": motor,
                "episode_return": value, "episodes_done": 0 if value is None else 1}
               for index, (entropy, motor, value) in enumerate(zip(entropies, motor_uses, returns, strict=True))]
    for record in records:  # an update in which no episode ended carries zeros (train's logs)
        if record["episode_return"] is None:
            record["episode_return"], record["motor_use"] = 0.0, 0.0
    (directory / "metrics.jsonl").write_text("\n".join(json.dumps(record) for record in records) + "\n")


def test_training_starts_tabulate_each_seed_by_fifths_beside_its_held_out_return(tmp_path, capsys):
    from experiments import training_starts

    run = tmp_path / "run-a"
    # Ten updates: fifths of two. The episode metrics count only the updates in which episodes ended.
    _training_start(run / "seed-0", [0.4] * 2 + [0.2] * 8, [0.1] * 10, [10.0, None] + [30.0] * 8)
    _training_start(run / "seed-1", [0.4] * 10, [0.3] * 10, [5.0] * 10)
    table = tmp_path / "table.json"
    table.write_text(json.dumps({"results": [
        {"agent": "occant+fixed", "camera_return": 100.0},
        {"agent": "occant+expo", "run": "run-a", "training_seed": "seed-0", "camera_return": 150.0}]}))
    out = tmp_path / "starts"
    assert training_starts.main(["--runs", str(run), "--tables", str(table), "--out", str(out)]) == 0
    text = out.with_suffix(".md").read_text()
    assert "| run-a | seed-0 | 10 | 0.40 / 0.20 / 0.20 / 0.20 / 0.20 | 10.0 / 10.0 / 10.0 / 10.0 / 10.0 | " \
           "10 / 30 / 30 / 30 / 30 | 150.0 |" in text
    assert "| run-a | seed-1 | 10 | 0.40 / 0.40 / 0.40 / 0.40 / 0.40 | 30.0 / 30.0 / 30.0 / 30.0 / 30.0 | " \
           "5 / 5 / 5 / 5 / 5 | - |" in text  # no held-out row for this seed
    assert "same episodes: 100.0" in text and out.with_suffix(".png").exists()

    other = tmp_path / "other.json"
    other.write_text(json.dumps({"results": [{"agent": "occant+fixed", "camera_return": 90.0}]}))
    assert training_starts.main(["--runs", str(run), "--tables", str(table), str(other), "--out", str(out)]) == 2
    assert "fixed cameras differ" in capsys.readouterr().err
    assert training_starts.main(["--runs", str(tmp_path / "missing"), "--out", str(out)]) == 2
    assert "no such run directory" in capsys.readouterr().err


def test_training_starts_heading_table_orders_the_headings_from_right_round_to_left():
    from experiments import training_starts

    shares = [0.5, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25]  # ahead, one left, one right
    lines = training_starts.heading_lines([{"run": "r", "seed": "seed-0", "relative_headings": shares}], 8)
    header = next(line for line in lines if line.startswith("| run"))
    names = header.strip("| ").split(" | ")
    assert names[2:5] == ["-150", "-120", "-90"] and names[-1] == "+180"
    row = lines[-1].strip("| ").split(" | ")
    assert row[names.index("-30")] == "25" and row[names.index("+30")] == "25" and row[names.index("+0")] == "50"
    assert training_starts.heading_lines([{"run": "r", "seed": "seed-0"}], 8) == []  # no seed played


def test_camera_phases_split_the_evaluated_episodes_steps_into_search_and_approach(tmp_path):
    """experiments.camera_phases on two procgen episodes: the agent's SPL and progress are the evaluator's on the
    same episodes and seed (the same episodes were played), every step until the end is searching or approaching,
    and the moving camera is off the body's heading on some of them."""
    from experiments import camera_phases
    from jaxcam.episodes import subset
    from jaxcam.evaluate import Evaluator, episode_set_for
    from jaxcam.scenario import ScenarioConfig

    out = tmp_path / "phases"
    assert camera_phases.main(["--agents", "fbe+heuristic", "--family", "procgen", "--num-episodes", "2",
                               "--batch-size", "2", "--num-buckets", "1", "--out", str(out)]) == 0
    (row,) = json.loads(out.with_suffix(".json").read_text())
    summary = Evaluator("fbe+heuristic", ScenarioConfig(family="procgen", split="test", num_goals=3),
                        subset(episode_set_for("procgen", "test", 3), 2), batch_size=2, progress=False)((0,))
    for name in ("spl", "progress"):
        np.testing.assert_allclose(np.asarray(summary["per_episode"][name]) * 100, row["per_episode"][name],
                                   atol=0.01)  # the summary's per-episode values are rounded
    assert row["progress"] > 0  # a goal was found: the comparison is not of zeros
    steps = np.add(row["per_episode"]["search"], row["per_episode"]["approach"])
    success = np.asarray(row["per_episode"]["success"]) > 0
    assert np.all((steps > 0) & (steps <= 500)) and np.all(steps[success] < 500)  # the budget: 500 steps
    assert 0 < row["camera_away"] < steps.mean() and row["spl_change"] is None
    assert 0 < row["goal_switches"] < steps.mean()  # the exact planner's frontier fields are read
    assert "| fbe+heuristic |" in out.with_suffix(".md").read_text()


def test_camera_phases_name_a_missing_run_and_its_fix(tmp_path, capsys):
    from experiments import camera_phases

    assert camera_phases.main(["--runs", str(tmp_path / "none"), "--out", str(tmp_path / "phases")]) == 2
    assert capsys.readouterr().err.strip() == (f"error: no training run at {tmp_path / 'none'}; train one with "
                                               f"`python -m jaxcam.train --out {tmp_path / 'none'}`")
    assert not (tmp_path / "phases.md").exists()


@pytest.mark.slow  # a second sweep compiled; the rule agents' case above checks the counts
def test_camera_phases_play_a_trained_camera_from_its_run_directory(tmp_path, untrained_run):
    from experiments import camera_phases

    run = untrained_run("fbe+expo")  # zero weights: the camera samples uniformly
    out = tmp_path / "phases"
    assert camera_phases.main(["--agents", "fbe+fixed", "--runs", str(run), "--family", "procgen", "--num-episodes",
                               "2", "--batch-size", "2", "--num-buckets", "1", "--num-steps", "40",
                               "--out", str(out)]) == 0
    fixed, learned = json.loads(out.with_suffix(".json").read_text())
    assert learned["agent"].startswith("fbe+expo (") and learned["spl_change"] is not None  # paired with fbe+fixed
    assert fixed["camera_away"] == 0 < learned["camera_away"]
