"""The CLIs' persistent compilation cache (jaxcam.compilation_cache)."""

import argparse

import jax

from jaxcam import compilation_cache, evaluate
from jaxcam.training import cli


def test_the_cache_is_on_by_default_in_its_directory_and_the_flag_turns_it_off(tmp_path, monkeypatch):
    before = jax.config.jax_compilation_cache_dir
    try:
        monkeypatch.setenv(compilation_cache.ENVIRONMENT_VARIABLE, str(tmp_path / "cache"))
        parser = argparse.ArgumentParser()
        compilation_cache.add_argument(parser)
        assert compilation_cache.enable_from_arguments(parser.parse_args([])) == tmp_path / "cache"
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "cache")
        assert compilation_cache.enable_from_arguments(parser.parse_args(["--no-compilation-cache"])) is None
        chosen = compilation_cache.enable_from_arguments(parser.parse_args(["--compilation-cache",
                                                                            str(tmp_path / "other")]))
        assert chosen == tmp_path / "other" and chosen.is_dir()
    finally:
        jax.config.update("jax_compilation_cache_dir", before)


def test_evaluate_takes_the_cache_and_planner_options():
    argv = ["--no-compilation-cache", "--planner", "incremental", "--planning-stride", "2"]
    config = evaluate.parse_arguments(argv)
    assert config.planner == "incremental" and config.planning_stride == 2
    assert compilation_cache.split_arguments(argv)[0].no_compilation_cache


def test_train_takes_the_cache_options_beside_its_config(tmp_path):
    cache, rest = compilation_cache.split_arguments(["--num-envs", "4", "--compilation-cache", str(tmp_path),
                                                     "--seed", "3"])
    assert cache.compilation_cache == str(tmp_path) and not cache.no_compilation_cache
    assert rest == ["--num-envs", "4", "--seed", "3"]
    config = cli.parse_arguments(["--no-compilation-cache", "--num-envs", "4"])
    assert config.ppo.num_envs == 4
