"""``python -m experiments.paper``: lists its steps, and its cheap steps rebuild the committed tables."""

import json
import shutil
from pathlib import Path

from experiments import paper

RESULTS = Path(__file__).resolve().parent.parent / "experiments" / "results"


def _body(text):
    """A written table without its Command line (which names the output folder)."""
    return "\n".join(line for line in text.splitlines() if not line.startswith("Command: "))


def test_list_names_every_step_and_the_gpu_commands(capsys):
    assert paper.main(["--list"]) == 0
    out = capsys.readouterr().out
    for step in paper.STEPS:
        assert step.name in out
    assert "bash experiments/gpu_session.sh train" in out
    assert "python -m experiments.planner_table --family houseexpo" in out  # read from the table's header


def test_cheap_steps_rebuild_the_committed_tables(tmp_path, monkeypatch):
    monkeypatch.chdir(RESULTS.parent.parent)  # the runs are read from experiments/results/runs
    for path in RESULTS.glob("*.json"):
        shutil.copy(path, tmp_path / path.name)
    assert paper.main(["--steps", "planner-tables", "expo-tables", "--results", str(tmp_path),
                       "--images", str(tmp_path / "images")]) == 0
    for name in ("table3_houseexpo.md", "table3_transfer.md", "table1_planners.md", "table2_ablations.md",
                 "table3_with_expo.md", "motor_use.md", "all_runs.md"):
        assert _body((tmp_path / name).read_text()) == _body((RESULTS / name).read_text()), name
    assert (tmp_path / "expo_learning_curves.png").stat().st_size > 0


def test_every_table_the_planner_step_draws_has_its_picture_committed():
    # `make paper` draws a curves figure beside each evaluation table; a missing one would be a new file.
    missing = [path.with_suffix(".png").name for path in paper.evaluation_tables(RESULTS)
               if not path.with_suffix(".png").exists()]
    assert not missing, f"make paper draws these beside their tables; run it and commit them: {missing}"


def test_the_cartpole_check_compares_what_a_run_learns_not_its_times():
    from experiments import ppo_cartpole

    committed = json.loads((RESULTS / "ppo_cartpole.json").read_text())
    again = json.loads(json.dumps(committed))
    for row in again["results"]:
        row["wall_seconds"] *= 3  # another machine's times
    assert ppo_cartpole.differences(again, committed) == []
    again["results"][1]["frames_to_target"] += 512
    assert ppo_cartpole.differences(again, committed) == [
        f"seed 1 frames_to_target: {committed['results'][1]['frames_to_target'] + 512} here, "
        f"{committed['results'][1]['frames_to_target']} committed"]
    assert str(paper.SCRATCH) in next(step.writes for step in paper.STEPS if step.name == "ppo-cartpole")
