"""Every number of the simulator, in one place.

Each knob of the simulator lives in exactly one field of a frozen dataclass below; a comment says
where its default comes from: (paper), (ref: the authors' or MultiON's code) or (ours).
Fields are *static*: they fix array shapes or are baked into the
compiled step, so the dataclasses are hashable and can be closed over or passed as static
arguments to ``jax.jit``. ``validate()`` turns an impossible value into a ``ValueError``
that names the field and the fix, before anything is traced.

Angles are stored in degrees in the config (what people type) and converted to radians by
the helpers at the bottom; headings are integer indices of ``heading_step_degrees``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


# ``jax.random.PRNGKey`` takes a 32-bit unsigned seed: a negative one wraps around (-1 is the key of
# 4294967295) and a larger one does not fit, so a seed outside this range is a user error, not a key.
LARGEST_SEED = 2**32 - 1


def require_seeds(seeds, option: str) -> None:
    """ValueError naming ``option`` unless every seed of ``seeds`` is a whole number in [0, 2^32 - 1]."""
    for seed in seeds:
        _require(not isinstance(seed, bool) and isinstance(seed, int) and 0 <= seed <= LARGEST_SEED,
                 f"{option} must be whole numbers from 0 to {LARGEST_SEED} (32-bit random-key seeds; a negative "
                 f"one would wrap around to another seed's key), got {seed!r}")


@dataclass(frozen=True)
class WorldConfig:
    """The grid world and the agent's kinematics (paper Sec. 4.1, implementation details)."""

    cell_size: float = 0.08  # metres per grid cell (paper: map resolution)
    agent_radius: float = 0.10  # metres (ref); a pose is valid where no obstacle is nearer
    forward_step: float = 0.25  # metres per FORWARD
    heading_step_degrees: float = 30.0  # TURN_* and TURN_CAMERA_* angle; headings are multiples
    step_budget: int = 500  # steps per episode (paper, Suppl. G)
    # Actuation noise (the paper's future work; off by default, ours): every step draws a forward error
    # e_f ~ N(0, forward_noise) metres and a turn error e_t ~ N(0, turn_noise_degrees); a FORWARD moves
    # forward_step + e_f along the body heading + e_t. The grid keeps headings on the lattice, so there the
    # turn error bends the forward move; the MJX embodiment also adds it to the turns' yaw targets.
    forward_noise: float = 0.0
    turn_noise_degrees: float = 0.0

    @property
    def actuation_noise(self) -> bool:
        """True where either actuation error is drawn (static: noiseless steps draw nothing)."""
        return self.forward_noise > 0 or self.turn_noise_degrees > 0

    @property
    def heading_count(self) -> int:
        """Number of distinct headings (12 for 30 degrees)."""
        return round(360.0 / self.heading_step_degrees)

    def validate(self) -> None:
        _require(self.cell_size > 0, f"cell_size must be > 0 metres, got {self.cell_size}; use e.g. 0.08")
        _require(self.agent_radius >= 0, f"agent_radius must be >= 0 metres, got {self.agent_radius}")
        _require(self.forward_step > 0, f"forward_step must be > 0 metres, got {self.forward_step}")
        _require(
            self.heading_step_degrees > 0
            and abs(360.0 / self.heading_step_degrees - round(360.0 / self.heading_step_degrees)) < 1e-9,
            f"heading_step_degrees must divide 360, got {self.heading_step_degrees}; use e.g. 30",
        )
        _require(self.step_budget > 0, f"step_budget must be > 0, got {self.step_budget}")
        _require(0 <= self.forward_noise < self.forward_step,
                 f"forward_noise must be in [0, forward_step) metres, got {self.forward_noise}; 0 turns it off")
        _require(0 <= self.turn_noise_degrees < self.heading_step_degrees / 2,
                 f"turn_noise_degrees must be in [0, {self.heading_step_degrees / 2}) (half a heading step), got "
                 f"{self.turn_noise_degrees}; 0 turns it off")


