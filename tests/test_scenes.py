"""jaxcam.scenes: plan loading (thin walls, padding, bad inputs), ASCII maps, HouseExpo splits,
procedural houses (determinism, trace count, vmap, connectivity, doors, family statistics)
and the padded scene bank."""

import dataclasses
import hashlib
import itertools
from importlib import resources

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

import jaxcam.scenes.procedural as procedural
from jaxcam import grid, scenes
from jaxcam.config import ProcgenConfig, SceneConfig, WorldConfig

WORLD = WorldConfig()


def two_rooms_plan(wall_columns, width=400, height=200):
    """uint8 plan at 1 cm: free inside a 10 px frame, a wall at ``wall_columns`` (pixels)."""
    plan = np.zeros((height, width), np.uint8)
    plan[10:-10, 10:-10] = 255
    plan[:, wall_columns] = 0
    return plan


# ---------------------------------------------------------------- plans


@pytest.mark.parametrize("wall_columns", [[203], [199, 200], [207]])
def test_thin_wall_survives_downsampling_and_keeps_rooms_apart(wall_columns):
    scene = scenes.load_plan(two_rooms_plan(wall_columns), pixel_size=0.01)
    assert scene.shape == (25, 50)
    wall_cells = sorted({column // 8 for column in wall_columns})
    assert scene.occupancy[2:-2, wall_cells].all()
    free_components = ndimage.label(~scene.occupancy)[1]
    assert free_components == 2
    # The navigable component is one room only: nothing on the far side of the wall.
    assert scene.navigable[:, : wall_cells[0]].any() != scene.navigable[:, wall_cells[-1] + 1 :].any()


def test_centre_sampling_would_lose_the_wall():
    """Why "any pixel": sampling each cell's centre pixel misses a 1 px wall off-centre."""
    plan = two_rooms_plan([203])
    assert (plan[4::8, 4::8] < 128).sum(axis=0)[25] < 20  # the wall column is mostly free there


def test_plan_not_a_multiple_of_the_cell_is_padded_with_obstacle():
    plan = np.full((203, 405), 255, np.uint8)
    scene = scenes.load_plan(plan, pixel_size=0.01)
    assert scene.shape == (26, 51)
    assert scene.occupancy[-1, :].all() and scene.occupancy[:, -1].all()
    assert not scene.occupancy[:-1, :-1].any()


def test_downsample_any_ratio_marks_every_overlapped_cell():
    pixels = np.zeros((10, 11), bool)  # 0.30 m x 0.33 m
    pixels[3, 5] = True
    cells = scenes.downsample(pixels, 0.03, 0.05)  # pixel 3 covers [0.09, 0.12): cells 1 and 2
    assert cells.shape == (6, 7)
    np.testing.assert_array_equal(np.argwhere(cells[:, :-1]), [[1, 3], [2, 3]])
    assert cells[:, -1].all()  # the last column of cells reaches past the plan: padded


def test_png_npy_and_array_sources_agree(tmp_path):
    plan = two_rooms_plan([203])
    Image.fromarray(plan).save(tmp_path / "plan.png")
    Image.fromarray(np.stack([plan] * 3, axis=-1)).save(tmp_path / "plan_rgb.png")
    from_png = scenes.load_plan(tmp_path / "plan.png")
    from_rgb = scenes.load_plan(str(tmp_path / "plan_rgb.png"))
    from_array = scenes.load_plan(plan, pixel_size=0.01)
    assert from_png.name == "plan"
    for other in (from_rgb, from_array):
        np.testing.assert_array_equal(other.occupancy, from_png.occupancy)
        np.testing.assert_array_equal(other.navigable, from_png.navigable)
    # NPY and bool arrays are at cell resolution unless told otherwise.
    np.save(tmp_path / "cells.npy", from_png.occupancy)
    from_npy = scenes.load_plan(tmp_path / "cells.npy")
    np.testing.assert_array_equal(from_npy.occupancy, from_png.occupancy)
    np.save(tmp_path / "grey.npy", plan)
    assert scenes.load_plan(tmp_path / "grey.npy", pixel_size=0.01).shape == (25, 50)


def test_scene_arrays_are_read_only():
    scene = scenes.from_ascii("#####\n#...#\n#...#\n#...#\n#####")
    with pytest.raises(ValueError):
        scene.occupancy[0, 0] = False


@pytest.mark.parametrize(
    "make_source, words",
    [
        (lambda path: path / "notes.png", "neither an image nor"),
        (lambda path: path / "missing.png", "does not exist"),
        (lambda path: path / "broken.npy", "not a readable .npy"),
        (lambda path: np.zeros((4, 5, 6), np.uint8), "2-D"),
        (lambda path: np.zeros((20, 20), np.float32), "dtype float32"),
        (lambda path: np.zeros((0, 5), bool), "empty"),
        (lambda path: np.zeros((40, 40), np.uint8), "no navigable cell"),
        (lambda path: np.ones((40, 40), bool), "no navigable cell"),
    ],
)
def test_bad_plans_raise_one_line_messages(tmp_path, make_source, words):
    (tmp_path / "notes.png").write_text("not an image")
    (tmp_path / "broken.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(ValueError, match=words) as error:
        scenes.load_plan(make_source(tmp_path))
    assert "\n" not in str(error.value)


def test_bad_pixel_size_is_named():
    with pytest.raises(ValueError, match="pixel_size"):
        scenes.load_plan(np.full((50, 50), 255, np.uint8), pixel_size=0.0)


# ---------------------------------------------------------------- ASCII


def test_ascii_map_rows_columns_and_ragged_padding():
    scene = scenes.from_ascii(
        """
        ########
        #......#
        #......#......
        #......#
        ########
        """,
        cell_size=0.1,
    )
    assert scene.shape == (5, 14)
    assert scene.cell_size == 0.1
    assert not scene.occupancy[2, 8:].any()  # the long line's free tail
    assert scene.occupancy[1, 8:].all() and scene.occupancy[3, 8:].all()  # padded with walls
    # With 0.10 m cells and a 0.10 m agent only cells 2 away from walls are valid.
    assert scene.navigable.sum() == 4 and scene.navigable[2, 2:6].all()


def test_ascii_unknown_character_names_it_line_and_column():
    with pytest.raises(ValueError, match=r"unknown character 'x' at line 3, column 4"):
        scenes.from_ascii("#####\n#...#\n#..x#\n#####")
    with pytest.raises(ValueError, match=r"'o' at line 3, column 6"):
        scenes.from_ascii("\n    #####\n    #o..#\n    #####")


def test_ascii_empty_or_closed_map_is_refused():
    with pytest.raises(ValueError, match="empty"):
        scenes.from_ascii("\n\n  \n")
    with pytest.raises(ValueError, match="no navigable cell"):
        scenes.from_ascii("####\n#..#\n####")


def test_scene_validation():
    occupancy = np.ones((4, 4), bool)
    with pytest.raises(ValueError, match="no navigable cell"):
        scenes.Scene(occupancy, np.zeros_like(occupancy))
    with pytest.raises(ValueError, match="must be free cells"):
        scenes.Scene(occupancy, occupancy)


# ---------------------------------------------------------------- HouseExpo


def test_houseexpo_splits_are_61_18_21_disjoint_and_stable():
    splits = {split: scenes.houseexpo_ids(split) for split in ("train", "test", "val")}
    assert {split: len(ids) for split, ids in splits.items()} == {"train": 61, "test": 18, "val": 21}
    assert set().union(*splits.values()) == set(scenes.houseexpo_ids("all"))
    assert sum(len(ids) for ids in splits.values()) == len(set().union(*splits.values())) == 100
    # Fixed forever: a change of these digests silently reshuffles "unseen" test scenes.
    digests = {
        split: hashlib.sha256(",".join(ids).encode()).hexdigest()[:16] for split, ids in splits.items()
    }
    assert digests == {"train": "c0f5986e66e934a6", "test": "915a28409b3c641a", "val": "6672e679d2f4e9cf"}


def test_houseexpo_loads_every_plan_and_caches():
    everything = scenes.houseexpo("all", WORLD)
    assert len(everything) == 100
    assert all(scene.navigable.any() and scene.cell_size == WORLD.cell_size for scene in everything)
    sizes = np.array([scene.shape for scene in everything])
    assert sizes.min() >= 30 and sizes.max() <= 480  # 3 m to 37 m across
    assert scenes.houseexpo("all", WORLD)[0] is everything[0]  # cached scenes, fresh list
    train = scenes.houseexpo("train", WORLD)
    assert [scene.name for scene in train] == list(scenes.houseexpo_ids("train"))


def test_houseexpo_crop_keeps_the_navigable_set():
    plan_id = scenes.houseexpo_ids("test")[0]
    with resources.as_file(
        resources.files("jaxcam.scenes").joinpath("data", "houseexpo", "plans", f"{plan_id}.png")
    ) as path:
        whole = scenes.load_plan(path)
    cropped = scenes.load_houseexpo_plan(plan_id, WORLD)
    assert cropped.shape[0] < whole.shape[0] and cropped.shape[1] < whole.shape[1]
    assert cropped.navigable.sum() == whole.navigable.sum()
    recomputed = grid.navigable_cells_numpy(cropped.occupancy, WORLD.agent_radius, WORLD.cell_size)
    np.testing.assert_array_equal(recomputed, cropped.navigable)


def test_houseexpo_data_ships_with_licence_and_provenance():
    folder = resources.files("jaxcam.scenes").joinpath("data", "houseexpo")
    for name in ("LICENSE", "README.md", "PROVENANCE.md"):
        assert folder.joinpath(name).is_file()
    assert "MIT License" in folder.joinpath("LICENSE").read_text()
    assert len([entry for entry in folder.joinpath("plans").iterdir() if entry.name.endswith(".png")]) == 100


def test_unknown_splits_and_ids_are_refused():
    with pytest.raises(ValueError, match="unknown HouseExpo split 'training'"):
        scenes.houseexpo("training", WORLD)
    with pytest.raises(ValueError, match="unknown HouseExpo plan id"):
        scenes.load_houseexpo_plan("not-a-plan", WORLD)


# ---------------------------------------------------------------- procedural houses

SIZE = 128  # the default 10.24 m houses (smaller grids cannot always hold several open-plan rooms)
COUNT = 16


@pytest.fixture(scope="module")
def counted_generator():
    """The generator, jitted once for this module and counting its traces."""
    generate = chex.assert_max_traces(procedural._generate_impl, n=1)
    return jax.jit(generate, static_argnames=("height", "width", "config", "cell_size", "agent_radius"))


def generate(counted_generator, keys, config=ProcgenConfig()):
    return counted_generator(keys, SIZE, SIZE, config, WORLD.cell_size, WORLD.agent_radius)


@pytest.fixture(scope="module")
def houses(counted_generator):
    keys = procedural._keys_from_seeds(jnp.asarray(scenes.split_seeds("procgen", "train", COUNT)))
    occupancy, navigable, layout = generate(counted_generator, keys)
    return keys, np.asarray(occupancy), np.asarray(navigable), layout


@pytest.fixture(scope="module")
def transfer_houses():
    return scenes.procgen_split("test", COUNT, SIZE, SIZE, family="transfer", world=WORLD, return_layout=True)


def test_procgen_is_deterministic_per_key_and_traces_once(counted_generator, houses):
    keys, occupancy, navigable, _ = houses
    again, again_navigable, _ = generate(counted_generator, keys)  # a second call: no retrace
    np.testing.assert_array_equal(np.asarray(again), occupancy)
    np.testing.assert_array_equal(np.asarray(again_navigable), navigable)
    other, _, _ = generate(counted_generator, jax.random.split(jax.random.PRNGKey(7), COUNT))
    assert not np.array_equal(np.asarray(other), occupancy)
    assert len({occupancy[index].tobytes() for index in range(COUNT)}) == COUNT  # all different


def test_procgen_vmap_equals_one_house_at_a_time(counted_generator, houses):
    keys, occupancy, _, layout = houses
    reversed_occupancy, _, reversed_layout = generate(counted_generator, keys[::-1])
    np.testing.assert_array_equal(np.asarray(reversed_occupancy)[::-1], occupancy)
    one_house = jax.jit(lambda key: procedural._house(key, SIZE, SIZE, ProcgenConfig(), WORLD.cell_size))
    for index in (0, 5, COUNT - 1):
        single, single_layout = one_house(keys[index])
        np.testing.assert_array_equal(np.asarray(single), occupancy[index])
        assert int(single_layout["door_count"]) == int(layout.door_count[index])


@pytest.mark.parametrize("family", ["procgen", "transfer"])
def test_every_house_is_one_component_with_rooms_and_doors(houses, transfer_houses, family):
    if family == "procgen":
        _, occupancy, navigable, layout = houses
    else:
        bank, layout = transfer_houses
        occupancy, navigable = np.asarray(bank.occupancy), np.asarray(bank.navigable)
    for index in range(COUNT):
        valid = ~grid.inflate_obstacles_numpy(occupancy[index], WORLD.agent_radius, WORLD.cell_size)
        np.testing.assert_array_equal(navigable[index], grid.largest_component_numpy(valid))
        assert ndimage.label(navigable[index])[1] == 1
        assert navigable[index].mean() > 0.2
        # Doors connect every room by construction: hardly any valid pose is cut off.
        assert navigable[index].sum() >= 0.99 * valid.sum()
        assert not occupancy[index, 0, :].any() or occupancy[index, 0, :].all()
    rooms, doors = np.asarray(layout.room_count), np.asarray(layout.door_count)
    assert (rooms >= 2).all() and (doors >= rooms - 1).all()
    assert np.asarray(layout.clean_door_share).mean() > 0.95
    if family == "procgen":
        # On the grid: doors (narrower than 1.2 m) join several open areas (rooms) into the one
        # navigable component. Open-plan houses may be one open area: their openings are wide.
        bank = scenes.SceneBank(
            occupancy=jnp.asarray(occupancy),
            navigable=jnp.asarray(navigable),
            extent=jnp.full((COUNT, 2), SIZE, jnp.int32),
            cell_size=WORLD.cell_size,
        )
        assert (scenes.layout_statistics(bank)["open_area_count"] >= 2).all()


def test_transfer_family_has_different_layout_statistics(houses, transfer_houses):
    _, occupancy, navigable, layout = houses
    bank = scenes.SceneBank(
        occupancy=jnp.asarray(occupancy),
        navigable=jnp.asarray(navigable),
        extent=jnp.full((COUNT, 2), SIZE, jnp.int32),
        cell_size=WORLD.cell_size,
    )
    procgen = scenes.summarize(scenes.layout_statistics(bank, layout))
    transfer = scenes.summarize(scenes.layout_statistics(*transfer_houses))
    assert transfer["room_count"][0] < 0.75 * procgen["room_count"][0]
    assert transfer["mean_room_area"][0] > 1.5 * procgen["mean_room_area"][0]
    assert transfer["mean_door_width"][0] > 1.3 * procgen["mean_door_width"][0]
    assert transfer["clutter_share"][0] > 2 * procgen["clutter_share"][0]
    assert transfer["open_area_count"][0] < procgen["open_area_count"][0]  # grid proxy agrees
    assert procgen["has_corridor"][0] > 0 and transfer["has_corridor"][0] == 0


def test_procgen_split_bank_names_and_extent(transfer_houses):
    bank, _ = transfer_houses
    assert bank.shape == (SIZE, SIZE) and bank.num_scenes == COUNT
    first_seed = SceneConfig().first_seed("transfer", "test")
    assert bank.names[0] == f"transfer/test/{first_seed}"
    np.testing.assert_array_equal(np.asarray(bank.extent), np.full((COUNT, 2), SIZE))
    scene = bank.scene(3)
    np.testing.assert_array_equal(scene.occupancy, np.asarray(bank.occupancy[3]))


def test_split_seeds_are_disjoint_and_transfer_and_large_are_test_only():
    seeds = {
        (family, split): set(scenes.split_seeds(family, split, 1000).tolist())
        for family, split in [
            ("procgen", "train"),
            ("procgen", "val"),
            ("procgen", "test"),
            ("transfer", "test"),
            ("large", "test"),
        ]
    }
    for first, second in itertools.combinations(seeds.values(), 2):
        assert not first & second
    with pytest.raises(ValueError, match="test only"):
        scenes.split_seeds("transfer", "train", 10)
    with pytest.raises(ValueError, match="large family is test only"):
        scenes.split_seeds("large", "val", 10)
    with pytest.raises(ValueError, match="unknown procedural family"):
        scenes.split_seeds("gibson", "test", 10)
    with pytest.raises(ValueError, match="overlap"):
        scenes.split_seeds("procgen", "train", 600_000_000)


def test_procgen_refuses_impossible_settings():
    with pytest.raises(ValueError, match="cannot hold a house"):
        scenes.procgen(jax.random.PRNGKey(0), 2, 20, 20, world=WORLD)
    with pytest.raises(ValueError, match="min_room_size"):
        scenes.procgen(
            jax.random.PRNGKey(0), 2, 64, 64, dataclasses.replace(ProcgenConfig(), min_room_size=1.0), world=WORLD
        )
    with pytest.raises(ValueError, match="num_scenes"):
        scenes.procgen(jax.random.PRNGKey(0), 0, world=WORLD)


# ---------------------------------------------------------------- bank


def small_scenes():
    rooms = [(10, 12), (7, 20), (15, 9), (9, 9)]
    result = []
    for index, (height, width) in enumerate(rooms):
        occupancy = np.ones((height, width), bool)
        occupancy[1:-1, 1:-1] = False
        occupancy[height // 2, 1 : width // 2] = True  # an inner wall, so scenes differ in shape
        result.append(scenes.Scene.from_occupancy(occupancy, name=f"room{index}"))
    return result


def test_bank_padding_preserves_scenes():
    originals = small_scenes()
    bank = scenes.make_bank(originals, min_shape=(16, 16))
    assert bank.shape == (16, 20) and bank.num_scenes == 4
    for index, scene in enumerate(originals):
        restored = bank.scene(index)
        np.testing.assert_array_equal(restored.occupancy, scene.occupancy)
        np.testing.assert_array_equal(restored.navigable, scene.navigable)
        assert restored.name == scene.name
        height, width = scene.shape
        padded_occupancy = np.asarray(bank.occupancy[index])
        assert padded_occupancy[height:, :].all() and padded_occupancy[:, width:].all()
        # Padding changes no valid pose: the padded grid's navigable set is the scene's.
        recomputed = grid.navigable_cells_numpy(padded_occupancy, WORLD.agent_radius, WORLD.cell_size)
        np.testing.assert_array_equal(recomputed, np.asarray(bank.navigable[index]))


def test_bank_is_a_pytree_indexed_by_scene_id():
    bank = scenes.make_bank(small_scenes())
    counts = jax.jit(jax.vmap(lambda bank, scene_id: bank.navigable[scene_id].sum(), in_axes=(None, 0)))(
        bank, jnp.arange(4)
    )
    np.testing.assert_array_equal(np.asarray(counts), [scene.navigable.sum() for scene in small_scenes()])


def test_bank_errors():
    originals = small_scenes()
    with pytest.raises(ValueError, match="larger than the bank shape"):
        scenes.make_bank(originals, shape=(10, 10))
    with pytest.raises(ValueError, match="at least one scene"):
        scenes.make_bank([])
    coarse = scenes.Scene.from_occupancy(originals[0].occupancy, cell_size=0.1)
    with pytest.raises(ValueError, match="share a cell size"):
        scenes.make_bank([originals[0], coarse])
    with pytest.raises(ValueError, match="Scene objects"):
        scenes.make_bank([np.zeros((4, 4), bool)])
    with pytest.raises(ValueError, match="outside the bank"):
        scenes.make_bank(originals).scene(4)


def test_bucket_by_size_is_the_best_contiguous_partition():
    everything = scenes.houseexpo("all", WORLD)[:12]
    buckets = scenes.bucket_by_size(everything, num_buckets=3, multiple=8)
    indices = sorted(index for bucket in buckets for index in bucket.indices)
    assert indices == list(range(12))
    for bucket in buckets:
        for position, index in enumerate(bucket.indices):
            np.testing.assert_array_equal(bucket.bank.scene(position).navigable, everything[index].navigable)
    single = scenes.padded_cell_count([scenes.make_bank(everything, multiple=8)])
    bucketed = scenes.padded_cell_count([bucket.bank for bucket in buckets])
    assert bucketed < single
    # Brute force over every way to cut the size order into at most three runs.
    order = sorted(range(12), key=lambda index: (max(everything[index].shape), everything[index].shape))
    best = single
    for cuts in itertools.chain.from_iterable(itertools.combinations(range(1, 12), k) for k in (1, 2)):
        bounds = [0, *cuts, 12]
        banks = [
            scenes.make_bank([everything[order[p]] for p in range(a, b)], multiple=8)
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        ]
        best = min(best, scenes.padded_cell_count(banks))
    assert bucketed == best
