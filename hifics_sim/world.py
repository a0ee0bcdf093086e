"""One compiled tabletop model holding every catalog object; each scene activates a subset.

Compiling the Panda with its meshes takes about a second, so the model is compiled once per
process. Objects not in the current scene are *parked*: below the floor, with contacts disabled
(per geom and per body, so that the collision broadphase skips them too), gravity compensated so
they stay put (island sleeping then stops their simulation), and their visual geoms moved to a
geom group no renderer draws (a hundred hidden objects would otherwise still cost every frame).
A scene moves its objects by qpos and restores their contacts and visual group.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from assets import ObjectAsset, catalog
from assets.catalog import VISUAL_GROUP
from assets.packs import MAX_REST_TILT_DEG
from hifics_sim.conditions import ConditionDraw, LightingDraw, kelvin_rgb
from hifics_sim.rendering import CameraFrame, CameraRenderer, camera_pose, d455_depth, luminance, sensor_rgb
from hifics_sim.robot import (
    ARM_JOINTS,
    TABLE_GEOM,
    TABLE_TOP_Z,
    WORKSPACE_CENTER,
    WORKSPACE_MAT_GEOM,
    WORKSPACE_X,
    WORKSPACE_Y,
    WRIST_CAMERA,
    PlacedObject,
    SceneConfig,
    build_scene_spec,
    object_body_name,
    table_material_name,
)

PARK_Z = TABLE_TOP_Z - 2.0
# Objects are released this far above the table and fall into contact while settling.
DROP_HEIGHT = 0.002
SETTLE_SPEED = 1e-3  # m/s: "settled" means every object slower than 1 mm/s
SETTLE_MAX_TIME = 3.0  # s
# Settled objects further than this from their placement, or tipped past this angle, are rejected.
MAX_SETTLE_SHIFT = 0.02
MAX_TILT_DEG = MAX_REST_TILT_DEG  # the same bound an asset pack's drop test applies
VISIBILITY_IMAGE = (160, 120)  # width, height of the occlusion check renders
# Pixels added around an object's projected bounding box: the rasteriser's float32 projection may
# land a pixel centre a hair outside the exact one.
IMAGE_BOX_MARGIN_PX = 1.0
_BOX_CORNERS = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (-1.0, 1.0)])
PARKED_GROUP = 5  # geom group of parked objects' visual geoms: renderers show groups 0-2 only
LIGHT_FIELDS = ("light_pos", "light_dir", "light_diffuse", "light_specular")
HEADLIGHT_FIELDS = ("ambient", "diffuse", "specular")
# MuJoCo -> OpenCV camera axes, as a 4x4 transform (its own inverse).
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class SettledLayout:
    positions: np.ndarray  # (n, 3)
    quaternions: np.ndarray  # (n, 4) wxyz
    visible_fraction: np.ndarray  # (n,) visible / unoccluded pixels from the observe view
    stable: bool  # settled within the time limit, nothing moved or tipped too far
    settle_time: float  # simulated seconds


@dataclass(frozen=True)
class SavedScene:
    """A settled scene as ``TabletopWorld.save_scene`` found it, for ``restore_scene``.

    ``data`` is a whole copy of the simulation data, not the ``mj_getState`` vector: island sleeping
    keeps its bookkeeping outside every ``mjtState`` element (``tree_asleep`` and the awake lists
    derived from it, which the engine updates only as trees fall asleep or wake, and which Python
    cannot recompute), so a scene restored from ``mjSTATE_INTEGRATION``, even with ``tree_asleep``
    copied back, steps differently (measured: grasps ending micrometres to millimetres apart). The
    copy holds that state, warm start, controls and time alike: ~2 MB, under a millisecond.
    """

    active: tuple[int, ...]  # catalog indices of the scene's objects, in scene order
    condition_draw: ConditionDraw | None
    data: mujoco.MjData


def _disjoint_groups(boxes: np.ndarray) -> list[list[int]]:
    """Indices of ``boxes`` (u0, v0, u1, v1) in groups of pairwise disjoint boxes, first fit in index order."""
    groups: list[list[int]] = []
    for k, (u0, v0, u1, v1) in enumerate(boxes):
        for group in groups:
            others = boxes[group]
            if not np.any((others[:, 0] <= u1) & (u0 <= others[:, 2]) & (others[:, 1] <= v1) & (v0 <= others[:, 3])):
                group.append(k)
                break
        else:
            groups.append([k])
    return groups


def _tilt_deg(quaternion: np.ndarray) -> float:
    w, x, y, z = quaternion
    # z-axis of the body in the world: third column of the rotation matrix
    zz = 1.0 - 2.0 * (x * x + y * y)
    return float(np.degrees(np.arccos(np.clip(zz, -1.0, 1.0))))


class TabletopWorld:
    """The robot, the table and every catalog object in one model, plus the wrist renderer."""

    def __init__(self, config: SceneConfig | None = None, object_assets: Sequence[ObjectAsset] | None = None) -> None:
        self.config = config or SceneConfig()
        self.assets: list[ObjectAsset] = list(object_assets if object_assets is not None else catalog())
        self._variant_index = {asset.variant: i for i, asset in enumerate(self.assets)}
        parked = [PlacedObject(asset, self._park_position(i)) for i, asset in enumerate(self.assets)]
        self.model = build_scene_spec(parked, self.config).compile()
        # The robot and table alone: IK solves there (see grasping.TcpIK), 9 DoFs instead of 165.
        self.robot_model = build_scene_spec((), self.config).compile()
        self.data = mujoco.MjData(self.model)
        model = self.model
        self._observe_key = model.key("observe").id
        self._body_ids = np.array([model.body(object_body_name(i)).id for i in range(len(self.assets))])
        joint_ids = [model.body_jntadr[b] for b in self._body_ids]
        self._qpos_adr = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self._dof_adr = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self._geoms = [np.nonzero(model.geom_bodyid == b)[0] for b in self._body_ids]
        self._contype = model.geom_contype.copy()
        self._conaffinity = model.geom_conaffinity.copy()
        self._body_contype = model.body_contype.copy()
        self._body_conaffinity = model.body_conaffinity.copy()
        self._visual_geoms = [geoms[model.geom_group[geoms] == VISUAL_GROUP] for geoms in self._geoms]
        self._arm_qpos_adr = np.array([model.jnt_qposadr[model.joint(name).id] for name in ARM_JOINTS])
        self.active: list[int] = []  # catalog indices of the scene's objects, in scene order
        camera = self.config.camera
        self.renderer = CameraRenderer(model, camera.width, camera.height)
        self._visibility_renderer: CameraRenderer | None = None
        self._framing_renderer: CameraRenderer | None = None
        self._park_all()
        # The built model's look, which ``apply_conditions`` starts from every time.
        self._key_light, self._fill_light = model.light("key").id, model.light("fill").id
        self._nominal_lights = {name: getattr(model, name).copy() for name in LIGHT_FIELDS}
        self._nominal_headlight = {name: getattr(model.vis.headlight, name).copy() for name in HEADLIGHT_FIELDS}
        self._key_target = np.array([*WORKSPACE_CENTER, TABLE_TOP_Z])
        self._key_distance = float(
            np.linalg.norm(self._nominal_lights["light_pos"][self._key_light] - self._key_target)
        )
        self._table_geom, self._mat_geom = model.geom(TABLE_GEOM).id, model.geom(WORKSPACE_MAT_GEOM).id
        self._nominal_table = (int(model.geom_matid[self._table_geom]), int(model.geom_group[self._mat_geom]))
        self._wrist_camera = model.camera(WRIST_CAMERA).id
        self._nominal_mount = (model.cam_pos[self._wrist_camera].copy(), model.cam_quat[self._wrist_camera].copy())
        self.condition_draw: ConditionDraw | None = None

    # -- layout -------------------------------------------------------------------------------

    @property
    def workspace(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return WORKSPACE_X, WORKSPACE_Y

    def _park_position(self, index: int) -> tuple[float, float, float]:
        return (-1.0 + 0.4 * (index % 8), -1.5 + 0.4 * (index // 8), PARK_Z)

    def _park_all(self) -> None:
        self.model.geom_contype[:] = self._contype
        self.model.geom_conaffinity[:] = self._conaffinity
        for index in range(len(self.assets)):
            self._set_active(index, False)
        self.active = []

    def _set_active(self, index: int, active: bool) -> None:
        model, geoms, body = self.model, self._geoms[index], self._body_ids[index]
        model.geom_contype[geoms] = self._contype[geoms] if active else 0
        model.geom_conaffinity[geoms] = self._conaffinity[geoms] if active else 0
        model.body_contype[body] = self._body_contype[body] if active else 0
        model.body_conaffinity[body] = self._body_conaffinity[body] if active else 0
        model.geom_group[self._visual_geoms[index]] = VISUAL_GROUP if active else PARKED_GROUP
        model.body_gravcomp[body] = 0.0 if active else 1.0

    def index_of(self, asset: ObjectAsset) -> int:
        try:
            return self._variant_index[asset.variant]
        except KeyError:
            raise ValueError(f"asset {asset.variant!r} is not part of this world's catalog") from None

    def arrange(self, assets: Sequence[ObjectAsset], positions: np.ndarray, quaternions: np.ndarray) -> None:
        """Reset to ``observe`` and put ``assets`` (distinct variants) at the given poses; park the rest."""
        indices = [self.index_of(asset) for asset in assets]
        if len(set(indices)) != len(indices):
            raise ValueError("a scene may use each catalog variant at most once")
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._observe_key)
        self._activate(indices)
        for index, position, quaternion in zip(indices, positions, quaternions, strict=True):
            adr = self._qpos_adr[index]
            self.data.qpos[adr : adr + 3] = position
            self.data.qpos[adr + 3 : adr + 7] = quaternion
        mujoco.mj_forward(self.model, self.data)

    def _activate(self, indices: Sequence[int]) -> None:
        """Unpark the catalog objects ``indices`` (the scene's, in scene order) and park every other."""
        self._park_all()
        for index in indices:
            self._set_active(index, True)
        self.active = list(indices)

    def object_poses(self) -> tuple[np.ndarray, np.ndarray]:
        adr = self._qpos_adr[self.active]
        qpos = self.data.qpos
        positions = np.array([qpos[a : a + 3] for a in adr]).reshape(-1, 3)
        quaternions = np.array([qpos[a + 3 : a + 7] for a in adr]).reshape(-1, 4)
        return positions, quaternions

    def object_body_ids(self) -> list[int]:
        """Body ids of the scene's objects, in scene order."""
        return [int(self._body_ids[i]) for i in self.active]

    def object_speeds(self) -> np.ndarray:
        adr = self._dof_adr[self.active]
        return np.array([np.linalg.norm(self.data.qvel[a : a + 3]) for a in adr])

    def settle(self, max_time: float = SETTLE_MAX_TIME) -> tuple[bool, float]:
        """Step until every active object is slower than 1 mm/s; the arm holds ``observe``."""
        steps_per_check = 25
        elapsed = 0.0
        dt = self.model.opt.timestep
        # Let contacts form before judging speeds: a body resting in the air reads 0 m/s at t=0.
        mujoco.mj_step(self.model, self.data, nstep=steps_per_check)
        elapsed += steps_per_check * dt
        while elapsed < max_time:
            mujoco.mj_step(self.model, self.data, nstep=steps_per_check)
            elapsed += steps_per_check * dt
            if not self.active or self.object_speeds().max() < SETTLE_SPEED:
                return True, elapsed
        return False, elapsed

    def settle_layout(self, assets: Sequence[ObjectAsset], xy: np.ndarray, quaternions: np.ndarray) -> SettledLayout:
        """Drop ``assets`` at table height at ``xy``, settle, and measure visibility from ``observe``."""
        positions = np.column_stack([xy, np.full(len(xy), TABLE_TOP_Z + DROP_HEIGHT)])
        self.arrange(assets, positions, quaternions)
        settled, elapsed = self.settle()
        final_positions, final_quaternions = self.object_poses()
        shift = np.linalg.norm(final_positions[:, :2] - positions[:, :2], axis=1)
        tilts = np.array([_tilt_deg(q) if a.upright else 0.0 for a, q in zip(assets, final_quaternions, strict=True)])
        tilt_changes = np.array(
            [abs(_tilt_deg(q) - _tilt_deg(q0)) for q, q0 in zip(final_quaternions, quaternions, strict=True)]
        )
        stable = bool(
            settled
            and shift.max(initial=0.0) <= MAX_SETTLE_SHIFT
            and tilts.max(initial=0.0) <= MAX_TILT_DEG
            and tilt_changes.max(initial=0.0) <= MAX_TILT_DEG
            and np.all(final_positions[:, 2] > TABLE_TOP_Z - 0.01)
        )
        return SettledLayout(
            positions=final_positions,
            quaternions=final_quaternions,
            visible_fraction=self.visible_fractions(),
            stable=stable,
            settle_time=elapsed,
        )

    def save_scene(self) -> SavedScene:
        """The current scene (objects, conditions, simulation state), for ``restore_scene``."""
        data = mujoco.MjData(self.model)
        mujoco.mj_copyData(data, self.model, self.data)
        return SavedScene(tuple(self.active), self.condition_draw, data)

    def restore_scene(self, saved: SavedScene) -> None:
        """Put the world back exactly as ``save_scene`` found it, whatever ran in between.

        The model's per-scene fields (contacts, parking, lights, table, camera mount) are set again by
        the code that set them, so this stays complete as that code changes; the data is copied whole.
        """
        self._activate(saved.active)
        self.apply_conditions(saved.condition_draw)
        mujoco.mj_copyData(self.data, self.model, saved.data)

    # -- conditions ---------------------------------------------------------------------------

    def apply_conditions(self, draw: ConditionDraw | None) -> None:
        """Set the lights, the table top and the wrist camera mount of ``draw``, from the built
        model's own (``None``: exactly those, version 1's rendering); ``render_observation`` then
        applies its sensor models. Scene sampling needs the nominal camera: apply ``None`` before
        ``scenes.sample_scene`` and the draw after it."""
        model = self.model
        for name, value in self._nominal_lights.items():
            getattr(model, name)[:] = value
        for name, value in self._nominal_headlight.items():
            getattr(model.vis.headlight, name)[:] = value
        model.geom_matid[self._table_geom], model.geom_group[self._mat_geom] = self._nominal_table
        model.cam_pos[self._wrist_camera], model.cam_quat[self._wrist_camera] = self._nominal_mount
        self.condition_draw = draw
        if draw is not None:
            if draw.lighting is not None:
                self._set_lighting(draw.lighting)
            if draw.background is not None:
                model.geom_matid[self._table_geom] = model.material(table_material_name(draw.background)).id
                # The workspace mat would cover most of the table top: hide it.
                model.geom_group[self._mat_geom] = PARKED_GROUP
            if draw.camera_offset is not None:
                self._move_wrist_camera(np.array(draw.camera_offset))
        # Lights and cameras are placed by kinematics; physics state stays as it is.
        mujoco.mj_kinematics(model, self.data)
        mujoco.mj_camlight(model, self.data)

    def _set_lighting(self, lighting: LightingDraw) -> None:
        model, lights = self.model, self._nominal_lights
        tint = kelvin_rgb(lighting.kelvin)
        for light, gain in ((self._key_light, lighting.gain), (self._fill_light, lighting.gain * lighting.fill_ratio)):
            model.light_diffuse[light] = lights["light_diffuse"][light] * gain * tint
            model.light_specular[light] = lights["light_specular"][light] * gain * tint
        # The key light keeps its distance from the workspace centre and shines at it from the new direction.
        direction = np.array(lighting.key_direction)
        model.light_dir[self._key_light] = direction
        model.light_pos[self._key_light] = self._key_target - self._key_distance * direction
        # The head light stands for the room's ambient light: it dims and brightens with the rest.
        for name, value in self._nominal_headlight.items():
            getattr(model.vis.headlight, name)[:] = value * lighting.gain

    def _move_wrist_camera(self, offset: np.ndarray) -> None:
        """Move the wrist camera on the hand so its world pose becomes nominal pose @ ``offset``
        (OpenCV axes): in MuJoCo's camera axes the mount gains ``F offset F``."""
        position, quaternion = self._nominal_mount
        mount = np.eye(4)
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, quaternion)
        mount[:3, :3], mount[:3, 3] = rotation.reshape(3, 3), position
        moved = mount @ _MJ_TO_CV @ offset @ _MJ_TO_CV
        moved_quaternion = np.zeros(4)
        mujoco.mju_mat2Quat(moved_quaternion, moved[:3, :3].flatten())
        self.model.cam_pos[self._wrist_camera] = moved[:3, 3]
        self.model.cam_quat[self._wrist_camera] = moved_quaternion

    def render_observation(self, view: int = 0) -> CameraFrame:
        """The wrist camera's observation under the applied conditions (``apply_conditions``).

        The images pass through the draw's sensor models (each view with its own noise stream);
        with ``camera_jitter="uncalibrated"`` the frame reports the nominal camera pose while the
        image comes from the moved camera. Segmentation is the rendered image's, noise-free.
        """
        frame = self.render_wrist()
        draw = self.condition_draw
        if draw is None:
            return frame
        rgb, depth, pose = frame.rgb, frame.depth, frame.camera_pose
        if draw.conditions.depth_noise == "d455":
            reflectance = luminance(rgb) / np.float32(draw.light_gain)
            depth = d455_depth(depth, frame.intrinsics, reflectance, draw.sensor_rng("depth_noise", view))
        if draw.rgb is not None:
            rgb = sensor_rgb(
                rgb, draw.rgb.exposure, draw.rgb.white_balance, draw.rgb.shot, draw.rgb.read_sigma,
                draw.sensor_rng("rgb_noise", view),
            )  # fmt: skip
        if draw.conditions.camera_jitter == "uncalibrated":
            pose = pose @ np.linalg.inv(np.array(draw.camera_offset))
        return replace(frame, rgb=rgb, depth=depth, camera_pose=pose)

    # -- sensing ------------------------------------------------------------------------------

    def scene_index_of_geoms(self) -> np.ndarray:
        """Per geom, the index of its object in the current scene (-1 elsewhere)."""
        catalog_to_scene = np.full(len(self.assets), -1, dtype=np.int32)
        catalog_to_scene[self.active] = np.arange(len(self.active), dtype=np.int32)
        body_to_scene = np.full(self.model.nbody, -1, dtype=np.int32)
        body_to_scene[self._body_ids] = catalog_to_scene
        return body_to_scene[self.model.geom_bodyid]

    def render_wrist(self, rgb: bool = True, depth: bool = True, segmentation: bool = True) -> CameraFrame:
        self.renderer.set_geom_objects(self.scene_index_of_geoms())
        return self.renderer.render(self.data, WRIST_CAMERA, rgb=rgb, depth=depth, segmentation=segmentation)

    def _render_only(self, renderer: CameraRenderer, indices: Sequence[int]) -> np.ndarray:
        """Wrist-camera segmentation with every active object but ``indices`` parked.

        Leaves ``data`` in its pose-only state; callers restore it with ``mj_forward`` once done.
        """
        saved_qpos = self.data.qpos.copy()
        keep = set(indices)
        for j, address in enumerate(self._qpos_adr[self.active]):
            if j not in keep:
                self.data.qpos[address + 2] = PARK_Z
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        try:
            return renderer.render(self.data, WRIST_CAMERA, rgb=False, depth=False).segmentation
        finally:
            self.data.qpos[:] = saved_qpos

    def visible_fractions(self) -> np.ndarray:
        """Per active object: visible pixels / pixels it covers when rendered alone (low resolution).

        Objects whose image boxes (``_image_boxes``) do not overlap share one "alone" render: none can
        cover a pixel of another, so each one's pixels are those of its render alone, and a level-3
        scene needs a few renders instead of one per object.
        """
        if self._visibility_renderer is None:
            self._visibility_renderer = CameraRenderer(self.model, *VISIBILITY_IMAGE)
        renderer = self._visibility_renderer
        renderer.set_geom_objects(self.scene_index_of_geoms())
        together = renderer.render(self.data, WRIST_CAMERA, rgb=False, depth=False).segmentation
        # The alone renders place the objects and the camera by qpos (mj_kinematics, mj_camlight); the boxes must too.
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        fractions = np.zeros(len(self.active))
        for group in _disjoint_groups(self._image_boxes(renderer)):
            alone = self._render_only(renderer, group)
            for k in group:
                total = int((alone == k).sum())
                fractions[k] = (together == k).sum() / total if total else 0.0
        mujoco.mj_forward(self.model, self.data)
        return fractions

    def _image_boxes(self, renderer: CameraRenderer) -> np.ndarray:
        """Per active object, a pixel box (u0, v0, u1, v1) of ``renderer``'s wrist image holding every pixel
        the object covers at the current kinematics: its geoms' bounding boxes projected (a perspective
        image of a box lies in its corners' image), widened by IMAGE_BOX_MARGIN_PX; unbounded for an
        object reaching behind the near plane."""
        model, data = self.model, self.data
        pose = camera_pose(data, model.camera(WRIST_CAMERA).id)
        intrinsics = renderer.intrinsics(WRIST_CAMERA)
        near = model.vis.map.znear * model.stat.extent
        boxes = np.empty((len(self.active), 4))
        for k, catalog_index in enumerate(self.active):
            geoms = self._geoms[catalog_index]  # every geom, collision hulls too: a larger box is only safer
            aabb = model.geom_aabb[geoms]  # (n, 6): centre and half sizes in the geom's frame
            local = aabb[:, None, :3] + _BOX_CORNERS[None] * aabb[:, None, 3:]
            world = data.geom_xpos[geoms, None] + np.einsum(
                "nij,nkj->nki", data.geom_xmat[geoms].reshape(-1, 3, 3), local
            )
            camera = (world.reshape(-1, 3) - pose[:3, 3]) @ pose[:3, :3]
            if (camera[:, 2] <= near).any():
                boxes[k] = (-np.inf, -np.inf, np.inf, np.inf)
                continue
            pixels = (camera @ intrinsics.T)[:, :2] / camera[:, 2:]
            boxes[k] = (*(pixels.min(axis=0) - IMAGE_BOX_MARGIN_PX), *(pixels.max(axis=0) + IMAGE_BOX_MARGIN_PX))
        return boxes

    def in_frame_fraction(self, index: int) -> float:
        """How much of active object ``index`` the ``observe`` image holds: its pixels in the frame /
        its pixels in an unbounded image (a tall bottle near the workspace edge leans out of the
        picture in perspective).

        One render of the object alone through the wrist camera widened to twice the frame in each
        direction at the same focal length (low resolution), whose central part is exactly the frame.
        """
        if not 0 <= index < len(self.active):
            raise ValueError(f"index must be in [0, {len(self.active)}), got {index}")
        if self._framing_renderer is None:
            self._framing_renderer = CameraRenderer(self.model, 2 * VISIBILITY_IMAGE[0], 2 * VISIBILITY_IMAGE[1])
        renderer = self._framing_renderer
        renderer.set_geom_objects(self.scene_index_of_geoms())
        camera = self.model.camera(WRIST_CAMERA).id
        fovy = float(self.model.cam_fovy[camera])
        self.model.cam_fovy[camera] = 2 * np.rad2deg(np.arctan(2 * np.tan(np.deg2rad(fovy) / 2)))
        try:
            alone = self._render_only(renderer, [index]) == index
        finally:
            self.model.cam_fovy[camera] = fovy
            mujoco.mj_forward(self.model, self.data)
        width, height = VISIBILITY_IMAGE
        total = int(alone.sum())
        framed = int(alone[height // 2 : height // 2 + height, width // 2 : width // 2 + width].sum())
        return framed / total if total else 0.0

    def arm_qpos(self) -> np.ndarray:
        return self.data.qpos[self._arm_qpos_adr].copy()

    def close(self) -> None:
        self.renderer.close()
        for renderer in (self._visibility_renderer, self._framing_renderer):
            if renderer is not None:
                renderer.close()
        self._visibility_renderer = self._framing_renderer = None
