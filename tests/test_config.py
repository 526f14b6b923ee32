"""Config validation: impossible values fail early with a message that names the field."""

import dataclasses

import pytest

from jaxcam.config import CoreConfig, HeuristicConfig, MapConfig, SensorConfig, WorldConfig


def test_defaults_match_spec():
    config = CoreConfig().validate()
    assert config.world.cell_size == 0.08
    assert config.world.agent_radius == 0.10
    assert config.world.forward_step == 0.25
    assert config.world.heading_count == 12
    assert config.world.step_budget == 500
    assert config.sensor.field_of_view_degrees == 79.0
    assert (config.sensor.min_depth, config.sensor.max_depth) == (0.5, 5.0)
    assert config.map.local_map_size == 61 and config.map.crop_size == 125
    assert config.heuristic.num_points == 8 and config.heuristic.radius == 2.4
    assert abs(config.heuristic.gamma - 2.88) < 1e-9
    assert config.planner.forward_tolerance_degrees == 15.0


@pytest.mark.parametrize(
    "section, field, value, words",
    [
        (SensorConfig, "field_of_view_degrees", 0.0, "field_of_view_degrees"),
        (SensorConfig, "field_of_view_degrees", -10.0, "field_of_view_degrees"),
        (WorldConfig, "cell_size", 0.0, "cell_size"),
        (WorldConfig, "cell_size", -0.08, "cell_size"),
        (WorldConfig, "heading_step_degrees", 35.0, "divide 360"),
        (SensorConfig, "max_depth", 0.4, "max_depth"),
        (MapConfig, "mapper", "lidar", "mapper"),
        (MapConfig, "crop_size", 124, "odd"),
        (HeuristicConfig, "gamma_factor", 0.9, "gamma"),
    ],
)
def test_impossible_values_are_named(section, field, value, words):
    bad = dataclasses.replace(section(), **{field: value})
    with pytest.raises(ValueError, match=words):
        bad.validate()


def test_configs_are_hashable_for_static_use():
    assert hash(CoreConfig()) == hash(CoreConfig())