@dataclass(frozen=True)
class SensorConfig:
    """Depth scan, RGB-D image and object visibility (paper Suppl. D)."""

    field_of_view_degrees: float = 79.0  # horizontal (paper)
    min_depth: float = 0.5  # metres (ref): nearer readings are invalid
    max_depth: float = 5.0  # metres (ref)
    image_width: int = 64  # columns of the RGB-D image = rays of the depth scan (ours)
    image_height: int = 64  # rows of the RGB-D image (ours)
    camera_height: float = 0.88  # metres above the floor (ref)
    wall_height: float = 2.5  # metres, for the rendered image (ours)
    goal_radius: float = 0.15  # metres, goal cylinder radius (ours)
    goal_height: float = 1.0  # metres, goal cylinder height (ours)
    render_distance: float = 10.0  # metres the RGB image sees walls out to; beyond is fog (ours)
    depth_noise: float = 0.0  # metres: std of Gaussian noise on each depth reading that hit a wall; 0 = off (ours)

    @property
    def num_rays(self) -> int:
        return self.image_width

    def validate(self) -> None:
        _require(
            0 < self.field_of_view_degrees < 180,
            f"field_of_view_degrees must be in (0, 180), got {self.field_of_view_degrees}; the paper uses 79",
        )
        _require(self.min_depth >= 0, f"min_depth must be >= 0 metres, got {self.min_depth}")
        _require(
            self.max_depth > self.min_depth,
            f"max_depth ({self.max_depth}) must exceed min_depth ({self.min_depth})",
        )
        _require(self.image_width >= 1, f"image_width must be >= 1, got {self.image_width}")
        _require(self.image_height >= 1, f"image_height must be >= 1, got {self.image_height}")
        _require(self.camera_height > 0, f"camera_height must be > 0 metres, got {self.camera_height}")
        _require(
            self.wall_height > self.camera_height,
            f"wall_height ({self.wall_height}) must exceed camera_height ({self.camera_height})",
        )
        _require(self.goal_radius > 0, f"goal_radius must be > 0 metres, got {self.goal_radius}")
        _require(self.goal_height > 0, f"goal_height must be > 0 metres, got {self.goal_height}")
        _require(
            self.render_distance >= self.max_depth,
            f"render_distance ({self.render_distance}) must be >= max_depth ({self.max_depth}); "
            "the depth channel is rendered from the same rays",
        )
        _require(self.depth_noise >= 0, f"depth_noise must be >= 0 metres, got {self.depth_noise}; 0 turns it off")


MAPPERS = ("depth", "anticipated", "noisy")
CROP_POOLINGS = ("max", "nearest")


@dataclass(frozen=True)
class MapConfig:
    """Mappers, the global map and the egocentric crop (paper Sec. 3.2 and Suppl. D)."""

    mapper: str = "depth"  # one of MAPPERS
    local_map_size: int = 61  # cells of the local map in front of the camera (paper)
    crop_size: int = 125  # cells of the egocentric crop around the agent (paper, ref)
    network_crop_size: int = 50  # the crop resized for the networks (ref)
    crop_pooling: str = "nearest"  # one of CROP_POOLINGS: the cell under each sample, so an unexplored cell
    # stays unexplored (ref: cv2.INTER_NEAREST, core/env.py), or "max" over each sample's 3 x 3 cells (thin walls
    # survive, but unexplored cells beside free ones read as free; ours before)
    anticipation_growth_cells: int = 3  # `anticipated` mapper growth beyond the visible (ours)
    noise_false_negative: float = 0.15  # `noisy`: share of anticipated obstacle cells dropped (ours)
    noise_false_positive: float = 0.05  # `noisy`: share of anticipated free cells made obstacles (ours)
    noise_blob_cells: int = 4  # `noisy`: size in cells of the correlated noise blobs (ours)
    pose_noise: float = 0.0  # metres: std per axis of the position error the mapper registers with; 0 = off (ours)

    def validate(self) -> None:
        _require(self.mapper in MAPPERS, f"mapper must be one of {MAPPERS}, got {self.mapper!r}")
        _require(
            self.local_map_size >= 1 and self.local_map_size % 2 == 1,
            f"local_map_size must be a positive odd number of cells, got {self.local_map_size}",
        )
        _require(
            self.crop_size >= 1 and self.crop_size % 2 == 1,
            f"crop_size must be a positive odd number of cells, got {self.crop_size}",
        )
        _require(self.network_crop_size >= 1, f"network_crop_size must be >= 1, got {self.network_crop_size}")
        _require(
            self.crop_pooling in CROP_POOLINGS,
            f"crop_pooling must be one of {CROP_POOLINGS}, got {self.crop_pooling!r}",
        )
        _require(
            self.anticipation_growth_cells >= 0,
            f"anticipation_growth_cells must be >= 0, got {self.anticipation_growth_cells}",
        )
        for name in ("noise_false_negative", "noise_false_positive"):
            value = getattr(self, name)
            _require(0.0 <= value <= 1.0, f"{name} must be in [0, 1], got {value}")
        _require(self.noise_blob_cells >= 1, f"noise_blob_cells must be >= 1, got {self.noise_blob_cells}")
        _require(self.pose_noise >= 0, f"pose_noise must be >= 0 metres, got {self.pose_noise}; 0 turns it off")


