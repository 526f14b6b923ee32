"""Envs spread over devices give the same training update and the same evaluation as on one device.

The check runs in a fresh process with 4 CPU devices (``XLA_FLAGS=--xla_force_host_platform_device_count=4``
must be set before JAX starts), see tests/scripts/sharded_update.py.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from jaxcam import distributed

ROOT = Path(__file__).resolve().parent.parent


def _sharded(*parts: str) -> dict:
    """The JSON report of tests/scripts/sharded_update.py's ``parts``, run in a process with 4 CPU devices."""
    # LLVM's optimisation level 0: the process compiles far more than it runs (8 envs x 8 steps), and its programs
    # compiled 1.4x faster (208 -> 145 s alone on the 2-core box; performance.md, "The test suite"). The whole
    # suite at level 0 was slower: the tests that run long paid more than the compiles saved.
    environment = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(ROOT),
                   "XLA_FLAGS": "--xla_force_host_platform_device_count=4 --xla_backend_optimization_level=0"}
    result = subprocess.run([sys.executable, str(ROOT / "tests" / "scripts" / "sharded_update.py"), *parts], cwd=ROOT,
                            env=environment, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def report():
    # The evaluation's part (about a minute of compiling on the 2-core box) is the slow suite's, below.
    return _sharded("update", "bucketed")


def test_one_update_on_four_devices_equals_one_device(report):
    assert report["devices"] == 4
    assert report["spread"] == 4  # the env state really was split over the four devices
    assert report["parameter_difference"] <= 1e-5 * max(1.0, report["parameter_scale"])
    single, sharded = report["loss"]
    assert abs(single - sharded) <= 1e-4 * max(1.0, abs(single))


@pytest.mark.slow
def test_evaluation_metrics_are_identical_on_four_devices():
    report = _sharded("evaluation")
    single, sharded = report["metrics"]
    assert single["success"] > 0  # episodes ended, so the metrics were really taken
    assert single == sharded
    # Explored area sums cells in float32; XLA may vectorise a 2-env shard otherwise than 8 envs.
    assert report["curve_difference"]["explored_area"] <= 1e-2
    assert report["curve_difference"]["all_goals_seen"] == 0 and report["curve_difference"]["success_by_step"] == 0


def test_a_bucketed_env_on_each_devices_share_steps_the_same_envs(report):
    # distributed.PerDeviceEnv: each of the 4 devices steps its share of both buckets alone; the same envs (in
    # its device-major order) get the same observations and rewards as on one device.
    assert report["bucketed_spread"] == 4
    assert report["bucketed_difference"] <= 1e-5


def test_device_count_errors_name_the_fix():
    with pytest.raises(ValueError, match=r"--devices must be in \[1, "):
        distributed.make_mesh(0)
    mesh = distributed.make_mesh(1)
    distributed.check_divisible(6, mesh, "--num-envs")  # one device divides everything
