"""``HiFiCS-Grasp-v0``: referring grasp synthesis on a simulated Franka Panda, scored as in HiFi-CS."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from assets import CATEGORIES, SPLITS
from assets.packs import scene_objects
from grasping.executor import GraspExecutor
from grounding.metrics import mask_iou
from hifics_sim.conditions import ConditionDraw, Conditions, draw_conditions
from hifics_sim.rendering import CameraFrame, CameraRenderer
from hifics_sim.requests import TARGETS, episode_ladders, target_masks
from hifics_sim.robot import ARM_JOINTS, OVERVIEW_CAMERA, CameraConfig, SceneConfig
from hifics_sim.spaces import action_space, observation_space, validate_action
from hifics_sim.views import VIEW_NAMES, oblique_arm_configurations
from hifics_sim.world import SavedScene, TabletopWorld
from scenes import LEVELS, Query, Scene, sample_scene
from scenes.attributes import POSITION_FRAMES
from scenes.language import PHRASINGS

SA_STEP = 25.0  # points lost per attribute beyond the minimal query
# The grasp action that says "no grasp": the env scores it as a failure with reason ``no_grasp``.
NO_GRASP = np.array([0.5, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
# The keys reset(options=...) reads.
RESET_OPTIONS = ("level", "target_category", "objects", "conditions", "phrasing", "target")


@dataclass(eq=False)
class Timings:
    """Wall-clock seconds spent in ``reset``, the grounding steps and the grasp step.

    Wall-clock time differs from run to run while the episode does not, so any two ``Timings``
    compare equal: determinism checks (``check_env``, tests) compare episodes, not clocks.
    """

    reset_s: float = 0.0
    ground_s: float = 0.0
    grasp_s: float = 0.0

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Timings)

    __hash__ = None  # type: ignore[assignment]

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def segmentation_accuracy(correct_round: int | None) -> float:
    """The paper's SA: 100 for the minimal query, -25 per extra attribute, 0 if never grounded."""
    return 0.0 if correct_round is None else 100.0 - SA_STEP * correct_round


@dataclass(frozen=True)
class _SavedEpisodeScene:
    """What ``reset`` computed for ``key``, kept for the next reset with the same key (``reuse_scenes``)."""

    key: tuple
    scene: Scene
    frames: tuple[CameraFrame, ...]
    target_masks: np.ndarray
    world: SavedScene