@dataclass(frozen=True)
class HeuristicConfig:
    """The heuristic module (paper Sec. 3.2, Alg. 1 and Sec. 4.1)."""

    num_points: int = 8  # K
    radius: float = 2.4  # r, metres
    gamma_factor: float = 1.2  # gamma = gamma_factor * r = 2.88 m
    direction_bins: int = 36  # theta* relative to the camera, discretised (ref)
    fallback_shift_degrees: float = 30.0  # body direction shifted by the upcoming turn (ref)
    distance_stride: int = 1  # >1: its geodesic runs on cells this many times coarser, blocked where any
    # fine cell is (conservative, approximate; stride 2: the module 1.9x faster, the full CPU step 1.17x, the
    # heuristic camera past issue 27's 1-point bound, so no agent option sets it: performance.md); 1 = exact (ours)
    inflate_obstacles: bool = False  # plan the point distances with obstacles inflated by the agent radius
    # (True: the navigation planners' map) or on the occupied cells alone (ref: planner/test.py)
    target_free_cells: int = 3  # cells freed around each circle point, a (2n+1)^2 patch (ref: local_free_size
    # 0.25 m / 0.08 m, planner/test.py); 0 frees none

    @property
    def gamma(self) -> float:
        return self.gamma_factor * self.radius

    def validate(self) -> None:
        _require(self.num_points >= 1, f"num_points must be >= 1, got {self.num_points}")
        _require(self.radius > 0, f"radius must be > 0 metres, got {self.radius}")
        _require(self.gamma_factor > 1.0, f"gamma_factor must be > 1 (gamma > r), got {self.gamma_factor}")
        _require(self.direction_bins >= 1, f"direction_bins must be >= 1, got {self.direction_bins}")
        _require(self.distance_stride >= 1, f"distance_stride must be >= 1, got {self.distance_stride}")
        _require(self.target_free_cells >= 0, f"target_free_cells must be >= 0, got {self.target_free_cells}")


@dataclass(frozen=True)
class PlannerConfig:
    """Path following on a distance field (paper Sec. 4.2)."""

    forward_tolerance_degrees: float = 15.0  # FORWARD when the path is this close to the heading (ref)
    lookahead_cells: int = 4  # how far down the descent path the controller aims (ours)

    def validate(self) -> None:
        _require(
            0 < self.forward_tolerance_degrees < 180,
            f"forward_tolerance_degrees must be in (0, 180), got {self.forward_tolerance_degrees}",
        )
        _require(self.lookahead_cells >= 1, f"lookahead_cells must be >= 1, got {self.lookahead_cells}")


FOUND_RULES = ("oracle", "agent")
# The FOUND rule of the planner agents' tables and of EXPO training unless told otherwise: the reference code's,
# whose planners call FOUND themselves (docs/design/environment.md, "Which rule by default", says why). The env's
# own default (EpisodeConfig.found_rule) stays the paper's oracle, as do the end-to-end agents, whose networks have
# no FOUND head to train (jaxcam.agents.Agent.found_rule).
PLANNER_FOUND_RULE = "agent"


