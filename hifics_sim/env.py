"""``HiFiCS-Grasp-v0``: referring grasp synthesis on a simulated Franka Panda, scored as in HiFi-CS."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from assets.packs import scene_objects
from grasping.executor import GraspExecutor
from grounding.metrics import mask_iou
from hifics_sim.conditions import ConditionDraw, Conditions, draw_conditions
from hifics_sim.rendering import CameraFrame, CameraRenderer
from hifics_sim.requests import episode_ladders, target_masks
from hifics_sim.reset_options import RESET_OPTIONS, ResetOptions, check_choice
from hifics_sim.robot import ARM_JOINTS, OVERVIEW_CAMERA, CameraConfig, SceneConfig
from hifics_sim.scene_cache import SavedEpisodeScene, SceneCache
from hifics_sim.scoring import (
    GROUNDING,
    SA_STEP,
    EpisodeState,
    Timings,
    episode_info_fields,
    score_absent_round,
    score_grasp,
    score_grounding_round,
    segmentation_accuracy,
)
from hifics_sim.spaces import action_space, observation_space, validate_action
from hifics_sim.views import VIEW_NAMES, oblique_arm_configurations
from hifics_sim.world import TabletopWorld
from scenes import Query, Scene, sample_scene
from scenes.attributes import POSITION_FRAMES

# The grasp action that says "no grasp": the env scores it as a failure with reason ``no_grasp``.
NO_GRASP = np.array([0.5, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
__all__ = ["NO_GRASP", "RESET_OPTIONS", "SA_STEP", "HiFiCSGraspEnv", "Timings", "segmentation_accuracy"]


class HiFiCSGraspEnv(gym.Env):
    """Ground a referring query to a mask on the wrist RGB-D image, then grasp the object.

    **Task description.** A level-L scene holds L objects of each of the paper's five categories; one
    is the target. Each grounding step shows a referring query (the minimal one first) and takes a mask
    per view (``views`` 1 or 5); a wrong mask brings the next, richer query. Then one grasp step takes a
    6-DoF grasp, which the simulated Panda executes (mink IK, physics): approach, close, lift, hold.

    **Randomizations.** Per seed: the objects of the object split, their placement and settling, the
    target, the query ladder's words, and each robustness condition's draw.

    **Success conditions.** SA: 100 - 25 per query beyond the minimal one whose mask reaches IoU >=
    ``iou_threshold``, 0 if none does (mean over views). GA: 100 if the target is lifted >= 5 cm and
    held by both fingers. An absent target (``reset(options={"target": "absent"})``) is answered by an
    empty mask and scored apart. Hooks: ``_load_scene``, ``_initialize_episode``, ``_evaluate_masks``,
    ``_evaluate_grasp``. Observation, action, info, options and scene reuse:
    docs/guide/environment.md.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        level: int = 1,
        views: int = 1,
        image_size: tuple[int, int] = (640, 480),
        iou_threshold: float = 0.5,
        render_mode: str | None = None,
        objects: str = "seen",
        conditions: Mapping[str, str] | Conditions | None = None,
        shadows: bool = False,
        object_packs: Sequence[str | Path] | None = None,
        reuse_scenes: bool = True,
        phrasing: str = "seen",
        position_frame: str = "robot",
    ) -> None:
        self._defaults = ResetOptions(level, objects, Conditions.from_mapping(conditions), phrasing)
        self._defaults.check()
        check_choice("position_frame", position_frame, POSITION_FRAMES)
        if views not in (1, 5):
            raise ValueError(f"views must be 1 or 5, got {views!r}")
        if (
            not isinstance(image_size, (tuple, list))
            or len(image_size) != 2
            or not all(isinstance(v, (int, np.integer)) and 32 <= v <= 2048 for v in image_size)
        ):
            raise ValueError(f"image_size must be (width, height) ints in [32, 2048], got {image_size!r}")
        if not 0.0 < float(iou_threshold) <= 1.0:
            raise ValueError(f"iou_threshold must be in (0, 1], got {iou_threshold!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.conditions = self._defaults.conditions
        self.level = int(level)
        self.objects = objects
        self.phrasing = phrasing
        self.position_frame = position_frame
        self.views = int(views)
        self.width, self.height = int(image_size[0]), int(image_size[1])
        self.iou_threshold = float(iou_threshold)
        self.render_mode = render_mode
        self.observation_space = observation_space(self.width, self.height, self.views, self._view_queries)
        self.action_space = action_space(self.width, self.height, self.views)

        # Asset packs (None: $HIFICS_OBJECT_PACKS) join the catalog; their objects are parked like the rest.
        assets, self.object_packs = scene_objects(object_packs)
        self.world = TabletopWorld(
            SceneConfig(camera=CameraConfig(width=self.width, height=self.height)), object_assets=assets
        )
        # Shadows cost ~10x per frame on a software renderer: off unless asked for.
        self.world.renderer.shadows = bool(shadows)
        self.executor = GraspExecutor(self.world.model, self.world.data, kinematic_model=self.world.robot_model)
        self._view_arm_q: dict[str, np.ndarray] | None = None
        self._overview: CameraRenderer | None = None
        self.scene: Scene | None = None
        # Per view, whatever ``views``: the frames, the target masks (view, H, W), and the episode's
        # ladders and the masks its queries refer to (for an absent target, its one query and empty masks).
        self._frames: list[CameraFrame] = []
        self._target_masks: np.ndarray | None = None
        self._ladders: list[list[Query]] = []  # the same ladder for every view but in the camera frame
        self._episode_masks: np.ndarray | None = None
        self._state: EpisodeState | None = None
        self.reuse_scenes = bool(reuse_scenes)
        self._scene_cache = SceneCache()  # the last reset's scene, while reuse_scenes

    # -- episode ------------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Build the scene of ``seed`` and show the first query.

        Args:
            seed: the episode's seed: the same seed gives the same scene, queries and images.
            options: per-episode overrides: ``level``, ``target_category``, ``objects`` (the target's
                object split), ``conditions`` (``{name: value}``), ``phrasing`` (``"seen"`` or
                ``"novel"``) and ``target`` (``"present"``, or ``"absent"``: a query for an object
                that is not in the scene, whose correct answer is an empty mask).

        Returns:
            ``(observation, info)``: see docs/guide/environment.md.

        Raises:
            TypeError: ``options`` is not a dict.
            ValueError: an unknown option or value (the message names it).
            RuntimeError: the env was closed.
        """
        self._check_open("reset")
        chosen = self._defaults.updated(options)
        super().reset(seed=seed)
        scene_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        start = time.perf_counter()
        draw = self._load_scene(scene_seed, chosen)
        self._initialize_episode(chosen, draw, Timings(reset_s=time.perf_counter() - start))
        return self._observation(), self._info()

    def _load_scene(self, seed: int, options: ResetOptions) -> ConditionDraw:
        """Make the world hold the scene of ``seed`` and ``options`` (restored from the cache when it is
        the kept one), with its views rendered; returns the condition draw applied to it."""
        # Besides the options, what could have changed since a scene was kept (the renderer is public).
        key = (*options.scene_key(seed), self.views, self.world.renderer.shadows)
        saved = self._scene_cache.get(key) if self.reuse_scenes else None
        if saved is not None:
            self.world.restore_scene(saved.world)
            self.scene, self._frames, self._target_masks = saved.scene, list(saved.frames), saved.target_masks
            return saved.world.condition_draw
        self._scene_cache.clear()  # the build below changes the world: a failed one must not leave it restorable
        conditions = options.conditions
        self.world.apply_conditions(None)  # scenes are sampled through the nominal camera
        self.scene = sample_scene(
            options.level,
            seed,
            target_category=options.target_category,
            objects=options.objects,
            world=self.world,
            clutter=conditions.clutter,
        )
        draw = draw_conditions(conditions, seed)
        self.world.apply_conditions(draw)
        self._frames = self._render_views()
        self._target_masks = np.stack([frame.segmentation == self.scene.target for frame in self._frames])
        if self.reuse_scenes:
            scene = SavedEpisodeScene(key, self.scene, tuple(self._frames), self._target_masks, self.world.save_scene())
            self._scene_cache.keep(scene)
        return draw

    def _initialize_episode(self, options: ResetOptions, draw: ConditionDraw, timings: Timings) -> None:
        """The episode's words and state on the loaded scene: the scene is the same whatever the
        phrasing and target, only the requests change."""
        self._ladders = episode_ladders(
            self.scene, self._frames, self.world.assets, options.phrasing, options.target, self.position_frame
        )
        self._episode_masks = target_masks(self._target_masks, options.target)
        self._state = EpisodeState(
            views=self.views,
            conditions=options.conditions.as_dict(),
            condition_draw=draw,
            phrasing=options.phrasing,
            target_present=options.target == "present",
            timings=timings,
        )

    def step(self, action: dict[str, Any]) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Score a mask (grounding phase) or execute a grasp (grasp phase).

        Args:
            action: ``{"mask": (H, W) binary (per view with five views), "grasp": (8,) float}``.

        Returns:
            ``(observation, reward, terminated, truncated, info)``, as Gymnasium's.

        Raises:
            ValueError: the mask or the grasp has the wrong shape, dtype or values.
            RuntimeError: ``reset`` was not called, the episode is over, or the env was closed.
        """
        self._check_open("step")
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._state.terminated:
            raise RuntimeError("the episode has terminated (grasp executed); call reset() to start a new one")
        mask, grasp = validate_action(action, self.action_space)
        start = time.perf_counter()
        if self._state.phase == GROUNDING:
            reward = self._evaluate_masks(mask.reshape(self.views, self.height, self.width))
            self._state.timings.ground_s += time.perf_counter() - start
        else:
            reward = self._evaluate_grasp(grasp)
            self._state.timings.grasp_s = time.perf_counter() - start
        return self._observation(), reward, self._state.terminated, False, self._info()

    def _evaluate_masks(self, masks: np.ndarray) -> float:
        """Score one grounding round's masks (view, H, W); returns the reward."""
        ious = [mask_iou(masks[v], self._episode_masks[v]) for v in range(self.views)]
        if not self._state.target_present:
            return score_absent_round(self._state, ious, masks)
        return score_grounding_round(self._state, ious, [len(ladder) for ladder in self._ladders], self.iou_threshold)

    def _evaluate_grasp(self, grasp: np.ndarray) -> float:
        """Execute the grasp (an all-zero quaternion, ``NO_GRASP``, is the agent's "found nothing to
        grasp") and score it; returns the reward."""
        grasp_sent = bool(np.any(grasp[3:7]))
        if not grasp_sent:
            success, reason, detail = False, "no_grasp", "no grasp proposed (all-zero quaternion)"
        else:
            bodies = self.world.object_body_ids()
            target_body = bodies[self.scene.target]
            others = [b for i, b in enumerate(bodies) if i != self.scene.target]
            outcome = self.executor.execute(grasp[:3], grasp[3:7], float(grasp[7]), target_body, others)
            success, reason, detail = outcome.success, outcome.reason, outcome.detail
        return score_grasp(self._state, success, reason, detail, grasp_sent)

    # -- observation --------------------------------------------------------------------------

    def _render_views(self) -> list[CameraFrame]:
        """The frames of the episode's views: the top view from where the arm is, the oblique ones with
        the arm teleported to each view's pose (rendering needs only kinematics) and then put back."""
        world = self.world
        frames = [world.render_observation(0)]
        saved = world.data.qpos.copy()
        arm_adr = [world.model.jnt_qposadr[world.model.joint(name).id] for name in ARM_JOINTS]
        for view, name in enumerate(VIEW_NAMES[1 : self.views], start=1):
            world.data.qpos[arm_adr] = self._oblique_arm_q()[name]
            mujoco.mj_kinematics(world.model, world.data)
            mujoco.mj_camlight(world.model, world.data)
            frames.append(world.render_observation(view))
        if len(frames) > 1:
            world.data.qpos[:] = saved
            mujoco.mj_forward(world.model, world.data)
        return frames

    def _oblique_arm_q(self) -> dict[str, np.ndarray]:
        if self._view_arm_q is None:
            # IK on the robot-only model: the full one carries every parked object's free joint
            # (615 DoFs with the 101-object catalog: 94 s instead of well under a second).
            robot = self.world.robot_model
            self._view_arm_q = oblique_arm_configurations(robot, robot.key("observe").qpos.copy())
        return self._view_arm_q

    def _per_view(self, stacked: np.ndarray | list) -> Any:
        """The single-view layer: inside, every per-view value has a leading view axis; with one view
        the observation and info show that view's value alone."""
        return stacked[0] if self.views == 1 else stacked

    def _observation(self) -> dict[str, Any]:
        state = self._state
        query_round = state.query_round
        # A view whose ladder has run out keeps its last query.
        queries = [ladder[min(query_round, len(ladder) - 1)].text for ladder in self._ladders]

        def views_of(name: str) -> np.ndarray:
            # Fresh arrays every call: users keep observations, and must not see them change.
            return self._per_view(np.stack([getattr(frame, name) for frame in self._frames]))

        observation = {
            "rgb": views_of("rgb"),
            "depth": views_of("depth"),
            "query": queries[0],
            "intrinsics": views_of("intrinsics"),
            "camera_pose": views_of("camera_pose"),
            "phase": int(state.phase),
            "round": int(query_round),
        }
        if self._view_queries:
            observation["view_queries"] = tuple(queries)
        return observation

    @property
    def _view_queries(self) -> bool:
        """Whether views are asked different queries (five views, camera-frame position words)."""
        return self.views > 1 and self.position_frame == "camera"

    def _info(self) -> dict[str, Any]:
        scene, state = self.scene, self._state
        target = scene.objects[scene.target]
        ladder = self._ladders[0]
        asked = ladder[: len(state.iou)] if state.iou else ladder[:1]
        return {
            **episode_info_fields(state),
            "iou": [self._per_view(list(ious)) for ious in state.iou],
            "queries": [_query_dict(q) for q in asked],
            "ladder": [_query_dict(q) for q in ladder],
            "minimal_count": ladder[0].count if ladder else None,
            "correct_round": self._per_view(list(state.correct_round)),
            "level": scene.level,
            "seed": scene.seed,
            "target_category": target.asset.category,
            "target_name": target.asset.name,
            "target_variant": target.asset.variant,
            "target_split": target.asset.split,
            "timings": Timings(**state.timings.as_dict()),
            "target_mask": self._per_view(self._episode_masks).copy(),
            "position_frame": self.position_frame,
            **(
                {"view_ladders": [[_query_dict(q) for q in ladder] for ladder in self._ladders]}
                if self._view_queries
                else {}
            ),
        }

    # -- rendering / cleanup ------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        self._check_open("render")
        if self.render_mode != "rgb_array":
            return None
        if self._overview is None:
            self._overview = CameraRenderer(self.world.model, 640, 480)
        self._overview.set_geom_objects(self.world.scene_index_of_geoms())
        return self._overview.render(self.world.data, OVERVIEW_CAMERA, depth=False, segmentation=False).rgb

    def _check_open(self, method: str) -> None:
        # close() drops the world; without this check the next call dies on an AttributeError of None.
        if self.world is None:
            raise RuntimeError(f"{method}() on a closed HiFiCSGraspEnv: close() freed its world; make a new env")

    def close(self) -> None:
        if self._overview is not None:
            self._overview.close()
            self._overview = None
        if getattr(self, "world", None) is not None:
            self.world.close()
            self.world = None


def _query_dict(query: Query) -> dict[str, Any]:
    return {"text": query.text, "count": query.count, "attributes": dict(query.attributes)}
