"""A physical embodiment simulated by MuJoCo-MJX: a planar base with a camera on a pan joint.

The body is a sphere of ``WorldConfig.agent_radius`` on three joints (slide x, slide y, hinge yaw);
a camera body sits on it on a pan hinge. Every joint is driven by a position servo
(``MjxConfig.servo_frequency``, critically damped by joint damping, ``implicitfast`` integrator so
the stiff damping stays stable). One env step turns the joint action into servo targets and runs
``MjxConfig.substeps`` physics steps (``mjx.step``):

- FORWARD: the base's x, y targets are its current position plus ``forward_step`` along the body
  heading (both with the actuation errors where they are on); TURN_*: the yaw target moves one
  heading step. A FORWARD that travels less than ``collision_fraction`` of its step ``collided``:
  the sphere met a wall box (and, unlike the grid world, it may slide along it).
- Camera actions turn the camera's *world* heading (SPEC 1): the pan target is the new camera
  heading relative to the new body heading, so KEEP with a body turn counter-rotates the motor.

The pose the env reads (sensing, mapping, FOUND, metrics) comes from the physics: position = the
slide joints, headings = yaw and yaw + pan rounded to the heading lattice (the sensors, the mapper
and the networks work on the lattice; the servo leaves well under half a step of error).
``motor_moved`` is SPEC 1's rule on that pose; the camera motor's energy (joules, the integral of
|actuator force x pan velocity|) is summed per episode and reported as ``info["camera_energy"]``.

Scenes differ in walls, so the physics model is one template with ``B`` wall-box slots (B = the
most boxes any scene of the bank needs); every env writes its scene's boxes into the slots (unused
ones lie far below the floor). Contacts: MJX's broadphase keeps the ``max_contacts`` nearest boxes.
Per-env state is small: joint positions, velocities and the episode's energy; the MJX ``Data`` is
rebuilt from a template each step.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxcam import kinematics
from jaxcam.config import MjxConfig, SensorConfig, WorldConfig, heading_radians
from jaxcam.embodiment import Movement
from jaxcam.mjx import require
from jaxcam.mjx.scene_export import (
    AGENT_GROUP,
    box_geometry,
    box_lines,
    frame_geometry,
    mjcf_document,
    wall_boxes,
)

UNUSED_DEPTH = 100.0  # metres below the floor where unused wall slots lie (no ray or contact reaches them)
UNUSED_HALF_SIZE = 1e-3  # metres: unused slots are tiny boxes
CAMERA_MASS = 0.05  # kg of the camera body (ours; the base's mass is MjxConfig.base_mass)
X, Y, YAW, PAN = range(4)  # joint (and actuator) order


@struct.dataclass
class WallBank:
    """Every scene's wall boxes, padded to one count: float32[S, B, 3] centres and half sizes."""

    centres: jax.Array
    halves: jax.Array


@struct.dataclass
class MjxParams:
    """The embodiment's device data in ``EnvParams.embodiment``."""

    model: object  # mjx.Model of the template (wall slots + the agent)
    data: object  # mjx.Data at rest, the template every step starts from
    walls: WallBank


@struct.dataclass
class BodyState:
    """Per-env physics state: joint positions and velocities (x, y, yaw, pan), energy so far."""

    qpos: jax.Array  # float32[4]
    qvel: jax.Array  # float32[4]
    camera_energy: jax.Array  # float32 joules of the camera motor in this episode


def scene_walls(occupancy, cell_size: float, sensor: SensorConfig, config: MjxConfig):
    """(centres, halves) float64[B, 3] of a grid's merged wall boxes and its frame."""
    centres, halves = box_geometry(wall_boxes(occupancy, config), cell_size, sensor.wall_height)
    frame_centres, frame_halves = frame_geometry(np.shape(occupancy), cell_size, sensor.wall_height)
    return np.concatenate([centres, frame_centres]), np.concatenate([halves, frame_halves])


