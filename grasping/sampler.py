"""Grasp planning from one masked RGB-D view: the planner protocol, the antipodal sampler, ``plan_grasp``.

The built-in planner, ``AntipodalGraspSampler``, works on a *column model* of the view: the wrist
camera looks down, so every observed point stands for the object (or obstacle) from that point down
to the table. It proposes horizontal closing axes (footprint principal axes, a yaw grid, and
antipodal contacts sampled on estimated normals), approach directions from top-down to tilted about
the closing axis, and grasp heights from just above the table to the object's top; it sizes the
opening from the object's cross-section between the fingers, ranks candidates by contact quality,
centring, depth and approach, and keeps the best ones whose hand model clears the table, the scene
and the target.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from scipy.spatial import cKDTree

from grasping import hand_model as hand
from grasping.pointcloud import TABLE_HEIGHT, cell_index, mask_to_points, scene_points, validate_rgbd, voxel_downsample
from grasping.pose import MAX_WIDTH, PREGRASP_DISTANCE, GraspPose

MIN_TARGET_POINTS = 50  # fewer cleaned points than this is "no_points": too little to size a grasp
FAILURE_NO_POINTS = "no_points"
FAILURE_NO_GRASP = "no_grasp"


@dataclass(frozen=True)
class GraspObservation:
    """Everything a planner may use: the validated images and the cleaned world-frame point clouds."""

    mask: np.ndarray  # (H, W) bool
    depth: np.ndarray  # (H, W) float64 metres, planar z
    intrinsics: np.ndarray  # (3, 3)
    camera_pose: np.ndarray  # (4, 4) world-from-camera, OpenCV axes
    target_points: np.ndarray  # (N, 3) world, from mask_to_points
    scene_points: np.ndarray  # (M, 3) world, everything else above the table


@runtime_checkable
class GraspPlanner(Protocol):
    """A grasp planner: the plug-in point for grasp generators (e.g. a learned model).

    ``sample`` returns candidate grasps in any order; ``compute_grasp_plan`` ranks them by score.
    Pass one as ``planner=`` (``compute_grasp_plan``, ``plan_grasp``, ``hifics_sim.agent.RGSAgent``)
    or register it by name (``grasping.planners``). ``GraspSampler`` is its deprecated former name.
    """

    def sample(self, observation: GraspObservation, rng: np.random.Generator) -> list[GraspPose]: ...


def __getattr__(name: str) -> Any:
    if name == "GraspSampler":
        warnings.warn("grasping.sampler.GraspSampler is deprecated; use GraspPlanner", DeprecationWarning, stacklevel=2)
        return GraspPlanner
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def resolve_planner(planner: GraspPlanner | None, sampler: GraspPlanner | None, caller: str) -> GraspPlanner | None:
    """The planner from a ``planner=`` argument or its deprecated spelling ``sampler=`` (which warns).

    ``caller`` names the function for the messages; passing both is a TypeError.
    """
    if sampler is None:
        return planner
    if planner is not None:
        raise TypeError(f"{caller}() got both planner= and sampler=; pass planner= only (sampler= is its old name)")
    warnings.warn(f"{caller}(sampler=...) is deprecated; use planner=", DeprecationWarning, stacklevel=3)
    return sampler


@dataclass(frozen=True)
class GraspPlan:
    """Grasps best first, and why there are none (``failure`` is None when ``grasps`` is non-empty)."""

    grasps: list[GraspPose]
    failure: str | None  # FAILURE_NO_POINTS or FAILURE_NO_GRASP
    target_point_count: int


def _tilt_rotations(closing_axes: np.ndarray, tilts: np.ndarray) -> np.ndarray:
    """World-from-hand rotations (C, 3, 3): hand y = the horizontal closing axis, approach tilted about it.

    With tilt 0 the approach is straight down and hand x points to +world x or sideways (the closing
    axis is flipped so that x has a non-negative x component, keeping yaws in [-90, 90) deg).
    """
    flip = np.where(-closing_axes[:, 1] < 0, -1.0, 1.0)[:, None]  # cos(yaw) = -y_y must be >= 0
    y_axis = np.column_stack([closing_axes * flip, np.zeros(len(closing_axes))])
    x_down = np.column_stack([-y_axis[:, 1], y_axis[:, 0], np.zeros(len(y_axis))])
    z_down = np.tile([0.0, 0.0, -1.0], (len(y_axis), 1))
    sin, cos = np.sin(tilts)[:, None], np.cos(tilts)[:, None]
    z_axis = sin * x_down + cos * z_down
    x_axis = np.cross(y_axis, z_axis)
    return np.stack([x_axis, y_axis, z_axis], axis=2)


def _columns(points: np.ndarray, cell: float, centre_xy: np.ndarray) -> np.ndarray:
    """One column per occupied xy cell: the highest z, at the xy of the cell's point farthest from ``centre_xy``.

    Taking the outermost xy keeps the footprint's true extent instead of shrinking it to cell centres.
    """
    if len(points) == 0:
        return points.reshape(0, 3)
    cell_of, count = cell_index(points[:, :2], cell)
    radius = np.linalg.norm(points[:, :2] - centre_xy, axis=1)
    outermost = np.lexsort((-radius, cell_of))  # grouped by cell, farthest point first
    starts = np.flatnonzero(np.r_[True, np.diff(cell_of[outermost]) != 0])
    columns = points[outermost[starts]].copy()
    columns[:, 2] = np.maximum.reduceat(points[outermost, 2], starts)
    return columns


def _seen_through(points: np.ndarray, observation: GraspObservation, tolerance: float = 0.005) -> np.ndarray:
    """(N,) bool: the camera saw past these world points (observed depth beyond them), so they are free space."""
    pose, K, depth = observation.camera_pose, observation.intrinsics, observation.depth
    camera = (points - pose[:3, 3]) @ pose[:3, :3]
    in_front = camera[:, 2] > 1e-6
    pixels = camera @ K.T
    u = np.round(pixels[:, 0] / np.where(in_front, pixels[:, 2], 1.0)).astype(np.int64)
    v = np.round(pixels[:, 1] / np.where(in_front, pixels[:, 2], 1.0)).astype(np.int64)
    visible = in_front & (u >= 0) & (u < depth.shape[1]) & (v >= 0) & (v < depth.shape[0])
    observed = np.full(len(points), -np.inf)
    observed[visible] = depth[v[visible], u[visible]]
    return visible & np.isfinite(observed) & (observed > camera[:, 2] + tolerance)


def complete_by_symmetry(columns: np.ndarray, points: np.ndarray, observation: GraspObservation) -> np.ndarray:
    """Add the columns' mirror image through the top surface's centre, except where the camera saw free space.

    A top view misses the far side of round objects (an apple's far flank lies beyond its limb); most
    objects here are symmetric under a half turn about their vertical axis, whose xy the fully seen
    top surface gives. Mirrored columns the camera looked past (an asymmetric spray head, a curved
    banana) are carved away, so the completion only fills space the camera could not see.
    """
    top = points[points[:, 2] >= points[:, 2].max() - 0.01, :2].mean(axis=0)
    mirrored = columns.copy()
    mirrored[:, :2] = 2 * top - columns[:, :2]
    probes = [mirrored * [1.0, 1.0, fraction] for fraction in (1.0, 0.5)]
    free = np.any([_seen_through(probe, observation) for probe in probes], axis=0)
    return np.concatenate([columns, mirrored[~free]])


def _footprint_normals(columns_xy: np.ndarray, tree: cKDTree, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Outward 2-D normals of footprint columns and how much each is on the boundary (0 interior .. ~0.4 edge).

    The neighbours of a boundary column all lie inward, so the column minus their mean points out.
    """
    neighbours = tree.query_ball_point(columns_xy, radius)
    means = np.array([columns_xy[index].mean(axis=0) for index in neighbours])
    offsets = columns_xy - means
    lengths = np.linalg.norm(offsets, axis=1)
    normals = offsets / np.maximum(lengths, 1e-12)[:, None]
    return normals, lengths / radius


def surface_normals(points: np.ndarray, viewpoint: np.ndarray, neighbours: int = 12) -> np.ndarray:
    """Unit normals (N, 3) by local PCA over the ``neighbours`` nearest points, oriented towards ``viewpoint``."""
    k = min(neighbours, len(points))
    _, index = cKDTree(points).query(points, k=k)
    local = points[index] - points[index].mean(axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", local, local))
    normals = vectors[:, :, 0]
    facing = np.einsum("ni,ni->n", normals, viewpoint - points) < 0
    normals[facing] *= -1
    return normals


@dataclass(frozen=True)
class AntipodalGraspSampler:
    """Antipodal parallel-jaw grasps for a Panda hand from a top-down column model (see the module doc).

    Score (in [0, 1], weights sum to 1): antipodal contact normals, contact patch spread across the
    pads, pad overlap with the object, centring on the footprint, grasp height (lower = nearer the
    centre of mass), a downward / outward approach, a narrow closing axis and spare opening; minus
    up to ``reach_penalty`` for a pre-grasp near the arm's reach (it may be negative there).
    """

    width_margin: float = 0.016  # opening = object's cross-section + this (clipped to MAX_WIDTH)
    max_object_width: float = 0.078  # wider cross-sections are not graspable
    table_clearance: float = 0.005  # every hand part stays this far above the table
    collision_margin: float = 0.003
    tilts_deg: tuple[float, ...] = (0.0, 20.0, -20.0, 40.0, -40.0)
    yaw_count: int = 12
    height_levels: int = 6
    antipodal_samples: int = 16
    max_grasps: int = 10
    column_cell: float = 0.004
    obstacle_cell: float = 0.005
    obstacle_radius: float = 0.3  # obstacles farther than this (xy) from the target cannot touch the hand
    reach_x: tuple[float, float] = (0.2, 0.75)
    reach_abs_y: float = 0.38
    # Reach: the executor's IK solves every pose whose flange at the pre-grasp is within 0.70 m of the
    # shoulder, 56 % at 0.75-0.80 and 4 % beyond 0.80 (240 random poses, 0-40 deg tilts); so farther
    # grasps rank lower and grasps past reach_limit are dropped. Near the base (flange 0.25-0.30 m from
    # the shoulder) poses solve but the arm cannot hover above them: those rank lower too.
    shoulder: tuple[float, float, float] = (0.0, 0.0, 0.333)
    reach_sure: float = 0.70
    reach_limit: float = 0.80
    reach_near: float = 0.30
    reach_nearest: float = 0.25
    table_height: float = TABLE_HEIGHT
    weights: dict[str, float] = field(
        default_factory=lambda: {
            "antipodal": 0.2,
            "spread": 0.15,
            "pad_overlap": 0.15,
            "centring": 0.15,
            "low": 0.1,
            "approach": 0.1,
            "narrow": 0.1,
            "slack": 0.05,
        }
    )
    # subtracted from the score at reach_limit (reach_nearest), linearly from 0 at reach_sure (reach_near)
    reach_penalty: float = 0.3

    def sample(self, observation: GraspObservation, rng: np.random.Generator) -> list[GraspPose]:
        points = observation.target_points
        if len(points) < 3:
            return []
        centroid = points[:, :2].mean(axis=0)
        observed = _columns(points, self.column_cell, centroid)
        completed = complete_by_symmetry(observed, points, observation)
        columns = _columns(completed, self.column_cell, completed[:, :2].mean(axis=0))
        centroid = columns[:, :2].mean(axis=0)  # area-weighted: one column per cell
        nearby = observation.scene_points[
            np.linalg.norm(observation.scene_points[:, :2] - centroid, axis=1) < self.obstacle_radius
        ]
        obstacles = _columns(nearby, self.obstacle_cell, centroid)
        tree = cKDTree(columns[:, :2])
        normals2d, edge = _footprint_normals(columns[:, :2], tree, radius=2.5 * self.column_cell)
        centres, axes = self._proposals(points, columns, centroid, normals2d, edge, observation.camera_pose, rng)
        candidates = self._expand(centres, axes, columns)
        scored = self._evaluate(candidates, columns, normals2d, centroid)
        return self._collision_free(scored, obstacles, columns)

    def _proposals(
        self,
        points: np.ndarray,
        columns: np.ndarray,
        centroid: np.ndarray,
        normals2d: np.ndarray,
        edge: np.ndarray,
        camera_pose: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(centre xy, closing axis xy) pairs: principal axes and a yaw grid through the centroid,
        grasps along the major axis of long objects, and antipodal pairs seeded at sampled contacts."""
        offsets = columns[:, :2] - centroid
        _, vectors = np.linalg.eigh(offsets.T @ offsets)
        minor, major = vectors[:, 0], vectors[:, 1]
        yaws = np.arange(self.yaw_count) * np.pi / self.yaw_count
        axes = [minor, major, *np.column_stack([np.cos(yaws), np.sin(yaws)])]
        centres = [centroid] * len(axes)
        half_major = np.abs(offsets @ major).max()
        half_minor = np.abs(offsets @ minor).max()
        if half_major > 1.5 * half_minor:
            for fraction in (-0.25, 0.25):
                centres.append(centroid + fraction * half_major * major)
                axes.append(minor)
        # Antipodal seeds: footprint-boundary columns (2-D normals) and observed wall points (PCA normals).
        sparse = voxel_downsample(points, 0.003)
        normals3d = surface_normals(sparse, camera_pose[:3, 3])
        walls = np.abs(normals3d[:, 2]) < 0.35
        wall_normals = normals3d[walls, :2] / np.linalg.norm(normals3d[walls, :2], axis=1, keepdims=True)
        seed_xy = np.concatenate([columns[edge > 0.3, :2], sparse[walls, :2]])
        seed_normals = np.concatenate([normals2d[edge > 0.3], wall_normals])
        if len(seed_xy):
            picks = rng.choice(len(seed_xy), size=min(self.antipodal_samples, len(seed_xy)), replace=False)
            for contact, normal in zip(seed_xy[picks], seed_normals[picks], strict=True):
                along = (columns[:, :2] - contact) @ normal
                across = (columns[:, :2] - contact) @ np.array([-normal[1], normal[0]])
                strip = along[np.abs(across) <= hand.FINGER_HALF_X]
                if strip.size:
                    centres.append(contact + normal * (strip.min() + strip.max()) / 2)
                    axes.append(normal)
        return np.array(centres), np.array(axes)

    def _expand(self, centres: np.ndarray, axes: np.ndarray, columns: np.ndarray) -> dict[str, np.ndarray]:
        """Every proposal x tilt x grasp height -> candidate TCPs (C, 3) and rotations (C, 3, 3)."""
        top = columns[:, 2].max()
        # (+0.1 mm so rounding cannot put the fingertips of the lowest grasp under the clearance)
        lowest = self.table_height + self.table_clearance + (hand.FINGERTIP - hand.TCP_OFFSET) + 1e-4
        highest = top - hand.PAD_LENGTH / 2
        palm_clear = top - (hand.TCP_OFFSET - hand.PALM.centre[2] - hand.PALM.half_extents[2])
        palm_clear += self.collision_margin + 0.001
        heights = np.unique(
            np.clip(np.r_[np.linspace(lowest, max(lowest, highest), self.height_levels), palm_clear], lowest, None)
        )
        tilts = np.deg2rad(np.asarray(self.tilts_deg, dtype=np.float64))
        proposal, tilt, height = (
            g.ravel() for g in np.meshgrid(np.arange(len(centres)), tilts, heights, indexing="ij")
        )
        tcp = np.column_stack([centres[proposal], height])
        return {"tcp": tcp, "rotation": _tilt_rotations(axes[proposal], tilt), "tilt": tilt}

    def _evaluate(
        self, candidates: dict[str, np.ndarray], columns: np.ndarray, normals2d: np.ndarray, centroid: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Size the opening and score every candidate; returns the feasible ones, best first."""
        tcp, rotation, tilt = candidates["tcp"], candidates["rotation"], candidates["tilt"]
        m = self.collision_margin
        # The region the fingers sweep while closing, relative to the TCP (y unbounded).
        sweep_low = np.array([-hand.FINGER_HALF_X - m, -1.0, hand.FINGER_BASE - hand.TCP_OFFSET])
        sweep_high = np.array([hand.FINGER_HALF_X + m, 1.0, hand.FINGERTIP - hand.TCP_OFFSET + m])
        sweep_centre, sweep_half = (sweep_low + sweep_high) / 2, (sweep_high - sweep_low) / 2
        top = columns[:, 2].max()
        features = {name: np.zeros(len(tcp)) for name in ("needed", "shift", "antipodal", "spread", "overlap")}
        for chunk in np.array_split(np.arange(len(tcp)), max(1, len(tcp) // 256)):
            R = rotation[chunk]
            # The sweep is unbounded along the closing axis (y): only x and z can exclude a column.
            hits = hand.columns_hit_box(
                columns, tcp[chunk] + R @ sweep_centre, sweep_half, R, self.table_height, axes=(0, 2)
            )
            x = columns @ R[:, :, 0].T - np.einsum("ci,ci->c", tcp[chunk], R[:, :, 0])  # (M, C)
            y = columns @ R[:, :, 1].T - np.einsum("ci,ci->c", tcp[chunk], R[:, :, 1])  # constant down a column
            x, y = x.T, y.T
            y_max = np.where(hits, y, -np.inf).max(axis=1)
            y_min = np.where(hits, y, np.inf).min(axis=1)
            normal_along_y = normals2d @ R[:, :2, 1].T  # (M, C)
            tip_z = tcp[chunk, 2] + (hand.FINGERTIP - hand.TCP_OFFSET) * R[:, 2, 2]
            sides = []
            for side, extreme in ((1.0, y_max), (-1.0, y_min)):
                contact = hits & (side * (y - extreme[:, None]) >= -0.003)
                count = np.maximum(contact.sum(axis=1), 1)
                spread = np.where(contact, x, -np.inf).max(axis=1) - np.where(contact, x, np.inf).min(axis=1)
                alignment = (side * normal_along_y.T * contact).sum(axis=1) / count
                depth = np.where(contact, columns[:, 2], -np.inf).max(axis=1) - tip_z
                sides.append((spread, alignment, depth))
            with np.errstate(invalid="ignore"):  # candidates that touch nothing: inf - inf, rejected below
                features["needed"][chunk] = y_max - y_min
                features["shift"][chunk] = (y_max + y_min) / 2
            features["spread"][chunk] = np.minimum(sides[0][0], sides[1][0]) / (2 * hand.FINGER_HALF_X)
            features["antipodal"][chunk] = np.minimum(sides[0][1], sides[1][1])
            pad = hand.PAD_LENGTH * np.abs(R[:, 2, 2])
            features["overlap"][chunk] = np.minimum(sides[0][2], sides[1][2]) / pad
        needed = features["needed"]
        feasible = np.isfinite(needed) & (needed <= self.max_object_width)
        # Centre the TCP between the two contacts so the closing fingers do not push the object.
        tcp = tcp + np.where(feasible, features["shift"], 0.0)[:, None] * rotation[:, :, 1]
        flange_distance = np.linalg.norm(
            tcp - (PREGRASP_DISTANCE + hand.TCP_OFFSET) * rotation[:, :, 2] - np.asarray(self.shoulder), axis=1
        )
        reachable = (
            (tcp[:, 0] >= self.reach_x[0])
            & (tcp[:, 0] <= self.reach_x[1])
            & (np.abs(tcp[:, 1]) <= self.reach_abs_y)
            & (flange_distance <= self.reach_limit)
        )
        keep = feasible & reachable
        tcp, rotation, tilt, needed = tcp[keep], rotation[keep], tilt[keep], needed[keep]
        far = np.clip((flange_distance[keep] - self.reach_sure) / (self.reach_limit - self.reach_sure), 0, 1)
        far += np.clip((self.reach_near - flange_distance[keep]) / (self.reach_near - self.reach_nearest), 0, 1)
        width = np.minimum(needed + self.width_margin, MAX_WIDTH)
        radial = tcp[:, :2] / np.maximum(np.linalg.norm(tcp[:, :2], axis=1, keepdims=True), 1e-9)
        outward = np.einsum("ci,ci->c", rotation[:, :2, 2], radial)
        mid_height = (self.table_height + top) / 2
        terms = {
            "antipodal": np.clip(features["antipodal"][keep], 0, 1),
            "spread": np.clip(features["spread"][keep], 0, 1),
            "pad_overlap": np.clip(features["overlap"][keep], 0, 1),
            "centring": np.clip(1 - np.linalg.norm(tcp[:, :2] - centroid, axis=1) / 0.03, 0, 1),
            "low": np.clip(1 - (tcp[:, 2] - mid_height) / max(top - mid_height, 1e-3), 0, 1),
            "approach": np.clip(np.cos(tilt) + 0.1 * outward, 0, 1),
            "narrow": 1 - needed / self.max_object_width,
            "slack": np.clip((width - needed) / self.width_margin, 0, 1),
        }
        score = sum(self.weights[name] * value for name, value in terms.items()) - self.reach_penalty * far
        order = np.argsort(-score, kind="stable")
        return {"tcp": tcp[order], "rotation": rotation[order], "width": width[order], "score": score[order]}

    def _collision_free(
        self, scored: dict[str, np.ndarray], obstacles: np.ndarray, columns: np.ndarray
    ) -> list[GraspPose]:
        """The best ``max_grasps`` candidates whose hand clears everything at the grasp and on the approach
        line (its start, the pre-grasp, and its middle), checked in score order."""
        grasps: list[GraspPose] = []
        if len(scored["score"]) == 0:
            return grasps
        for chunk in np.array_split(np.arange(len(scored["score"])), max(1, len(scored["score"]) // 64)):
            tcp, rotation, width = scored["tcp"][chunk], scored["rotation"][chunk], scored["width"][chunk]
            # Only obstacles under the chunk's hands can be hit (hands reach ~0.2 m from the TCP).
            low, high = tcp[:, :2].min(axis=0) - 0.22, tcp[:, :2].max(axis=0) + 0.22
            near = obstacles[np.all((obstacles[:, :2] >= low) & (obstacles[:, :2] <= high), axis=1)]
            free = hand.collision_free(
                tcp, rotation, width, near, columns, self.table_height, self.table_clearance, self.collision_margin
            )
            # The hand also has to get there: the pre-grasp and the middle of the approach line clear too
            # (a hand tilted in beside a tall neighbour can clear it at the grasp and not on the way).
            for back in (PREGRASP_DISTANCE, PREGRASP_DISTANCE / 2):
                if free.any():
                    along = tcp[free] - back * rotation[free][:, :, 2]
                    free[free] = hand.collision_free(
                        along, rotation[free], width[free], near, columns, self.table_height,
                        self.table_clearance, self.collision_margin,
                    )  # fmt: skip
            for index in chunk[free]:
                pose = GraspPose.from_rotation(
                    scored["tcp"][index],
                    scored["rotation"][index],
                    float(scored["width"][index]),
                    float(scored["score"][index]),
                )
                grasps.append(pose)
                if len(grasps) == self.max_grasps:
                    return grasps
        return grasps


def observe(mask: np.ndarray, depth: np.ndarray, intrinsics: np.ndarray, camera_pose: np.ndarray) -> GraspObservation:
    """Validate the inputs and build the point clouds a planner works from."""
    mask_bool, depth64, K, pose = validate_rgbd(mask, depth, intrinsics, camera_pose)
    return GraspObservation(
        mask=mask_bool,
        depth=depth64,
        intrinsics=K,
        camera_pose=pose,
        target_points=mask_to_points(mask_bool, depth64, K, pose),
        scene_points=scene_points(mask_bool, depth64, K, pose),
    )


def compute_grasp_plan(
    mask: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    camera_pose: np.ndarray,
    rng: np.random.Generator | int | None = None,
    planner: GraspPlanner | None = None,
    *,
    sampler: GraspPlanner | None = None,
) -> GraspPlan:
    """Plan grasps for the masked object and say why when there are none.

    An empty or tiny mask (fewer than MIN_TARGET_POINTS usable points) is not an error: it gives
    failure ``"no_points"``; no feasible, collision-free grasp gives ``"no_grasp"``.

    Args:
        mask: (H, W) binary mask of the target on the view.
        depth: (H, W) float32 planar depth in metres, 0 where nothing was hit.
        intrinsics: (3, 3) camera matrix.
        camera_pose: (4, 4) world-from-camera, OpenCV axes.
        rng: a Generator, a seed, or None (seed 0), so the same inputs always give the same plan.
        planner: a ``GraspPlanner`` (default ``AntipodalGraspSampler()``).
        sampler: the deprecated name of ``planner`` (warns).

    Returns:
        The grasps, best first, the failure reason when there are none, and the target's point count.

    Raises:
        ValueError: an input has the wrong shape, dtype or values (the message names it).
    """
    planner = resolve_planner(planner, sampler, "compute_grasp_plan")
    generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(0 if rng is None else rng)
    observation = observe(mask, depth, intrinsics, camera_pose)
    count = len(observation.target_points)
    if count < MIN_TARGET_POINTS:
        return GraspPlan([], FAILURE_NO_POINTS, count)
    grasps = (planner if planner is not None else AntipodalGraspSampler()).sample(observation, generator)
    grasps = sorted(grasps, key=lambda grasp: -grasp.score)
    return GraspPlan(grasps, None if grasps else FAILURE_NO_GRASP, count)


def plan_grasp(
    mask: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    camera_pose: np.ndarray,
    rng: np.random.Generator | int | None = None,
    planner: GraspPlanner | None = None,
    *,
    sampler: GraspPlanner | None = None,
) -> list[GraspPose]:
    """Grasps for the masked object, best first; empty when there is none.

    Args:
        mask: (H, W) binary mask of the target on the view.
        depth: (H, W) float32 planar depth in metres.
        intrinsics: (3, 3) camera matrix.
        camera_pose: (4, 4) world-from-camera, OpenCV axes.
        rng: a Generator, a seed, or None (seed 0).
        planner: a ``GraspPlanner`` (default: the antipodal planner).
        sampler: the deprecated name of ``planner`` (warns).

    Returns:
        ``compute_grasp_plan(...).grasps``.
    """
    planner = resolve_planner(planner, sampler, "plan_grasp")
    return compute_grasp_plan(mask, depth, intrinsics, camera_pose, rng, planner).grasps
