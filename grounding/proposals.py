"""Class-agnostic object proposals from RGB-D: the stand-in for an open-set detector (GroundedSAM's role).

How ``ObjectProposer.propose`` finds objects:

1. **Table frame.** Valid depth pixels are back-projected. With ``camera`` the world frame is used
   (table top at z = 0, the project's convention); without it the pixels are back-projected with
   the default wrist intrinsics (vertical field of view 58 deg, principal point at the centre) and
   the table is the dominant plane found by RANSAC. Pixels more than ``min_height`` above the
   table are object pixels.
2. **Top-down grid.** Object pixels are binned by their table-plane (x, y) into ``cell``-sized
   cells, giving a top-height map (highest point per cell) and a mean colour per cell. Clustering
   happens here, not in the image: a tall object seen off-axis leans over its neighbours in the
   image, but in (x, y) it stays inside its own footprint, and objects stand >= 2 cm apart.
   Connected components of the occupied cells (after a one-cell closing) are the first proposals.
3. **Splitting touching objects.** Inside a component, cells next to a jump of the height map, a
   groove (a narrow valley, as between two rounded boxes side by side) or a colour edge are edge
   cells; the components of the remaining cells seed a watershed over the edge strength.
   Neighbouring regions are merged back when their shared border is a large part of the smaller
   one's perimeter (a spray bottle's head inside its body, a label band on a can); what stays
   apart is split further where the region narrows to a neck (two round objects touching).
4. **Output.** Regions map back to the pixels that fell into their cells. A component that was
   split contributes its parts and, ranked lower, itself, so a wrong split never loses an object.

Ranking ("best first"): objectness = solidity (mask area / area of its convex hull: merged or
fragmented masks are less convex) x a size term ``1 - exp(-area / 1000 px)`` (tiny fragments
last), halved for a component that was split into parts. Ties keep the order of discovery.

numpy and OpenCV only; about 45 ms for a 640 x 480 level-3 scene on a shared 2-core CPU (a third of it the
back-projection of every pixel).
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np

from grasping.pointcloud import TABLE_HEIGHT, backproject, valid_depth, validate_camera
from grounding.base import Camera, Grounder, check_query, check_rgb

# The wrist camera's default vertical field of view: the intrinsics assumed when no camera is given
# (exported data sets store no camera; their images come from this camera).
DEFAULT_VERTICAL_FOV_DEG = 58.0
_SPLIT_PARENT_PENALTY = 0.5
_SIZE_SCALE_PX = 1000.0


@runtime_checkable
class ProposalSource(Protocol):
    """Anything that proposes instance masks, best first; a text-conditioned source ranks by ``query``.

    The detector slot of ``hybrid`` and ``clip-zeroshot`` (``ObjectProposer``, ``ClipZeroShotGrounder``, the
    zoo's box-prompted SAM grounders): a second interface beside ``Grounder``, not another kind of grounder.
    """

    def propose(
        self,
        rgb: np.ndarray,
        depth: np.ndarray | None = None,
        camera: Camera | None = None,
        k: int | None = None,
        query: str | None = None,
    ) -> list[np.ndarray]: ...


@dataclass(frozen=True)
class ProposalConfig:
    """Tuning of ``ObjectProposer`` (lengths in metres, colour differences in OpenCV 8-bit Lab units)."""

    min_height: float = 0.005  # above the table plane = object
    cell: float = 0.003  # top-down grid cell; objects stand >= 2 cm (6+ cells) apart
    close_cells: int = 1  # closing radius bridging sampling holes of steep walls
    min_pixels: int = 60  # smaller proposals are dropped
    min_region_cells: int = 40  # smaller split regions are no seeds (about 3.6 cm^2)
    height_step: float = 0.01  # jump of the top-height map between neighbouring cells = edge
    groove_depth: float = 0.003  # valley this deep below its 1.5 cm surroundings = edge
    color_step: float = 30.0  # colour difference between neighbouring cells = edge
    enclosed_fraction: float = 0.5  # merge regions sharing this much of the smaller one's perimeter
    neck_ratios: tuple[float, ...] = (0.5, 0.65, 0.8)  # see _split_by_neck
    ransac_iterations: int = 100
    ransac_threshold: float = 0.004  # inlier distance of the table plane fit
    seed: int = 0  # RANSAC sampling (deterministic)

    def __post_init__(self) -> None:
        for name in ("min_height", "cell", "height_step", "groove_depth", "color_step", "ransac_threshold"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ProposalConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("close_cells", "min_pixels", "min_region_cells", "ransac_iterations"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < (0 if name == "close_cells" else 1):
                raise ValueError(f"ProposalConfig.{name} must be a positive int, got {value!r}")
        if not 0.0 < self.enclosed_fraction < 1.0:
            raise ValueError(f"ProposalConfig.enclosed_fraction must be in (0, 1), got {self.enclosed_fraction}")
        if not self.neck_ratios or not all(0.0 < r < 1.0 for r in self.neck_ratios):
            raise ValueError(f"ProposalConfig.neck_ratios must be numbers in (0, 1), got {self.neck_ratios}")


def default_intrinsics(height: int, width: int, vertical_fov_deg: float = DEFAULT_VERTICAL_FOV_DEG) -> np.ndarray:
    """Pinhole K with square pixels and the principal point at the image centre."""
    focal = 0.5 * height / np.tan(np.radians(vertical_fov_deg) / 2)
    return np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]])


def fit_plane_ransac(
    points: np.ndarray, iterations: int, threshold: float, rng: np.random.Generator, sample_size: int = 1000
) -> tuple[np.ndarray, float]:
    """The dominant plane ``n . p = d`` of ``points`` (N, 3): RANSAC on a subsample, least-squares refit."""
    if len(points) < 3:
        raise ValueError("need at least 3 valid depth points to fit the table plane")
    sample = points[rng.integers(len(points), size=sample_size)]
    triples = sample[rng.integers(len(sample), size=(iterations, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    good = lengths > 1e-9
    if not good.any():
        raise ValueError("the depth points are degenerate (collinear): no table plane")
    normals = normals[good] / lengths[good, None]
    offsets = np.einsum("ij,ij->i", normals, triples[good, 0])
    inliers = np.abs(sample @ normals.T - offsets) < threshold
    best = inliers[:, np.argmax(inliers.sum(axis=0))]
    chosen = sample[best]
    centroid = chosen.mean(axis=0)
    normal = np.linalg.svd(chosen - centroid, full_matrices=False)[2][-1]
    return normal, float(normal @ centroid)


def _check_depth(depth: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    if depth is None:
        raise ValueError("object proposals need depth: pass depth=(H, W) float metres (the env's obs['depth'])")
    depth = np.asarray(depth)
    if depth.shape != shape:
        raise ValueError(f"depth must have the image's shape {shape}, got {depth.shape}")
    if depth.dtype not in (np.float32, np.float64):
        raise ValueError(f"depth must be float32 or float64 metres, got dtype {depth.dtype}")
    return depth


def object_points(
    depth: np.ndarray, camera: Camera | None, config: ProposalConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, points (N, 3)) of the pixels above the table, in a table frame: z = height above it."""
    valid = valid_depth(depth)
    rows, cols = np.nonzero(valid)
    if camera is not None:
        if not all(key in camera for key in ("intrinsics", "pose")):
            raise ValueError(f"camera must map 'intrinsics' and 'pose', got keys {sorted(camera)}")
        K, pose = validate_camera(camera["intrinsics"], camera["pose"])
        points = backproject(depth, K, pose, valid)
        points[:, 2] -= TABLE_HEIGHT
        above = points[:, 2] > config.min_height
        return rows[above], cols[above], points[above]
    points = backproject(depth, default_intrinsics(*depth.shape), np.eye(4), valid)
    rng = np.random.default_rng(config.seed)
    normal, offset = fit_plane_ransac(points, config.ransac_iterations, config.ransac_threshold, rng)
    if offset > 0:  # the camera sits at the origin: orient the normal towards it, so height is positive
        normal, offset = -normal, -offset
    # einsum, not BLAS (whose threads stall on a busy CPU); in-plane axes only for the pixels above.
    height = np.einsum("ij,j->i", points, normal) - offset
    above = height > config.min_height
    points = points[above]
    axis_u = np.cross(normal, [0.0, 1.0, 0.0] if abs(normal[1]) < 0.9 else [1.0, 0.0, 0.0])
    axis_u /= np.linalg.norm(axis_u)
    axis_v = np.cross(normal, axis_u)
    in_plane = [np.einsum("ij,j->i", points, axis) for axis in (axis_u, axis_v)]
    return rows[above], cols[above], np.column_stack([*in_plane, height[above]])


def _neighbour_max(values: np.ndarray, known: np.ndarray, difference) -> np.ndarray:
    """Per cell, the largest ``difference(cell, 4-neighbour)`` over neighbours where both are ``known``."""
    out = np.zeros(values.shape[:2])
    for first, second in (
        ((slice(None, -1), slice(None)), (slice(1, None), slice(None))),  # vertical neighbours
        ((slice(None), slice(None, -1)), (slice(None), slice(1, None))),  # horizontal neighbours
    ):
        jump = np.where(known[first] & known[second], difference(values[first], values[second]), 0.0)
        out[first] = np.maximum(out[first], jump)
        out[second] = np.maximum(out[second], jump)
    return out


def _adjacency(labels: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(shared border (count+1, count+1) in cell edges between labels, perimeter (count+1,)); 0 = background."""
    padded = np.pad(labels, 1)
    pairs = np.concatenate(
        [
            np.stack([padded[:, :-1].ravel(), padded[:, 1:].ravel()]),
            np.stack([padded[:-1].ravel(), padded[1:].ravel()]),
        ],
        axis=1,
    )
    pairs = pairs[:, pairs[0] != pairs[1]]
    shared = np.zeros((count + 1, count + 1))
    np.add.at(shared, (pairs[0], pairs[1]), 1.0)
    shared += shared.T
    return shared, shared.sum(axis=1)


def _merge_enclosed(labels: np.ndarray, count: int, fraction: float) -> np.ndarray:
    """Merge neighbouring regions while one shares >= ``fraction`` of the smaller perimeter with another."""
    while count > 1:
        shared, perimeter = _adjacency(labels, count)
        shared[0, :] = shared[:, 0] = 0.0
        smaller = np.minimum.outer(perimeter, perimeter)
        ratio = np.divide(shared, smaller, out=np.zeros_like(shared), where=smaller > 0)
        a, b = np.unravel_index(np.argmax(ratio), ratio.shape)
        if ratio[a, b] < fraction:
            break
        labels[labels == max(a, b)] = min(a, b)
        labels[labels > max(a, b)] -= 1
        count -= 1
    return labels


def _seeded_watershed(region: np.ndarray, seeds: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """Meyer's flooding: grow the labelled ``seeds`` over ``region`` through the lowest ``cost`` first.

    Each cell joins the label that reaches it first (4-neighbours, ties by arrival order), so cells on
    an edge line or the outline go to the side they belong to. The cells left to flood are few (edge
    lines, outlines, the space between cores), so a heap is fast enough.
    """
    labels = np.where(region, seeds, 0).astype(np.int32)
    height, width = labels.shape
    heap: list[tuple[float, int, int, int]] = []
    order = 0
    for r, c in zip(*np.nonzero(labels), strict=True):
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nr < height and 0 <= nc < width and region[nr, nc] and not labels[nr, nc]:
                heapq.heappush(heap, (float(cost[nr, nc]), order, nr * width + nc, int(labels[r, c])))
                order += 1
    while heap:
        _, _, flat, label = heapq.heappop(heap)
        r, c = divmod(flat, width)
        if labels[r, c]:
            continue
        labels[r, c] = label
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nr < height and 0 <= nc < width and region[nr, nc] and not labels[nr, nc]:
                heapq.heappush(heap, (float(cost[nr, nc]), order, nr * width + nc, label))
                order += 1
    return labels


def _split_by_neck(region: np.ndarray, ratios: Sequence[float], min_cells: int) -> np.ndarray:
    """Labels (1..n) of ``region`` cut where it narrows: the cores (distance to the outline >= ratio x the
    largest) at the first of ``ratios`` that gives two or more cores of ``min_cells``, else one label.

    Several ratios because a junction of three round objects is wider than a neck between two.
    """
    distance = cv2.distanceTransform(np.pad(region, 1).astype(np.uint8), cv2.DIST_L2, 3)[1:-1, 1:-1]
    for ratio in ratios:
        count, cores = cv2.connectedComponents((distance >= ratio * distance.max()).astype(np.uint8), connectivity=8)
        sizes = np.bincount(cores.ravel(), minlength=count)
        big = np.flatnonzero((sizes >= min_cells) & (np.arange(count) > 0))
        if len(big) >= 2:
            relabel = np.zeros(count, np.int32)
            relabel[big] = np.arange(1, len(big) + 1)
            return _seeded_watershed(region, relabel[cores], distance.max() - distance)
    return region.astype(np.int32)


def split_component(
    region: np.ndarray, top: np.ndarray, color: np.ndarray, observed: np.ndarray, config: ProposalConfig
) -> np.ndarray:
    """Labels (1..n) of one top-down component split into objects: edges, enclosed-part merge, necks."""
    filled_top = np.where(observed, top, 0.0).astype(np.float32)
    filled_top = np.where(observed, filled_top, cv2.dilate(filled_top, np.ones((3, 3), np.uint8)))
    known = observed | (filled_top > 0)
    step = _neighbour_max(filled_top, known & region, lambda a, b: np.abs(a - b)) / config.height_step
    window = np.ones((5, 5), np.uint8)  # 1.5 cm at 3 mm cells: wider than a seam, narrower than an object
    groove = (cv2.morphologyEx(filled_top, cv2.MORPH_CLOSE, window) - filled_top) / config.groove_depth
    colour_edge = (
        _neighbour_max(color, observed & region, lambda a, b: np.linalg.norm(a - b, axis=-1)) / config.color_step
    )
    strength = np.maximum(np.maximum(step, groove), colour_edge) * region
    # Seeds are observed cells a cell away from edges and from the outline, so an edge line that stops
    # short of the outline (at the notch between rounded corners, filled by the closing) still separates.
    cross = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)
    interior = cv2.erode(region.astype(np.uint8), cross) > 0
    clear = cv2.dilate((strength >= 1.0).astype(np.uint8), cross) == 0
    count, seeds = cv2.connectedComponents((interior & clear & observed).astype(np.uint8), connectivity=4)
    sizes = np.bincount(seeds.ravel(), minlength=count)
    keep = np.flatnonzero((sizes >= config.min_region_cells) & (np.arange(count) > 0))
    if len(keep) < 2:
        labels, count = region.astype(np.int32), 1
    else:
        relabel = np.zeros(count, np.int32)
        relabel[keep] = np.arange(1, len(keep) + 1)
        labels = _seeded_watershed(region, relabel[seeds], strength)
        count = len(keep)
        labels = _merge_enclosed(labels, count, config.enclosed_fraction)
        count = int(labels.max())
    out, total = np.zeros_like(labels), 0
    for index in range(1, count + 1):
        parts = _split_by_neck(labels == index, config.neck_ratios, config.min_region_cells)
        out[parts > 0] = parts[parts > 0] + total
        total += int(parts.max())
    return out


def objectness(rows: np.ndarray, cols: np.ndarray) -> float:
    """Solidity x size term of the mask made of these pixels (see the module docstring)."""
    area = float(len(rows))
    if area == 0:
        return 0.0
    hull = max(cv2.contourArea(cv2.convexHull(np.column_stack([cols, rows]).astype(np.int32))), 1.0)
    return min(1.0, area / hull) * (1.0 - np.exp(-area / _SIZE_SCALE_PX))


class ObjectProposer(Grounder):
    """The ``proposals`` grounder: class-agnostic instance masks, best first; ``predict`` = the top one.

    The query is accepted (the ``ProposalSource`` interface) but not used: ranking is class-agnostic.
    """

    def __init__(self, config: ProposalConfig | None = None, **overrides: Any) -> None:
        """``config`` (default ``ProposalConfig()``) with ``overrides`` of its fields, e.g. ``min_pixels=100``."""
        if config is not None and not isinstance(config, ProposalConfig):
            raise ValueError(f"config must be a ProposalConfig, got {type(config).__name__}")
        unknown = set(overrides) - {f.name for f in fields(ProposalConfig)}
        if unknown:
            raise ValueError(f"unknown ProposalConfig fields {sorted(unknown)}")
        self.config = replace(config or ProposalConfig(), **overrides)

    def propose(
        self,
        rgb: np.ndarray,
        depth: np.ndarray | None = None,
        camera: Camera | None = None,
        k: int | None = None,
        query: str | None = None,
    ) -> list[np.ndarray]:
        """Up to ``k`` (None = all) (H, W) bool masks, best first."""
        masks, scores = self.propose_scored(rgb, depth, camera)
        order = np.argsort(-np.asarray(scores), kind="stable")
        return [masks[i] for i in order[: check_k(k, len(order))]]

    def propose_scored(
        self, rgb: np.ndarray, depth: np.ndarray | None = None, camera: Camera | None = None
    ) -> tuple[list[np.ndarray], list[float]]:
        """All proposals in discovery order with their objectness scores."""
        rgb = check_rgb(rgb)
        depth = _check_depth(depth, rgb.shape[:2])
        config = self.config
        rows, cols, points = object_points(depth, camera, config)
        if len(points) == 0:
            return [], []
        cells = np.floor(points[:, :2] / config.cell).astype(np.int64)
        cells -= cells.min(axis=0) - (config.close_cells + 1)  # a margin keeps the closing off the border
        grid_shape = tuple(int(s) for s in cells.max(axis=0) + config.close_cells + 2)
        flat = np.ravel_multi_index((cells[:, 0], cells[:, 1]), grid_shape)
        size = grid_shape[0] * grid_shape[1]
        hits = np.bincount(flat, minlength=size).reshape(grid_shape)
        top = np.zeros(size)
        np.maximum.at(top, flat, points[:, 2])
        lab = cv2.cvtColor(rgb[rows, cols][None], cv2.COLOR_RGB2LAB)[0].astype(np.float64)
        color = np.stack([np.bincount(flat, lab[:, c], size) for c in range(3)], axis=-1).reshape(*grid_shape, 3)
        color /= np.maximum(hits, 1)[..., None]
        top = top.reshape(grid_shape)
        observed = hits > 0
        kernel = np.ones((2 * config.close_cells + 1,) * 2, np.uint8)
        occupied = cv2.morphologyEx(observed.astype(np.uint8), cv2.MORPH_CLOSE, kernel) > 0
        count, components, stats, _ = cv2.connectedComponentsWithStats(occupied.astype(np.uint8), connectivity=8)

        cell_labels = np.zeros(grid_shape, np.int32)  # final object per cell
        parent_of: list[int] = []  # component per final label - 1
        split_components = []
        for index in range(1, count):
            x, y, w, h = stats[index, :4]
            window = (slice(y, y + h), slice(x, x + w))
            region = components[window] == index
            parts = split_component(region, top[window], color[window], observed[window], config)
            n_parts = int(parts.max())
            offset = len(parent_of)
            cell_labels[window][parts > 0] = parts[parts > 0] + offset
            parent_of.extend([index] * n_parts)
            if n_parts > 1:
                split_components.append(index)

        image_shape = rgb.shape[:2]
        masks, scores = [], []
        for labels, weight, wanted in (
            (cell_labels.ravel()[flat], 1.0, range(1, len(parent_of) + 1)),
            (components.ravel()[flat], _SPLIT_PARENT_PENALTY, split_components),
        ):
            order = np.argsort(labels, kind="stable")
            bounds = np.searchsorted(labels[order], [(w, w + 1) for w in wanted])
            for start, stop in bounds:
                if stop - start >= config.min_pixels:
                    pixels = order[start:stop]
                    mask = np.zeros(image_shape, bool)
                    mask[rows[pixels], cols[pixels]] = True
                    masks.append(mask)
                    scores.append(weight * objectness(rows[pixels], cols[pixels]))
        return masks, scores

    def predict(
        self, rgb: np.ndarray, query: str, depth: np.ndarray | None = None, camera: Camera | None = None
    ) -> np.ndarray:
        check_query(query)
        best = self.propose(rgb, depth, camera, k=1)
        return best[0] if best else np.zeros(np.asarray(rgb).shape[:2], bool)


def check_k(k: int | None, available: int) -> int:
    """How many of ``available`` proposals to return for ``k`` (None = all); ValueError for a bad ``k``."""
    if k is None:
        return available
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be a positive int or None (all proposals), got {k!r}")
    return int(k)


def check_proposal_source(source: object, name: str = "proposals") -> ProposalSource:
    """``source`` if it has ``propose``, else a ValueError naming ``name``."""
    if not isinstance(source, ProposalSource):
        raise ValueError(
            f"{name} must have a propose(rgb, depth, camera, k, query) method, got {type(source).__name__}"
        )
    return source