def pad_walls(centres, halves, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The boxes padded to ``count`` slots with tiny boxes far below the floor."""
    missing = count - len(centres)
    if missing < 0:
        raise ValueError(f"{len(centres)} wall boxes do not fit {count} slots")
    unused_centres = np.tile([0.0, 0.0, -UNUSED_DEPTH], (missing, 1))
    unused_halves = np.full((missing, 3), UNUSED_HALF_SIZE)
    return (np.concatenate([centres, unused_centres]).astype(np.float32),
            np.concatenate([halves, unused_halves]).astype(np.float32))


def wall_bank(occupancy_bank, cell_size: float, sensor: SensorConfig, config: MjxConfig) -> WallBank:
    """The padded boxes of every grid of ``occupancy_bank`` bool[S, H, W]."""
    walls = [scene_walls(occupancy, cell_size, sensor, config) for occupancy in np.asarray(occupancy_bank)]
    count = max(len(centres) for centres, _ in walls)
    padded = [pad_walls(centres, halves, count) for centres, halves in walls]
    return WallBank(centres=jnp.asarray(np.stack([c for c, _ in padded])),
                    halves=jnp.asarray(np.stack([h for _, h in padded])))


def agent_mjcf(world: WorldConfig, sensor: SensorConfig, config: MjxConfig) -> tuple[list[str], list[str]]:
    """(worldbody lines, actuator section) of the planar base with the pan camera."""
    radius = world.agent_radius
    frequency = config.servo_frequency
    moving_mass = config.base_mass + CAMERA_MASS
    # Yaw inertia is set by the armature (the sphere's own is tiny); kp = inertia * w^2, damping 2 * inertia * w.
    yaw_inertia, pan_inertia = config.base_mass, config.camera_inertia

    def joint(name, kind, axis, inertia, armature):
        return (f'        <joint name="{name}" type="{kind}" axis="{axis}" armature="{armature:.6g}" '
                f'damping="{2 * inertia * frequency:.6g}"/>')

    body = [
        f'    <body name="base" pos="0 0 {radius:.6g}">',
        joint("x", "slide", "1 0 0", moving_mass, 0.0),
        joint("y", "slide", "0 1 0", moving_mass, 0.0),
        joint("yaw", "hinge", "0 0 1", yaw_inertia, yaw_inertia),
        f'      <geom name="base" type="sphere" size="{radius:.6g}" mass="{config.base_mass:.6g}" material="wall" '
        f'group="{AGENT_GROUP}" contype="1" conaffinity="1"/>',
        f'      <body name="camera" pos="0 0 {sensor.camera_height - radius:.6g}">',
        "  " + joint("pan", "hinge", "0 0 1", pan_inertia, pan_inertia),
        f'        <geom name="camera" type="sphere" size="0.03" mass="{CAMERA_MASS:.6g}" material="wall" '
        f'group="{AGENT_GROUP}" contype="0" conaffinity="0"/>',
        "      </body>",
        "    </body>",
    ]
    gains = {"x": moving_mass, "y": moving_mass, "yaw": yaw_inertia, "pan": pan_inertia}
    actuators = ["  <actuator>"] + [
        f'    <position name="{name}" joint="{name}" kp="{inertia * frequency ** 2:.6g}"/>'
        for name, inertia in gains.items()
    ] + ["  </actuator>"]
    return body, actuators


def template_mjcf(count: int, world: WorldConfig, sensor: SensorConfig, config: MjxConfig) -> str:
    """MJCF of the embodiment's model: ``count`` wall slots and the agent."""
    centres, halves = pad_walls(np.zeros((0, 3)), np.zeros((0, 3)), count)
    body, actuators = agent_mjcf(world, sensor, config)
    option = (f'  <option timestep="{config.timestep:.6g}" integrator="implicitfast" gravity="0 0 0"/>\n'
              f'  <custom>\n    <numeric name="max_contact_points" data="{config.max_contacts}"/>\n'
              f'    <numeric name="max_geom_pairs" data="{config.max_contacts}"/>\n  </custom>')
    return mjcf_document(box_lines(centres, halves, "wall"), body, actuators, option, "jaxcam_embodiment")


def with_walls(model, centres, halves):
    """The model with its first ``B`` geoms (the wall slots) set to the boxes ``centres``, ``halves``."""
    count = centres.shape[0]
    aabb = jnp.concatenate([jnp.zeros_like(halves), halves], axis=-1)
    return model.replace(
        geom_pos=model.geom_pos.at[:count].set(centres),
        geom_size=model.geom_size.at[:count].set(halves),
        geom_rbound=model.geom_rbound.at[:count].set(jnp.linalg.norm(halves, axis=-1)),
        geom_aabb=model.geom_aabb.at[:count].set(aabb),
    )


class MjxEmbodiment:
    """The MJX move step (module docstring); ``EnvConfig.embodiment = "mjx"``."""

    name = "mjx"
    metrics = ("camera_energy",)  # what episode_info adds to info: the camera motor's joules in the episode

    def __init__(self, config):
        self.mujoco, self.mjx = require()
        self.world: WorldConfig = config.core.world
        self.sensor: SensorConfig = config.core.sensor
        self.config: MjxConfig = config.mjx

    # ------------------------------------------------------------------ built once, on the host
    def make_params(self, occupancy_bank, cell_size: float) -> MjxParams:
        """The template model, its rest data and every scene's walls (``EnvParams.embodiment``)."""
        walls = wall_bank(occupancy_bank, cell_size, self.sensor, self.config)
        count = walls.centres.shape[1]
        host_model = self.mujoco.MjModel.from_xml_string(template_mjcf(count, self.world, self.sensor, self.config))
        model = self.mjx.put_model(host_model, impl="jax")
        return MjxParams(model=model, data=self.mjx.make_data(model, impl="jax"), walls=walls)

    # ------------------------------------------------------------------ the move step
    def initial_body(self, pose: kinematics.Pose, params: MjxParams) -> BodyState:
        yaw = heading_radians(pose.body_heading.astype(jnp.float32), self.world)
        relative = (pose.camera_heading - pose.body_heading).astype(jnp.float32)
        pan = kinematics.wrap_angle(heading_radians(relative, self.world))
        qpos = jnp.stack([pose.position[0], pose.position[1], yaw, pan]).astype(jnp.float32)
        return BodyState(qpos=qpos, qvel=jnp.zeros(4, jnp.float32), camera_energy=jnp.zeros((), jnp.float32))

    def targets(self, body: BodyState, pose, navigation_action, camera_action, errors):
        """float32[4] servo targets (x, y, yaw, pan) and the commanded forward length (metres)."""
        world = self.world
        body_turn = jnp.where(navigation_action == kinematics.TURN_LEFT, 1,
                              jnp.where(navigation_action == kinematics.TURN_RIGHT, -1, 0))
        camera_turn = jnp.where(camera_action == kinematics.TURN_CAMERA_LEFT, 1,
                                jnp.where(camera_action == kinematics.TURN_CAMERA_RIGHT, -1, 0))
        forward = navigation_action == kinematics.FORWARD
        heading = heading_radians(pose.body_heading.astype(jnp.float32), world)
        length = jnp.where(forward, jnp.maximum(world.forward_step + errors[0], 0.0), 0.0)
        direction = heading + errors[1]
        position = body.qpos[:2] + length * jnp.stack([jnp.cos(direction), jnp.sin(direction)])
        # Targets are unwrapped around the joint's current angle: the servo takes the short way.
        new_body = heading_radians((pose.body_heading + body_turn).astype(jnp.float32), world)
        new_body = new_body + jnp.where(body_turn != 0, errors[1], 0.0)
        yaw = body.qpos[YAW] + kinematics.wrap_angle(new_body - body.qpos[YAW])
        relative = heading_radians((pose.camera_heading + camera_turn - pose.body_heading - body_turn)
                                   .astype(jnp.float32), world)
        pan = body.qpos[PAN] + kinematics.wrap_angle(relative - body.qpos[PAN])
        return jnp.stack([position[0], position[1], yaw, pan]), length

    def read_pose(self, qpos) -> kinematics.Pose:
        """The env's pose from joint positions: headings rounded to the lattice."""
        step = math.radians(self.world.heading_step_degrees)
        count = self.world.heading_count
        body = jnp.mod(jnp.round(qpos[YAW] / step).astype(jnp.int32), count)
        camera = jnp.mod(jnp.round((qpos[YAW] + qpos[PAN]) / step).astype(jnp.int32), count)
        return kinematics.Pose(position=qpos[:2].astype(jnp.float32), body_heading=body, camera_heading=camera)

    def simulate(self, params: MjxParams, scene_index, body: BodyState, targets):
        """(qpos, qvel, camera energy in joules) after ``substeps`` physics steps toward ``targets``."""
        mjx = self.mjx
        walls = params.walls
        model = with_walls(params.model, walls.centres[scene_index], walls.halves[scene_index])
        data = params.data.replace(qpos=body.qpos, qvel=body.qvel, ctrl=targets)
        timestep = self.config.timestep

        def substep(carry, _):
            data, energy = carry
            data = mjx.step(model, data)
            power = jnp.abs(data.actuator_force[PAN] * data.qvel[PAN])
            return (data, energy + power * timestep), None

        (data, energy), _ = jax.lax.scan(substep, (data, jnp.zeros((), jnp.float32)), None,
                                         length=self.config.substeps)
        return data.qpos.astype(jnp.float32), data.qvel.astype(jnp.float32), energy

    def move(self, key, occupancy, scene_index, body: BodyState, pose, navigation_action, camera_action,
             params: MjxParams) -> Movement:
        errors = (kinematics.actuation_errors(key, self.world) if self.world.actuation_noise
                  else jnp.zeros(2, jnp.float32))
        targets, length = self.targets(body, pose, navigation_action, camera_action, errors)
        qpos, qvel, energy = self.simulate(params, scene_index, body, targets)
        new_pose = self.read_pose(qpos)
        travelled = jnp.linalg.norm(qpos[:2] - body.qpos[:2])
        collided = (navigation_action == kinematics.FORWARD) & (travelled < self.config.collision_fraction * length)
        motor_moved = (kinematics.relative_camera_heading(new_pose, self.world)
                       != kinematics.relative_camera_heading(pose, self.world))
        new_body = BodyState(qpos=qpos, qvel=qvel, camera_energy=body.camera_energy + energy)
        return Movement(pose=new_pose, body=new_body, collided=collided, motor_moved=motor_moved)

    def episode_info(self, body: BodyState) -> dict[str, jax.Array]:
        """The camera motor's energy so far in the episode (joules): ``info["camera_energy"]``."""
        return {"camera_energy": body.camera_energy}
