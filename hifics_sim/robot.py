"""The Franka Panda tabletop: MjSpec construction, physics settings and the ``observe`` pose.

World frame = Panda base frame: the base stands at the origin on the table, whose top is at
z = ``TABLE_TOP_Z``; +x points away from the robot, +y to its left, +z up.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import mujoco
import numpy as np

from assets import ObjectAsset, add_object_body, panda_dir
from assets.panda import PANDA_MAX_OPENING_M
from grasping.hand_model import TCP_OFFSET
from grasping.pointcloud import TABLE_HEIGHT
from hifics_sim.conditions import TABLE_MATERIALS

TABLE_TOP_Z = TABLE_HEIGHT  # the world z of the table top, under this module's name
# Object workspace on the table (metres, world frame): 0.60 m wide x 0.45 m deep, inside the
# measured top-down reach of the Menagerie Panda (x in [0.25, 0.70], |y| <= 0.35).
WORKSPACE_X = (0.26, 0.71)
WORKSPACE_Y = (-0.30, 0.30)
WORKSPACE_CENTER = (0.5 * (WORKSPACE_X[0] + WORKSPACE_X[1]), 0.0)

ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
ARM_ACTUATORS = tuple(f"actuator{i}" for i in range(1, 8))
GRIPPER_ACTUATOR = "gripper"
FINGER_JOINTS = ("finger_joint1", "finger_joint2")
HAND_BODY = "hand"
TCP_SITE = "tcp"
WRIST_CAMERA = "wrist"
OVERVIEW_CAMERA = "overview"
OBJECT_BODY_PREFIX = "obj"
MAX_OPENING = PANDA_MAX_OPENING_M  # the gripper's control range: opening width in metres
# The TCP site sits TCP_OFFSET (grasping.hand_model) along hand z, midway between the fingertip pads.

# The wrist camera sits on the hand's +x side, looking along the approach axis (hand +z), like a
# RealSense on a flange bracket: 9 cm off-axis keeps the fingers out of its 58 degree view.
WRIST_CAMERA_POS = (0.09, 0.0, 0.03)
# MuJoCo camera axes in the hand frame (x right, y up, looking along -z): image right = hand +y,
# image up = hand +x, so that from ``observe`` image-up is the far side of the table (world +x).
WRIST_CAMERA_XYAXES = (0.0, 1.0, 0.0, 1.0, 0.0, 0.0)
# Camera height above the table in ``observe``: the whole 0.60 x 0.45 m workspace fits the view.
OBSERVE_CAMERA_HEIGHT = 0.52

# Gripper: ctrl is the commanded opening width in metres. The stock gain (~4 N of squeeze) cannot
# lift a full can; kp = 2000 N/m on the tendon, clamped at the Franka hand's 140 N, gives ~60 N
# when commanded closed on a 6.6 cm can.
GRIPPER_KP = 2000.0
GRIPPER_KV = 60.0
GRIPPER_FORCE = 140.0
# Finger pads: rubber-like friction and torsional friction, so a pinch resists twisting.
PAD_FRICTION = (1.5, 0.02, 0.0002)

TABLE_GEOM = "table"
WORKSPACE_MAT_GEOM = "workspace_mat"
# Table-top textures (the ``background`` condition): 256 px tiles repeated 3 times per metre give
# ~1.3 mm texels, about the wrist image's pixel size on the table.
TABLE_TEXTURE_SIZE = 256
TABLE_TEXTURE_REPEAT = 3.0


def table_material_name(background: str) -> str:
    return f"table_{background}"


def _periodic_noise(rng: np.random.Generator, size: int, features: float) -> np.ndarray:
    """Smooth noise that tiles seamlessly (low-pass filtered white noise), zero mean, unit std;
    ``features``: about how many blobs across the tile."""
    frequency = np.fft.fftfreq(size) * size
    radius = np.hypot(*np.meshgrid(frequency, frequency))
    field = np.fft.ifft2(np.fft.fft2(rng.standard_normal((size, size))) * np.exp(-((radius / features) ** 2))).real
    return (field - field.mean()) / field.std()


def table_texture(background: str, size: int = TABLE_TEXTURE_SIZE) -> np.ndarray:
    """The (size, size, 3) uint8 tile of one ``TABLE_MATERIALS`` table top; deterministic and
    periodic, so the repeated tile shows no seams. Grain, veins and stripes use whole numbers of
    periods per tile for the same reason."""
    if background not in TABLE_MATERIALS:
        raise ValueError(f"background must be one of {TABLE_MATERIALS}, got {background!r}")
    rng = np.random.default_rng(TABLE_MATERIALS.index(background))
    y, x = np.mgrid[0:size, 0:size] / size
    fine = _periodic_noise(rng, size, size / 4)
    if background in ("light-wood", "dark-wood"):
        base = (0.80, 0.63, 0.45) if background == "light-wood" else (0.34, 0.21, 0.13)
        grain = np.sin(2 * np.pi * (14 * y + 0.35 * _periodic_noise(rng, size, 3)))
        shade = 0.88 + 0.1 * grain + 0.03 * fine
    elif background == "white-laminate":
        base, shade = (0.90, 0.90, 0.87), 1.0 + 0.015 * fine
    elif background == "grey-cloth":
        weave = np.where((np.arange(size)[:, None] + np.arange(size)[None]) % 4 < 2, 1.0, -1.0)
        base, shade = (0.47, 0.48, 0.50), 1.0 + 0.06 * weave + 0.05 * fine
    elif background == "marble":
        veins = np.abs(np.sin(2 * np.pi * (2 * x + 3 * y) + 2.5 * _periodic_noise(rng, size, 4)))
        base, shade = (0.92, 0.91, 0.89), 1.0 - 0.35 * (1 - veins) ** 8 + 0.02 * fine
    elif background == "cardboard":
        flutes = np.cos(2 * np.pi * 48 * x)
        base, shade = (0.67, 0.51, 0.34), 0.95 + 0.04 * flutes + 0.05 * fine
    else:  # green-mat: a cutting mat with a 2.7 cm grid (every 32 texels)
        lines = (np.arange(size) % 32 == 0)[:, None] | (np.arange(size) % 32 == 0)[None]
        base, shade = (0.13, 0.36, 0.25), np.where(lines, 1.8, 1.0) + 0.03 * fine
    return np.clip(255 * shade[..., None] * np.array(base), 0, 255).astype(np.uint8)


def _add_table_materials(spec: mujoco.MjSpec) -> None:
    for background in TABLE_MATERIALS:
        name = table_material_name(background)
        texture = spec.add_texture(
            name=name,
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            width=TABLE_TEXTURE_SIZE,
            height=TABLE_TEXTURE_SIZE,
            nchannel=3,
        )
        texture.data = table_texture(background).tobytes()
        spec.add_material(
            name=name,
            textures=["", name],
            texrepeat=[TABLE_TEXTURE_REPEAT] * 2,
            texuniform=True,
            specular=0.3 if background in ("white-laminate", "marble") else 0.05,
            shininess=0.3,
        )


@dataclass(frozen=True)
class CameraConfig:
    """Wrist camera intrinsics (RealSense D455 colour stream defaults)."""

    width: int = 640
    height: int = 480
    fovy_deg: float = 58.0

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise ValueError(f"camera width/height must be in [16, 4096], got {self.width}x{self.height}")
        if not 10.0 <= self.fovy_deg <= 120.0:
            raise ValueError(f"camera fovy_deg must be in [10, 120], got {self.fovy_deg}")


@dataclass(frozen=True)
class PlacedObject:
    """An object to put into the scene: body name suffix, asset, position and wxyz quaternion."""

    asset: ObjectAsset
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SceneConfig:
    camera: CameraConfig = field(default_factory=CameraConfig)
    overview_size: tuple[int, int] = (640, 480)  # width, height


def object_body_name(index: int) -> str:
    return f"{OBJECT_BODY_PREFIX}{index:02d}"


def _add_robot_tuning(spec: mujoco.MjSpec, camera: CameraConfig) -> None:
    hand = spec.body(HAND_BODY)
    hand.add_site(name=TCP_SITE, pos=[0.0, 0.0, TCP_OFFSET], size=[0.004, 0.004, 0.004], group=5)
    hand.add_camera(
        name=WRIST_CAMERA,
        pos=list(WRIST_CAMERA_POS),
        fovy=camera.fovy_deg,
    )
    cam = spec.camera(WRIST_CAMERA)
    cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    cam.alt.xyaxes = list(WRIST_CAMERA_XYAXES)

    for geom in spec.geoms:
        body = geom.parent.name
        if body in ("left_finger", "right_finger") and geom.type == mujoco.mjtGeom.mjGEOM_BOX:
            geom.friction = list(PAD_FRICTION)
            geom.condim = 4
            geom.solref = [0.005, 1.0]
            geom.solimp = [0.95, 0.99, 0.001, 0.5, 2.0]

    # Replace the stock tendon actuator by one whose ctrl is the opening width (= 2 x split length).
    spec.delete(spec.actuator("actuator8"))
    spec.add_actuator(
        name=GRIPPER_ACTUATOR,
        target="split",
        trntype=mujoco.mjtTrn.mjTRN_TENDON,
        gaintype=mujoco.mjtGain.mjGAIN_FIXED,
        biastype=mujoco.mjtBias.mjBIAS_AFFINE,
        gainprm=[GRIPPER_KP / 2.0] + [0.0] * 9,
        biasprm=[0.0, -GRIPPER_KP, -GRIPPER_KV] + [0.0] * 7,
        ctrlrange=[0.0, MAX_OPENING],
        forcerange=[-GRIPPER_FORCE, GRIPPER_FORCE],
        ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )


def _add_environment(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    spec.option.timestep = 0.002
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    # A higher impratio makes frictional contacts stiffer than normal ones: grasps slip less.
    spec.option.impratio = 10.0
    # Island sleeping: objects at rest stop costing collision and solver time (5x faster steps at
    # level 3); anything that touches them wakes them.
    spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    spec.visual.global_.offwidth = max(config.camera.width, config.overview_size[0], 640)
    spec.visual.global_.offheight = max(config.camera.height, config.overview_size[1], 480)
    spec.visual.quality.shadowsize = 2048
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.headlight.specular = [0.05, 0.05, 0.05]
    spec.stat.extent = 2.0
    spec.stat.center = [0.45, 0.0, 0.0]

    for light in list(spec.lights):
        spec.delete(light)
    world = spec.worldbody
    world.add_light(
        name="key",
        pos=[0.5, -0.4, 1.6],
        dir=[0.0, 0.25, -1.0],
        diffuse=[0.4, 0.4, 0.4],
        specular=[0.1, 0.1, 0.1],
        castshadow=True,
    )
    world.add_light(
        name="fill",
        pos=[0.6, 0.6, 1.4],
        dir=[0.0, -0.4, -1.0],
        diffuse=[0.2, 0.2, 0.2],
        specular=[0.0, 0.0, 0.0],
        castshadow=False,
    )

    spec.add_texture(
        name="floor_tex",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.32, 0.34, 0.36],
        rgb2=[0.26, 0.28, 0.30],
        width=256,
        height=256,
    )
    spec.add_material(name="floor_mat", textures=["", "floor_tex"], texrepeat=[6, 6])
    spec.add_material(name="table_mat", rgba=[0.56, 0.47, 0.38, 1.0], specular=0.05, shininess=0.05)
    spec.add_material(name="leg_mat", rgba=[0.35, 0.35, 0.38, 1.0])
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[3, 3, 0.05],
        pos=[0, 0, TABLE_TOP_Z - 0.75],
        material="floor_mat",
    )
    table_half = (0.65, 0.65, 0.025)
    table_center = (0.40, 0.0, TABLE_TOP_Z - table_half[2])
    _add_table_materials(spec)
    world.add_geom(
        name=TABLE_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(table_half),
        pos=list(table_center),
        material="table_mat",
        friction=[0.8, 0.005, 0.0001],
    )
    # A mat marking the object workspace (visual only): gives people and models a visual reference.
    spec.add_material(name="mat_mat", rgba=[0.64, 0.56, 0.46, 1.0], specular=0.0, shininess=0.0)
    world.add_geom(
        name=WORKSPACE_MAT_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.5 * (WORKSPACE_X[1] - WORKSPACE_X[0]) + 0.03, 0.5 * (WORKSPACE_Y[1] - WORKSPACE_Y[0]) + 0.03, 0.0005],
        pos=[WORKSPACE_CENTER[0], WORKSPACE_CENTER[1], TABLE_TOP_Z + 0.0005],
        material="mat_mat",
        contype=0,
        conaffinity=0,
    )
    for sx in (-1, 1):
        for sy in (-1, 1):
            world.add_geom(
                name=f"table_leg_{'p' if sx > 0 else 'n'}{'p' if sy > 0 else 'n'}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.025, 0.025, 0.36],
                pos=[table_center[0] + sx * 0.6, sy * 0.6, TABLE_TOP_Z - 0.05 - 0.36],
                material="leg_mat",
                contype=0,
                conaffinity=0,
            )
    # Overview: from the far side of the table, looking back at the robot and the workspace.
    eye = np.array([1.2, -0.75, 0.95])
    target = np.array([0.38, 0.0, 0.12])
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    world.add_camera(
        name=OVERVIEW_CAMERA,
        pos=eye.tolist(),
        fovy=45.0,
    )
    overview = spec.camera(OVERVIEW_CAMERA)
    overview.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    overview.alt.xyaxes = [*right.tolist(), *up.tolist()]


def build_scene_spec(objects: Sequence[PlacedObject] = (), config: SceneConfig | None = None) -> mujoco.MjSpec:
    """Build the tabletop scene: table, floor, lights, cameras, the tuned Panda and ``objects``.

    Object ``i`` becomes the free body ``obj{i:02d}``; the ``observe`` keyframe holds the arm's
    observation pose with the gripper open.
    """
    config = config or SceneConfig()
    spec = mujoco.MjSpec.from_file(str(panda_dir() / "panda.xml"))
    spec.modelname = "hifics_tabletop"
    for key in list(spec.keys):
        spec.delete(key)
    # Like the real Franka controller, compensate the arm's weight so position tracking is exact.
    for body in spec.bodies:
        if body.name.startswith("link") or body.name in (HAND_BODY, "left_finger", "right_finger"):
            body.gravcomp = 1.0
    _add_robot_tuning(spec, config.camera)
    _add_environment(spec, config)
    for index, placed in enumerate(objects):
        add_object_body(spec.worldbody, placed.asset, object_body_name(index), placed.position, placed.quaternion)
    arm_q = observe_arm_qpos()
    n_free = 7 * len(objects)
    qpos = np.zeros(9 + n_free)
    qpos[:7] = arm_q
    qpos[7:9] = MAX_OPENING / 2.0
    for index, placed in enumerate(objects):
        qpos[9 + 7 * index : 9 + 7 * index + 3] = placed.position
        qpos[9 + 7 * index + 3 : 9 + 7 * index + 7] = placed.quaternion
    ctrl = np.concatenate([arm_q, [MAX_OPENING]])
    spec.add_key(name="observe", qpos=qpos.tolist(), ctrl=ctrl.tolist())
    return spec


def top_down_quaternion(yaw: float = 0.0) -> np.ndarray:
    """wxyz of a hand pointing straight down (hand z = world -z) with hand x at ``yaw`` from world x."""
    half = 0.5 * yaw
    # Rotation about world z by yaw, times the 180 degree flip about x.
    return np.array([0.0, np.cos(half), np.sin(half), 0.0])


@lru_cache(maxsize=1)
def observe_arm_qpos() -> tuple[float, ...]:
    """Arm joint angles that put the wrist camera straight above the workspace centre, looking down."""
    import mink

    spec = mujoco.MjSpec.from_file(str(panda_dir() / "panda.xml"))
    _add_robot_tuning(spec, CameraConfig())
    model = spec.compile()
    configuration = mink.Configuration(model)
    q0 = model.key("home").qpos.copy() if model.nkey else np.zeros(model.nq)
    configuration.update(q0)
    # The camera is offset along hand +x (= world +x when looking down with yaw 0).
    hand_target = np.array(
        [
            WORKSPACE_CENTER[0] - WRIST_CAMERA_POS[0],
            WORKSPACE_CENTER[1] - WRIST_CAMERA_POS[1],
            TABLE_TOP_Z + OBSERVE_CAMERA_HEIGHT + WRIST_CAMERA_POS[2],
        ]
    )
    target = mink.SE3.from_rotation_and_translation(mink.SO3(top_down_quaternion()), hand_target)
    task = mink.FrameTask(HAND_BODY, "body", position_cost=1.0, orientation_cost=1.0)
    task.set_target(target)
    posture = mink.PostureTask(model, cost=1e-3)
    posture.set_target(q0)
    limits = [mink.ConfigurationLimit(model)]
    dt = 0.05
    for _ in range(400):
        velocity = mink.solve_ik(configuration, [task, posture], dt, "daqp", limits=limits)
        configuration.integrate_inplace(velocity, dt)
        if np.linalg.norm(task.compute_error(configuration)) < 1e-6:
            break
    return tuple(float(v) for v in configuration.q[:7])
