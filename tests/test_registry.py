"""``jaxcam.registry``: scenes load at the env config's geometry, and a bank at another cell
size is refused with a clear error."""

import pytest

from jaxcam import registry
from jaxcam.config import CoreConfig, WorldConfig
from jaxcam.env import EnvConfig
from jaxcam.scenes import from_ascii, make_bank

ROOM = "\n".join(["#" * 12] + ["#" + "." * 10 + "#"] * 10 + ["#" * 12])


def test_a_bank_at_another_cell_size_is_refused():
    bank = make_bank([from_ascii(ROOM, 0.1)])
    registry.check_geometry(bank, WorldConfig(cell_size=0.1))
    with pytest.raises(ValueError, match=r"0\.1 m cells but the env's WorldConfig.cell_size is 0\.08 m"):
        registry.check_geometry(bank, WorldConfig())


@pytest.mark.slow  # the next test builds the same houses at 0.1 m through registry.make
def test_scenes_load_at_the_world_config_cell_size():
    coarse = registry.load_scenes("transfer", "test", 2, world=WorldConfig(cell_size=0.1))
    fine = registry.load_scenes("transfer", "test", 2, world=WorldConfig())
    assert (coarse.cell_size, fine.cell_size) == (0.1, 0.08)
    assert coarse.names == fine.names  # the same houses, rasterised at two resolutions


def test_make_builds_scenes_and_episodes_at_the_config_cell_size():
    config = EnvConfig(core=CoreConfig(world=WorldConfig(cell_size=0.1)))
    env, params = registry.make(family="transfer", split="test", num_scenes=2, num_episodes=2, config=config)
    assert params.scenes.cell_size == env.config.core.world.cell_size == 0.1