@dataclass(frozen=True)
class EpisodeConfig:
    """MultiON episodes (paper Sec. 4.1 and Suppl. E)."""

    num_goals: int = 3  # N in {1, 2, 3}: 1-ON, 2-ON, 3-ON
    min_leg_distance: float = 2.0  # metres, geodesic start -> g1 and g_i -> g_(i+1) (ref)
    max_leg_distance: float = 20.0  # metres (ref)
    found_distance: float = 1.5  # metres: oracle FOUND within this geodesic distance (paper, ref: <=)
    found_rule: str = "oracle"  # one of FOUND_RULES: "oracle" fires FOUND within found_distance (paper);
    # "agent": the agent calls FOUND (kinematics.CALL_FOUND) and a call farther than found_distance from the
    # goal ends the episode as a failure (ref: the planner agents of ActiveCamera, core/env.py)
    num_colors: int = 8  # goal cylinder colours, drawn without replacement (ref)
    opening_turns: int = 3  # the first steps of every episode turn body and camera LEFT, whatever the agent
    # chose (ref: camera_action.py joint_action, "time_steps < 3"); 0 leaves every step to the agent

    def validate(self) -> None:
        _require(self.num_goals in (1, 2, 3), f"num_goals must be 1, 2 or 3 (1-ON..3-ON), got {self.num_goals}")
        _require(
            0 <= self.min_leg_distance < self.max_leg_distance,
            f"need 0 <= min_leg_distance < max_leg_distance, got {self.min_leg_distance}, {self.max_leg_distance}",
        )
        _require(self.found_distance > 0, f"found_distance must be > 0 metres, got {self.found_distance}")
        _require(self.found_rule in FOUND_RULES, f"found_rule must be one of {FOUND_RULES}, got {self.found_rule!r}")
        _require(self.opening_turns >= 0, f"opening_turns must be >= 0, got {self.opening_turns}")
        _require(
            self.num_goals <= self.num_colors <= 8,
            f"num_colors must be in [num_goals, 8], got {self.num_colors}",
        )

PLANNERS = ("incremental", "exact")


@dataclass(frozen=True)
class AgentConfig:
    """The planner agents and rule-based cameras (paper Sec. 4.2 and 4.4)."""

    frontier_min_distance_cells: float = math.sqrt(30.0)
    """FBE ignores frontiers nearer than this many cells (ref)."""
    replan_interval: int = 8
    """Steps between restarts of the planner's wavefront (ours)."""
    visited_radius: float = 0.6
    """Metres around each past position that frontiers treat as known: the camera never sees nearer than
    min_depth, so without it a trail of frontiers follows the agent (ours)."""
    relaxations_per_step: int = 1
    """Wavefront rounds run each step on the field being built (ours)."""
    planning_stride: int = 1
    """Cells of the built map per planning cell along each axis: 2 runs the wavefront on a grid 2x coarser (4x
    fewer cells, half the sequential sweep), a planning cell navigable when any of its cells is; the agent then
    follows the field refined onto the map's cells around it. 1 plans on the map itself (ours; issues 15, 27)."""
    planner: str = "exact"
    """How the fbe / occant planner keeps its masks: "exact", the reference, recomputes every mask over the whole
    grid every step (jaxcam.agents.planners.plan); "incremental" derives them only where the map and the agent
    changed this step (jaxcam.agents.incremental), the same masks and paths at the same stride, 3-4x faster steps
    at stride 2 on a CPU. The default stays exact at stride 1, what every committed table planned with:
    incremental at stride 2 moved the heuristic camera's success by 2.5-4.5 points on 200 houseexpo episodes,
    past issue 27's 1-point bound (docs/design/performance.md) (ours; issue 27)."""
    swing_limit_degrees: float = 90.0
    """The `swing` camera sweeps within +- this of the body (paper)."""
    heuristic_tolerance_degrees: float = 15.0
    """The `heuristic` camera keeps theta* within +- this (ref)."""
    found_call_distance: float = 0.4
    """Metres: with EpisodeConfig.found_rule "agent", a planner calls FOUND once its planned path to the
    seen goal is shorter than this (ref: 5 cells, ActiveCamera utils.py)."""
    found_call_collisions: int = 5
    """With EpisodeConfig.found_rule "agent", a planner calls FOUND for the seen goal after this many blocked
    FORWARD moves in a row (ref: ``collided_times >= 5``, ActiveCamera utils.py)."""

    def validate(self) -> None:
        _require(self.frontier_min_distance_cells >= 0, "frontier_min_distance_cells must be >= 0")
        _require(self.found_call_distance > 0,
                 f"found_call_distance must be > 0 metres, got {self.found_call_distance}")
        _require(self.found_call_collisions >= 1,
                 f"found_call_collisions must be >= 1, got {self.found_call_collisions}")
        _require(self.visited_radius >= 0, f"visited_radius must be >= 0 metres, got {self.visited_radius}")
        _require(self.replan_interval >= 1, f"replan_interval must be >= 1, got {self.replan_interval}")
        _require(self.relaxations_per_step >= 1, f"relaxations_per_step must be >= 1, got {self.relaxations_per_step}")
        # A planning cell is navigable when any of its cells is: past 2, walls as thin as an inflated
        # one (3 cells) could vanish from the planning grid.
        _require(self.planning_stride in (1, 2), f"planning_stride must be 1 or 2 cells, got {self.planning_stride}")
        _require(self.planner in PLANNERS, f"planner must be one of {PLANNERS}, got {self.planner!r}")
        _require(0 < self.swing_limit_degrees <= 180, "swing_limit_degrees must be in (0, 180]")
        _require(0 <= self.heuristic_tolerance_degrees < 180, "heuristic_tolerance_degrees must be in [0, 180)")

