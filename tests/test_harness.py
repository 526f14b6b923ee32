"""The benchmark harness keeps the rows measured when a time limit stops the run; the benchmarks parse and check."""

import json
import os
import signal

import pytest

from benchmarks.harness import ResultWriter, command_line, keeping_rows


@pytest.mark.parametrize("signal_number", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("sigint_ignored", [False, True])
def test_keeping_rows_survives_the_time_limits_signal(signal_number, sigint_ignored, tmp_path):
    # A background job of a non-interactive shell (and a pytest-xdist worker) starts with SIGINT ignored.
    outer = signal.signal(signal.SIGINT, signal.SIG_IGN if sigint_ignored else signal.default_int_handler)
    try:
        writer = ResultWriter("harness_test", ["variant", "steps_per_second"], tmp_path)
        before = {number: signal.getsignal(number) for number in (signal.SIGTERM, signal.SIGINT)}
        with keeping_rows(writer):
            writer.add(variant="first", steps_per_second=1.0)
            os.kill(os.getpid(), signal_number)  # what `timeout` (TERM) or a stage's limit (INT) sends
            writer.add(variant="never measured", steps_per_second=2.0)
        assert [record["variant"] for record in writer.records] == ["first"]
        assert {number: signal.getsignal(number) for number in before} == before
    finally:
        signal.signal(signal.SIGINT, outer)


def test_a_killed_run_leaves_its_rows_and_the_next_run_keeps_them(tmp_path):
    # A process killed between two rows (SIGKILL: no handler runs, write() never comes).
    killed = ResultWriter("harness_test", ["variant", "steps_per_second"], tmp_path)
    killed.add(variant="row of the killed run", steps_per_second=210802.0)
    del killed
    assert not (tmp_path / "harness_test.md").exists()
    assert "row of the killed run | 210,802" in (tmp_path / "harness_test.partial.md").read_text()

    writer = ResultWriter("harness_test", ["variant", "steps_per_second"], tmp_path)
    assert not any(path.name.startswith("harness_test.partial") for path in tmp_path.iterdir())
    writer.add(variant="row of the next run", steps_per_second=1.0)
    writer.write()
    text = (tmp_path / "harness_test.md").read_text()
    assert text.index("cut off") < text.index("row of the killed run") < text.index("row of the next run")
    assert text.count("## ") == 2 and "cut off" not in text.split("row of the killed run")[1]
    rows = [json.loads(line)["variant"] for line in (tmp_path / "harness_test.jsonl").read_text().splitlines()]
    assert rows == ["row of the killed run", "row of the next run"]
    assert sorted(path.name for path in tmp_path.iterdir()) == ["harness_test.jsonl", "harness_test.md"]


def test_the_command_carries_xlas_flags_when_they_were_set(tmp_path, monkeypatch):
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    assert command_line().startswith("python -m ")
    monkeypatch.setenv("XLA_FLAGS", "--xla_gpu_enable_command_buffer=FUSION,WHILE --xla_gpu_graph_min_graph_size=1")
    writer = ResultWriter("harness_test", ["variant"], tmp_path)
    writer.add(variant="with flags")
    markdown, _ = writer.write()
    assert ("Command: `XLA_FLAGS='--xla_gpu_enable_command_buffer=FUSION,WHILE --xla_gpu_graph_min_graph_size=1' "
            "python -m ") in markdown.read_text()


def test_layout_setting_traces_the_step_in_the_named_layout_and_labels_the_row():
    from benchmarks.env import layout_setting, main
    from jaxcam import geodesic

    backend = geodesic.sweep_layout()
    setting, suffix = layout_setting(None)
    with setting:
        assert geodesic.sweep_layout() == backend and suffix == ""
    setting, suffix = layout_setting(0)
    with setting:
        assert geodesic.sweep_layout().active_chunks == 0
        assert geodesic.sweep_layout().batch_minor == backend.batch_minor  # the backend's other settings kept
    assert geodesic.sweep_layout() == backend  # restored after the row
    assert "nothing left out" in suffix and "active_chunks=0" in suffix
    assert layout_setting(4)[1] == ", skips in 4 chunks (active_chunks=4)"
    setting, suffix = layout_setting(None, "pallas")
    with setting:
        assert geodesic.sweep_layout().sweep_kernel == "pallas" and not geodesic.sweep_layout().batch_minor
        assert geodesic.sweep_layout().active_chunks == backend.active_chunks
    assert suffix == ", sweep kernel pallas" and geodesic.sweep_layout() == backend
    with pytest.raises(SystemExit) as error:  # argparse's exit code 2, before anything is built
        main(["--active-chunks", "-1"])
    assert error.value.code == 2


def test_a_free_octile_line_is_the_geodesic_distance_of_its_end():
    """benchmarks.settled's bound, against the bounded wavefront on random blocks: where one octile line to a cell
    is free (no corner cut), the cell's geodesic distance is the line's octile length; walls and a cut corner
    block the line."""
    import jax.numpy as jnp
    import numpy as np

    from benchmarks.settled import octile_line_free
    from jaxcam import geodesic

    radius, centre = 10, np.array([10, 10])
    rows, cols = np.meshgrid(np.arange(21), np.arange(21), indexing="ij")
    ends = jnp.asarray(np.stack([rows.ravel(), cols.ravel()], -1), jnp.int32)
    length = np.abs(np.asarray(ends) - centre)
    octile = length.max(1) - length.min(1) + np.sqrt(2) * length.min(1)
    checked = 0
    for seed in range(6):
        free = np.random.default_rng(seed).random((21, 21)) > 0.15
        free[10, 10] = True
        line = np.asarray(octile_line_free(jnp.asarray(free), jnp.asarray(centre, jnp.int32), ends, radius))
        window, _ = geodesic.bounded_distance_field(jnp.asarray(free), jnp.asarray(centre, jnp.int32), radius, 1.0)
        distance = np.asarray(window).ravel()
        within = line & (octile <= radius)  # the bounded wavefront's distances end at R
        np.testing.assert_allclose(distance[within], octile[within], rtol=1e-5)
        checked += within.sum()
    assert checked > 300  # the lines do cross these blocks
    wall = np.ones((21, 21), bool)
    wall[:, 14] = False
    wall[9, 10] = False  # beside the diagonal step from (10, 10) to (9, 11): that step would cut its corner
    line = octile_line_free(jnp.asarray(wall), jnp.asarray(centre, jnp.int32),
                            jnp.asarray([[10, 20], [20, 0], [9, 11], [10, 13]], jnp.int32), radius)
    assert np.asarray(line).tolist() == [False, True, False, True]


def test_heuristic_kernel_benchmark_checks_its_variants_agree_and_writes_rows(tmp_path, monkeypatch):
    from benchmarks import harness, heuristic_kernel

    monkeypatch.setattr(harness, "RESULTS_DIRECTORY", tmp_path)
    heuristic_kernel.main(["--num-envs", "2", "--ball-chunks", "9", "4", "--repeats", "1"])
    rows = [json.loads(line) for line in (tmp_path / "heuristic_kernel.jsonl").read_text().splitlines()]
    assert [row["kernel"] for row in rows] == ["bounded, 9 squares", "bounded, 4 squares", "distance_field cut at R"]
    assert all(row["us_per_env"] > 0 for row in rows)
    with pytest.raises(SystemExit) as error:
        heuristic_kernel.main(["--ball-chunks", "0"])
    assert error.value.code == 2