class HiFiCSGraspEnv(gym.Env):
    """Ground a referring query to a mask on the wrist RGB-D image, then grasp the object.

    **Task description.** A level-L tabletop scene holds L instances of each of the paper's five
    categories (fruit, soda can, food container, spray bottle, hardware). The wrist camera looks
    down from the ``observe`` pose. Each grounding step shows a referring query for the target,
    starting with the minimal referring query (MRQ); the agent answers with a mask. A correct mask
    ends grounding; a wrong one brings the next, richer query (one more attribute). Then the agent
    sends a 6-DoF grasp, which the simulated Panda executes (mink IK, physics): pre-grasp,
    approach, close, lift 15 cm, hold 1 s.

    **Randomizations.** Per seed: which catalog variants appear (same-name distractors in at least
    half of the level-2/3 scenes), the target, object positions and yaws (collision-free, settled
    by physics), the query templates and noun synonyms. The object split ``objects`` decides where
    the target comes from: ``"seen"`` scenes hold seen objects only, as training data does;
    ``"novel-instance"`` and ``"novel-class"`` scenes have a target of that split among distractors
    of every split (``reset(options={"objects": ...})`` overrides it for one episode). The
    robustness ``conditions`` (``hifics_sim.conditions``: lighting, table background, depth and
    colour sensor noise, camera mount error, clutter; all at version 1's rendering by default)
    draw their parameters per seed; ``reset(options={"conditions": {name: value}})`` changes the
    named ones for one episode. Apart from ``clutter``, conditions leave the scene (objects,
    layout, target, queries) of a seed as it is and change only what the camera reports.
    ``object_packs`` (asset-pack folders, ``assets.packs``; None: ``$HIFICS_OBJECT_PACKS``) add
    their objects to those scenes are drawn from, each in its own split.

    **Scene reuse.** Building a scene (sampling, settling, rendering) is most of a reset. With
    ``reuse_scenes`` (the default) the env keeps the last reset's scene (simulation state, images,
    masks, condition draw), and a reset with the same seed and options restores it instead:
    observations, info and the episode's physics are bit for bit those of a fresh build, so
    grounders and grasp planners run one after the other on one scene pay for it once.
    ``info["timings"].reset_s`` is then the restore's time. One scene is kept, never more.

    **Success conditions.** Grounding: IoU(mask, target mask) >= ``iou_threshold``. SA = 100 - 25 x
    (attributes added beyond the MRQ), 0 if the ladder runs out; with 5 views SA is the mean over
    views. Grasping: GA = 100 if after the hold the target is >= 5 cm above its rest height and
    held by both fingers, else 0 with a failure reason (``unreachable``, ``collision``,
    ``missed``, ``slipped``, ``no_grasp``).

    **Observation** (dict): ``rgb`` (H,W,3) uint8; ``depth`` (H,W) float32 metres, planar z, 0 =
    no return; ``query`` text; ``intrinsics`` (3,3); ``camera_pose`` (4,4) world-from-camera,
    OpenCV axes (x right, y down, z forward); ``phase`` 0 grounding / 1 grasp; ``round`` index of
    the query in the ladder. With ``views=5`` the image, intrinsics and pose entries gain a leading
    view axis (top, front, back, left, right). In the grasp phase ``query`` is the query that
    grounded the top view (or the last one tried).

    **Action** (dict): ``mask`` (H,W) binary (per view with ``views=5``), read in the grounding
    phase: uint8 or any integer or float dtype holding only 0 and 1, or bool; NaN, inf, other values
    and other dtypes raise ValueError, and so does a probability map (values strictly between 0 and
    1), which the grounder must threshold itself. ``grasp`` (8,) float: TCP xyz (world), hand
    quaternion wxyz (hand z = approach, y = finger closing axis), opening width in [0, 0.08] m,
    read in the grasp phase. An all-zero quaternion (``NO_GRASP``) means "no grasp found": a
    failed attempt, ``no_grasp`` (the env cannot tell why: ``RGSAgent.last_plan.failure`` says
    whether the planner had too few target points, ``no_points``, or found no feasible grasp).

    **Language.** ``phrasing`` (``"seen"``, ``"novel"``; ``reset(options={"phrasing": ...})`` for one
    episode) picks the words of the requests, ``position_frame`` (``"robot"``, ``"camera"``) whose
    left and front their position words name, and ``reset(options={"target": "absent"})`` asks for
    an object that is not in the scene (``hifics_sim.requests``). In the camera frame each view has
    its own ladder: with ``views=5`` the observation gains ``view_queries`` (each view's query this
    round; a view whose ladder has run out keeps its last one, and its masks no longer count) and
    ``info["view_ladders"]`` (each view's ladder, as ``info["ladder"]``); ``query`` and
    ``info["ladder"]`` are the top view's. For an absent target ``info["target_present"]`` is False
    and ``info["target_mask"]`` empty; the correct answer is an empty mask (every view), which ends
    the episode with no grasp and ``info["no_target_correct"]`` True. Any other mask makes it False
    and the grasp step runs as usual; ``info["false_grasp"]`` says whether a grasp was sent. SA and
    GA stay None: absent targets are scored apart (no-target accuracy, false-grasp rate).

    **Reward.** SA/100 on the step that ends grounding, GA/100 on the final step (return in [0, 2]);
    an absent target: 1 for the empty mask, else 0.

    ``info`` carries ``sa``, ``ga``, ``iou`` (per round; per round and view with 5 views),
    ``queries`` (the queries asked so far: text, count, attributes), ``ladder`` (every query of the
    ladder, in the same form), ``minimal_count`` (the minimal query's attribute count),
    ``correct_round`` (the round whose mask was correct, None before or without one; per view with 5
    views), ``level``, ``seed``, ``target_category``, ``target_name``, ``target_variant``,
    ``target_split``, ``failure``, ``grasp_detail`` (the executor's account of the grasp),
    ``timings``, ``conditions`` (name -> value), ``condition_draw`` (the parameters drawn for this
    seed; with ``camera_jitter="uncalibrated"`` the true camera pose is
    ``camera_pose @ condition_draw["camera_offset"]``), ``phrasing``, ``position_frame``,
    ``target_present``, ``no_target_correct`` and ``false_grasp`` (None for a present target or
    before the answer), and ``target_mask``: the target's ground-truth mask (empty for an absent
    target) — PRIVILEGED information for the oracle grounder and for scoring scripts; an agent that
    claims to ground from the image must not read it.

    ``close()`` frees the renderers and the world: ``reset``, ``step`` and ``render`` then raise
    RuntimeError (make a new env); ``close()`` itself may be called again.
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
        if phrasing not in PHRASINGS:
            raise ValueError(f"phrasing must be one of {PHRASINGS}, got {phrasing!r}")
        if position_frame not in POSITION_FRAMES:
            raise ValueError(f"position_frame must be one of {POSITION_FRAMES}, got {position_frame!r}")
        if level not in LEVELS:
            raise ValueError(f"level must be one of {LEVELS}, got {level!r}")
        if objects not in SPLITS:
            raise ValueError(f"objects must be one of {SPLITS}, got {objects!r}")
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
        self.conditions = Conditions.from_mapping(conditions)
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
        self._frames: list[CameraFrame] = []
        self._target_masks: np.ndarray | None = None
        # The episode's queries and the masks they refer to: the scene's ladder and target masks, or
        # for an absent target its one query and empty masks.
        self._ladders: list[list[Query]] = []  # per view (the same ladder for every view but in the camera frame)
        self._episode_masks: np.ndarray | None = None
        self._episode: dict[str, Any] = {}
        self._terminated = True
        self.reuse_scenes = bool(reuse_scenes)
        self._saved: _SavedEpisodeScene | None = None  # the last reset's scene, while reuse_scenes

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
            ``(observation, info)``: see the class docstring.

        Raises:
            TypeError: ``options`` is not a dict.
            ValueError: an unknown option or value (the message names it).
            RuntimeError: the env was closed.
        """
        self._check_open("reset")
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(
                f"reset options must be a dict (or None), got {type(options).__name__}; "
                f"accepted keys: {', '.join(map(repr, RESET_OPTIONS))}"
            )
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: {', '.join(map(repr, RESET_OPTIONS))}")
        level = options.get("level", self.level)
        if level not in LEVELS:
            raise ValueError(f"options['level'] must be one of {LEVELS}, got {level!r}")
        category = options.get("target_category")
        if category is not None and category not in CATEGORIES:
            raise ValueError(f"options['target_category'] must be one of {CATEGORIES}, got {category!r}")
        objects = options.get("objects", self.objects)
        if objects not in SPLITS:
            raise ValueError(f"options['objects'] must be one of {SPLITS}, got {objects!r}")
        conditions = self.conditions.updated(options.get("conditions"))
        phrasing = options.get("phrasing", self.phrasing)
        if phrasing not in PHRASINGS:
            raise ValueError(f"options['phrasing'] must be one of {PHRASINGS}, got {phrasing!r}")
        target = options.get("target", "present")
        if target not in TARGETS:
            raise ValueError(f"options['target'] must be one of {TARGETS}, got {target!r}")
        scene_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))

        start = time.perf_counter()
        key = self._scene_key(scene_seed, level, category, objects, conditions)
        saved = self._saved if self.reuse_scenes else None
        if saved is not None and saved.key == key:
            self.world.restore_scene(saved.world)
            self.scene, self._frames, self._target_masks = saved.scene, list(saved.frames), saved.target_masks
            draw = saved.world.condition_draw
        else:
            self._saved = None  # the build below changes the world: a failed one must not leave it restorable
            draw = self._build_scene(level, scene_seed, category, objects, conditions)
            if self.reuse_scenes:
                self._saved = self._save_scene(key)
        # The scene is the same whatever the phrasing and target: only the words change.
        self._ladders = episode_ladders(
            self.scene, self._frames, self.world.assets, phrasing, target, self.position_frame
        )
        self._episode_masks = target_masks(self._target_masks, target)
        self._episode = {
            "round": 0,
            "phase": 0,
            "correct_round": [None] * self.views,
            "iou": [],
            "sa": None,
            "ga": None,
            "failure": None,
            "grasp_query_round": None,
            "timings": Timings(reset_s=time.perf_counter() - start),
            "conditions": conditions.as_dict(),
            "condition_draw": draw,
            "phrasing": phrasing,
            "target_present": target == "present",
            "no_target_correct": None,
            "false_grasp": None,
        }
        self._terminated = False
        return self._observation(), self._info()

    def _scene_key(self, seed: int, level: int, category: str | None, objects: str, conditions: Conditions) -> tuple:
        """What decides a reset's scene and images: the episode's seed and options, and the settings
        that could have changed since the scene was saved (the world's renderer is public)."""
        return (seed, level, category, objects, conditions, self.views, self.world.renderer.shadows)

    def _build_scene(
        self, level: int, seed: int, category: str | None, objects: str, conditions: Conditions
    ) -> ConditionDraw:
        """Sample, settle and render the scene; returns the condition draw applied to it."""
        self.world.apply_conditions(None)  # scenes are sampled through the nominal camera
        self.scene = sample_scene(
            level, seed, target_category=category, objects=objects, world=self.world, clutter=conditions.clutter
        )
        draw = draw_conditions(conditions, seed)
        self.world.apply_conditions(draw)
        self._frames = self._render_views()
        self._target_masks = np.stack([frame.segmentation == self.scene.target for frame in self._frames])
        return draw

    def _save_scene(self, key: tuple) -> _SavedEpisodeScene:
        # Read-only: the episode hands out copies only; a write into these would change the next replay.
        for array in (self._target_masks, *(a for f in self._frames for a in vars(f).values() if a is not None)):
            array.setflags(write=False)
        return _SavedEpisodeScene(key, self.scene, tuple(self._frames), self._target_masks, self.world.save_scene())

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
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        if self._terminated:
            raise RuntimeError("the episode has terminated (grasp executed); call reset() to start a new one")
        mask, grasp = validate_action(action, self.action_space)
        episode = self._episode
        if episode["phase"] == 0:
            return self._ground_step(mask)
        return self._grasp_step(grasp)

    def _ground_step(self, mask: np.ndarray):
        episode = self._episode
        start = time.perf_counter()
        masks = mask if self.views > 1 else mask[None]
        round_index = episode["round"]
        ious = [mask_iou(masks[v], self._episode_masks[v]) for v in range(self.views)]
        episode["iou"].append(ious if self.views > 1 else ious[0])
        if not episode["target_present"]:
            return self._absent_ground_step(masks, start)
        for view, iou in enumerate(ious):
            # A view whose ladder has run out (camera frame: ladders differ by view) scores no more.
            asked = round_index < len(self._ladders[view])
            if episode["correct_round"][view] is None and iou >= self.iou_threshold and asked:
                episode["correct_round"][view] = round_index
        all_correct = all(r is not None for r in episode["correct_round"])
        reward = 0.0
        if all_correct or round_index + 1 >= max(len(ladder) for ladder in self._ladders):
            episode["sa"] = float(np.mean([segmentation_accuracy(r) for r in episode["correct_round"]]))
            top_round = episode["correct_round"][0]
            episode["grasp_query_round"] = top_round if top_round is not None else round_index
            episode["phase"] = 1
            reward = episode["sa"] / 100.0
        else:
            episode["round"] = round_index + 1
        episode["timings"].ground_s += time.perf_counter() - start
        return self._observation(), reward, False, False, self._info()

    def _absent_ground_step(self, masks: np.ndarray, start: float):
        """An absent target's one round: an empty mask (every view) is the correct answer and ends the
        episode without a grasp; any other mask goes on to the grasp step, as a present target's would."""
        episode = self._episode
        correct = not any(np.any(m) for m in masks)
        episode["no_target_correct"] = correct
        episode["grasp_query_round"] = 0
        episode["timings"].ground_s += time.perf_counter() - start
        if correct:
            episode["false_grasp"] = False
            self._terminated = True
            return self._observation(), 1.0, True, False, self._info()
        episode["phase"] = 1
        return self._observation(), 0.0, False, False, self._info()

    def _grasp_step(self, grasp: np.ndarray):
        episode = self._episode
        start = time.perf_counter()
        world = self.world
        bodies = world.object_body_ids()
        target_body = bodies[self.scene.target]
        others = [b for i, b in enumerate(bodies) if i != self.scene.target]
        if not np.any(grasp[3:7]):
            # The agent's convention for "my planner found nothing to grasp" (see NO_GRASP).
            success, reason, detail = False, "no_grasp", "no grasp proposed (all-zero quaternion)"
        else:
            outcome = self.executor.execute(grasp[:3], grasp[3:7], float(grasp[7]), target_body, others)
            success, reason, detail = outcome.success, outcome.reason, outcome.detail
        episode["failure"] = reason
        episode["grasp_detail"] = detail
        episode["timings"].grasp_s = time.perf_counter() - start
        self._terminated = True
        if not episode["target_present"]:
            # Scored apart from GA: whatever it lifts, a grasp sent for an absent object is a false one.
            episode["false_grasp"] = bool(np.any(grasp[3:7]))
            return self._observation(), 0.0, True, False, self._info()
        episode["ga"] = 100.0 if success else 0.0
        return self._observation(), episode["ga"] / 100.0, True, False, self._info()

    # -- observation --------------------------------------------------------------------------

    def _render_views(self) -> list[CameraFrame]:
        world = self.world
        frames = [world.render_observation(0)]
        if self.views == 1:
            return frames
        if self._view_arm_q is None:
            # IK on the robot-only model: the full one carries every parked object's free joint
            # (615 DoFs with the 101-object catalog: 94 s instead of well under a second).
            robot = world.robot_model
            self._view_arm_q = oblique_arm_configurations(robot, robot.key("observe").qpos.copy())
        saved = world.data.qpos.copy()
        arm_adr = [world.model.jnt_qposadr[world.model.joint(name).id] for name in ARM_JOINTS]
        for view, name in enumerate(VIEW_NAMES[1:], start=1):
            # Rendering needs only kinematics: teleport the arm, render, restore the state.
            world.data.qpos[arm_adr] = self._view_arm_q[name]
            mujoco.mj_kinematics(world.model, world.data)
            mujoco.mj_camlight(world.model, world.data)
            frames.append(world.render_observation(view))
        world.data.qpos[:] = saved
        mujoco.mj_forward(world.model, world.data)
        return frames

    def _observation(self) -> dict[str, Any]:
        frames = self._frames
        episode = self._episode
        query_round = episode["round"] if episode["phase"] == 0 else episode["grasp_query_round"]
        # A view whose ladder has run out keeps its last query.
        queries = [ladder[min(query_round, len(ladder) - 1)].text for ladder in self._ladders]

        def pick(values: list[np.ndarray]) -> np.ndarray:
            # Fresh arrays every call: users keep observations, and must not see them change.
            return values[0].copy() if self.views == 1 else np.stack(values)

        observation = {
            "rgb": pick([f.rgb for f in frames]),
            "depth": pick([f.depth for f in frames]),
            "query": queries[0],
            "intrinsics": pick([f.intrinsics for f in frames]),
            "camera_pose": pick([f.camera_pose for f in frames]),
            "phase": int(episode["phase"]),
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
        scene, episode = self.scene, self._episode
        target = scene.objects[scene.target]
        ladder = self._ladders[0]
        asked = ladder[: len(episode["iou"])] if episode["iou"] else ladder[:1]
        return {
            "sa": episode["sa"],
            "ga": episode["ga"],
            "iou": list(episode["iou"]),
            "queries": [_query_dict(q) for q in asked],
            "ladder": [_query_dict(q) for q in ladder],
            "minimal_count": ladder[0].count if ladder else None,
            "correct_round": list(episode["correct_round"]) if self.views > 1 else episode["correct_round"][0],
            "level": scene.level,
            "seed": scene.seed,
            "target_category": target.asset.category,
            "target_name": target.asset.name,
            "target_variant": target.asset.variant,
            "target_split": target.asset.split,
            "failure": episode["failure"],
            "grasp_detail": episode.get("grasp_detail", ""),
            "timings": replace(episode["timings"]),
            "conditions": dict(episode["conditions"]),
            "condition_draw": episode["condition_draw"].as_dict(),
            "target_mask": self._episode_masks[0].copy() if self.views == 1 else self._episode_masks.copy(),
            "phrasing": episode["phrasing"],
            "position_frame": self.position_frame,
            "target_present": episode["target_present"],
            "no_target_correct": episode["no_target_correct"],
            "false_grasp": episode["false_grasp"],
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