@dataclass(frozen=True)
class CoreConfig:
    """Everything the simulator core needs; the environment config extends it."""

    world: WorldConfig = field(default_factory=WorldConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    map: MapConfig = field(default_factory=MapConfig)
    heuristic: HeuristicConfig = field(default_factory=HeuristicConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    def validate(self) -> CoreConfig:
        self.world.validate()
        self.sensor.validate()
        self.map.validate()
        self.heuristic.validate()
        self.planner.validate()
        return self

    def replace(self, **changes) -> CoreConfig:
        return dataclasses.replace(self, **changes)


EMBODIMENTS = ("grid", "mjx")
GOAL_SHAPES = ("capsule", "box")


@dataclass(frozen=True)
class MjxConfig:
    """The MuJoCo-MJX embodiment and scene export (``jaxcam.mjx``); all (ours).

    A planar base (slide x, slide y, hinge yaw, a sphere of ``agent_radius``) and a camera on a pan
    hinge, each joint under a position servo of natural frequency ``servo_frequency`` and critical
    damping; one env step sets the servo targets and runs ``substeps`` physics steps.
    """

    timestep: float = 0.01  # seconds per physics step
    substeps: int = 16  # physics steps per env step (0.16 s: the servos settle to about 1 %)
    servo_frequency: float = 40.0  # rad/s of every position servo (kp = inertia * frequency^2)
    base_mass: float = 1.0  # kg of the base (and its yaw inertia in kg m^2, through the armature)
    camera_inertia: float = 0.01  # kg m^2 about the pan axis
    collision_fraction: float = 0.5  # a FORWARD that travels less than this share of its step collided
    max_boxes: int = 4096  # wall boxes a scene may export to: larger scenes are refused, not exported slowly
    max_cells: int = 1_000_000  # cells a scene may have to be exported
    max_contacts: int = 8  # nearest wall boxes the contact solver sees per physics step (broadphase)
    goal_shape: str = "capsule"  # one of GOAL_SHAPES (mjx.ray skips cylinders)

    def validate(self) -> MjxConfig:
        for name in ("timestep", "servo_frequency", "base_mass", "camera_inertia"):
            _require(getattr(self, name) > 0, f"mjx.{name} must be > 0, got {getattr(self, name)}")
        _require(self.substeps >= 1, f"mjx.substeps must be >= 1, got {self.substeps}")
        _require(0 < self.collision_fraction < 1, f"mjx.collision_fraction must be in (0, 1), got "
                                                   f"{self.collision_fraction}")
        for name in ("max_boxes", "max_cells", "max_contacts"):
            _require(getattr(self, name) >= 1, f"mjx.{name} must be >= 1, got {getattr(self, name)}")
        _require(self.goal_shape in GOAL_SHAPES, f"mjx.goal_shape must be one of {GOAL_SHAPES}, got "
                                                 f"{self.goal_shape!r}")
        return self


def heading_radians(heading_index, config: WorldConfig):
    """World angle in radians of an integer heading index (works on arrays), for the world's
    heading step."""
    return heading_index * (math.pi * config.heading_step_degrees / 180.0)


def field_of_view_radians(config: SensorConfig) -> float:
    return math.radians(config.field_of_view_degrees)



SCENE_SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class SceneConfig:
    """Scene families and their splits (paper Suppl. E)."""

    houseexpo_pixel_size: float = 0.01  # metres per plan pixel (ref: HouseExpo meter2pixel = 100)
    obstacle_grey_level: int = 128  # grey images: a pixel darker than this is an obstacle (ours)
    houseexpo_split_sizes: tuple[int, int, int] = (61, 18, 21)  # train, test, val plans (ours)
    houseexpo_crop_margin: int = 1  # obstacle cells kept around a plan's navigable area (ours)
    # Rows x columns of each procedural family's grid (ours): 128 cells are 10.24 m at 0.08 m; the
    # large family's 160 (12.8 m) is the harder test condition (docs/design/scenes.md).
    procgen_shapes: tuple[tuple[str, tuple[int, int]], ...] = (
        ("procgen", (128, 128)),
        ("transfer", (128, 128)),
        ("large", (160, 160)),
    )
    # First seed of each split; a split's scene i uses seed first + i, so splits are disjoint
    # for fewer than 500 million scenes each (ours).
    procgen_first_seeds: tuple[tuple[str, int], ...] = (
        ("procgen/train", 0),
        ("procgen/val", 500_000_000),
        ("procgen/test", 1_000_000_000),
        ("transfer/test", 1_500_000_000),
        ("large/test", 2_000_000_000),
    )
    open_area_clearance: float = 0.6  # statistics: free cells this far from walls form "open areas" (ours)

    def procgen_shape(self, family: str) -> tuple[int, int]:
        """(rows, columns) of a procedural family's grid."""
        table = dict(self.procgen_shapes)
        if family not in table:
            raise ValueError(f"no grid shape for procedural family {family!r}; use one of {', '.join(table)}")
        return table[family]

    def first_seed(self, family: str, split: str) -> int:
        table = dict(self.procgen_first_seeds)
        key = f"{family}/{split}"
        if key not in table:
            choices = ", ".join(sorted(table))
            raise ValueError(f"no seeds for family/split {key!r}; use one of {choices}")
        return table[key]

    def validate(self) -> SceneConfig:
        for name in ("houseexpo_pixel_size", "open_area_clearance"):
            _require(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
        _require(
            0 < self.obstacle_grey_level <= 255,
            f"obstacle_grey_level must be in (0, 255], got {self.obstacle_grey_level}; use 128",
        )
        _require(
            len(self.houseexpo_split_sizes) == 3 and min(self.houseexpo_split_sizes) >= 1,
            f"houseexpo_split_sizes must be three positive counts, got {self.houseexpo_split_sizes}",
        )
        _require(
            self.houseexpo_crop_margin >= 0,
            f"houseexpo_crop_margin must be >= 0, got {self.houseexpo_crop_margin}",
        )
        for family, (height, width) in self.procgen_shapes:
            _require(height >= 16 and width >= 16,
                     f"procgen grids must be at least 16 x 16 cells, got {height} x {width} for {family}")
        return self


@dataclass(frozen=True)
class ProcgenConfig:
    """Knobs of the procedural house generator (jaxcam.scenes.procedural); all (ours).

    A house is a rectangular or L-shaped footprint split recursively (binary space
    partition) into rooms; every split wall gets a door, so every house is connected; the
    first split may be a corridor with extra doors; rooms get furniture against walls and
    islands, kept clear of doors. Lengths are metres, rounded to whole cells.
    """

    footprint_min_fraction: float = 0.8  # the house spans this share of the grid or more, per side
    notch_probability: float = 0.35  # L-shaped footprint: the first split's second half is shortened
    notch_max_fraction: float = 0.5  # by at most this share of its wall (and at least min_room_size)
    outer_wall_thickness: float = 0.24
    wall_thickness: float = 0.16
    split_depth: int = 4  # at most 2**split_depth rooms
    min_room_size: float = 2.2  # no room side below this
    max_room_area: float = 16.0  # m^2: larger rooms are always split when they can be
    split_probability: float = 0.5  # chance to split a room that is not too large
    corridor_probability: float = 0.5  # the first split is a corridor with doors on both sides
    corridor_width: float = 1.2
    corridor_doors_per_side: int = 3  # extra door slots on each corridor wall
    corridor_door_probability: float = 0.6
    door_width_min: float = 0.8
    door_width_max: float = 1.0
    door_end_margin: float = 0.16  # doors stay this far from the ends of their wall
    second_door_probability: float = 0.15  # a second door in a split wall (loops)
    open_wall_probability: float = 0.0  # a split wall is mostly removed (open plan)
    open_wall_stub_min: float = 0.3  # wall left at each end of an open wall
    open_wall_stub_max: float = 0.8
    clutter_pieces_per_room: int = 4  # furniture slots per room
    clutter_probability: float = 0.5  # chance that a slot holds a piece
    island_share: float = 0.3  # share of pieces that stand free (tables) rather than against a wall
    island_size_min: float = 0.4
    island_size_max: float = 1.2
    island_wall_margin: float = 0.8  # islands keep this gap to the walls, so a room stays connected
    wall_piece_depth_min: float = 0.3
    wall_piece_depth_max: float = 0.5
    wall_piece_length_min: float = 0.5
    wall_piece_length_max: float = 1.8
    door_clearance: float = 0.7  # no furniture this close to a door opening

    @classmethod
    def open_plan(cls) -> ProcgenConfig:
        """The transfer family (test only): fewer, larger rooms, wide openings, more furniture,
        no corridor. Plays the role of Gibson against the Matterport-like training family."""
        return cls(
            notch_probability=0.5,
            split_depth=3,
            min_room_size=2.8,
            max_room_area=40.0,
            split_probability=0.5,
            corridor_probability=0.0,
            door_width_min=1.2,
            door_width_max=1.6,
            second_door_probability=0.3,
            open_wall_probability=0.4,
            clutter_pieces_per_room=9,
            clutter_probability=0.7,
            island_share=0.55,
            island_size_min=0.5,
            island_size_max=1.6,
            island_wall_margin=0.9,
        )

    @classmethod
    def large(cls) -> ProcgenConfig:
        """The large family (test only): the procgen family's style on a grid of 1.56 times the
        area (160 x 160 cells, ``SceneConfig.procgen_shapes``) with more furniture per room: the
        harder test condition, where the occant planner with a fixed camera succeeds on about
        two thirds of the episodes (docs/design/scenes.md has the measurements that chose it)."""
        return cls(clutter_pieces_per_room=6, clutter_probability=0.7)

    def validate(self) -> ProcgenConfig:
        _require(
            0 < self.footprint_min_fraction <= 1,
            f"footprint_min_fraction must be in (0, 1], got {self.footprint_min_fraction}",
        )
        _require(1 <= self.split_depth <= 8, f"split_depth must be in [1, 8], got {self.split_depth}")
        for name in (
            "notch_probability",
            "notch_max_fraction",
            "split_probability",
            "corridor_probability",
            "corridor_door_probability",
            "second_door_probability",
            "open_wall_probability",
            "clutter_probability",
            "island_share",
        ):
            value = getattr(self, name)
            _require(0.0 <= value <= 1.0, f"{name} must be in [0, 1], got {value}")
        for low, high in (
            ("door_width_min", "door_width_max"),
            ("open_wall_stub_min", "open_wall_stub_max"),
            ("island_size_min", "island_size_max"),
            ("wall_piece_depth_min", "wall_piece_depth_max"),
            ("wall_piece_length_min", "wall_piece_length_max"),
        ):
            _require(
                0 < getattr(self, low) <= getattr(self, high),
                f"need 0 < {low} <= {high}, got {getattr(self, low)} and {getattr(self, high)}",
            )
        _require(
            self.min_room_size >= self.door_width_max + 2 * self.door_end_margin,
            f"min_room_size ({self.min_room_size}) must fit the widest door plus its end margins "
            f"({self.door_width_max} + 2 x {self.door_end_margin}); raise min_room_size",
        )
        _require(
            self.island_wall_margin >= self.wall_piece_depth_max + 0.3,
            f"island_wall_margin ({self.island_wall_margin}) must exceed wall_piece_depth_max "
            f"({self.wall_piece_depth_max}) by 0.3 m so rooms stay passable; raise island_wall_margin",
        )
        for name in ("wall_thickness", "outer_wall_thickness", "corridor_width", "max_room_area"):
            _require(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
        counts = ("corridor_doors_per_side", "clutter_pieces_per_room", "door_clearance", "door_end_margin")
        for name in counts:
            _require(getattr(self, name) >= 0, f"{name} must be >= 0, got {getattr(self, name)}")
        return self
