"""Build the object catalog's meshes: ``python -m assets.generate_objects``.

Every object is modelled procedurally (manifold3d solids, built in centimetres) from a few
coloured visual parts and a list of collision solids.  A collision solid that is convex becomes
its own hull; a non-convex one (banana, trigger head, tape roll) is split by coacd, run here once
so that users never wait for it.  The outputs (``objects/<variant>/visual_<k>.obj``,
``collision_<k>.obj`` and ``objects/catalog.json``) are committed; running this again rewrites
them byte for byte.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import coacd
import numpy as np
import trimesh
from manifold3d import CrossSection, JoinType, Manifold, Mesh

from assets.object_asset import CATEGORIES

OBJECTS_DIR = Path(__file__).resolve().parent / "objects"
CM = 0.01  # meshes are modelled in centimetres and written in metres
SEGMENTS = 40  # circular resolution: smooth enough to look round, small enough to stay a few thousand faces
MAX_HULLS = 8  # per object, so that contacts stay cheap
COACD_SEED = 0

RGBA = tuple[float, float, float, float]
PALETTE: dict[str, RGBA] = {
    "red": (0.80, 0.06, 0.07, 1.0),
    "apple red": (0.70, 0.05, 0.08, 1.0),
    "apple green": (0.50, 0.80, 0.22, 1.0),
    "orange": (1.00, 0.50, 0.04, 1.0),
    "yellow": (0.98, 0.85, 0.15, 1.0),
    "green": (0.10, 0.62, 0.22, 1.0),
    "blue": (0.08, 0.28, 0.85, 1.0),
    "white": (0.95, 0.95, 0.94, 1.0),
    "black": (0.07, 0.07, 0.08, 1.0),
    "gray": (0.52, 0.53, 0.55, 1.0),
    "silver": (0.78, 0.79, 0.81, 1.0),
    "dark gray": (0.22, 0.22, 0.24, 1.0),
    "brown": (0.38, 0.23, 0.10, 1.0),
    "beige": (0.82, 0.70, 0.52, 1.0),
}


def shade(color: str, factor: float) -> RGBA:
    """A darker (factor < 1) or lighter shade of a palette colour, e.g. for a lid."""
    r, g, b, a = PALETTE[color]
    return (min(r * factor, 1.0), min(g * factor, 1.0), min(b * factor, 1.0), a)


@dataclass(frozen=True)
class Solid:
    """A collision solid; non-convex ones are decomposed by coacd into at most ``max_hulls``."""

    shape: Manifold
    convex: bool = True
    max_hulls: int = 1


@dataclass(frozen=True)
class Model:
    visual: tuple[tuple[Manifold, RGBA], ...]
    collision: tuple[Solid, ...]


@dataclass(frozen=True)
class Variant:
    variant: str
    name: str
    category: str
    color: str
    shape: str
    mass_kg: float
    friction: float
    nouns: tuple[str, ...]
    category_nouns: tuple[str, ...]
    build: Callable[[], Model]
    upright: bool = True
    split: str = "seen"


# ---------------------------------------------------------------- solid helpers (centimetres)


def revolve(profile: list[tuple[float, float]], segments: int = SEGMENTS) -> Manifold:
    """Solid of revolution about z of a closed (r, z) outline listed from the bottom axis point up."""
    return Manifold.revolve(CrossSection([np.asarray(profile, dtype=float)]), segments)


def cylinder(radius: float, height: float, z0: float = 0.0, radius_top: float = -1.0) -> Manifold:
    return Manifold.cylinder(height, radius, radius_top, SEGMENTS).translate((0.0, 0.0, z0))


def box(size: tuple[float, float, float], center: tuple[float, float, float]) -> Manifold:
    return Manifold.cube(size, center=True).translate(center)


def rounded_box(
    width_x: float, width_y: float, height: float, radius: float, top: tuple[float, float] | None = None
) -> Manifold:
    """Box with rounded vertical edges, bottom at z = 0; ``top`` (x, y widths) makes it taper."""
    core = CrossSection.square((width_x - 2 * radius, width_y - 2 * radius), center=True)
    outline = core.offset(radius, JoinType.Round, circular_segments=24)
    scale_top = (1.0, 1.0) if top is None else (top[0] / width_x, top[1] / width_y)
    return outline.extrude(height, scale_top=scale_top)


def profile_curve(radius: Callable[[np.ndarray], np.ndarray], z: np.ndarray) -> list[tuple[float, float]]:
    """Closed (r, z) outline from sampled radii along z (ends on the axis)."""
    r = radius(z)
    return [(0.0, float(z[0]))] + [(float(a), float(b)) for a, b in zip(r, z, strict=True)] + [(0.0, float(z[-1]))]


def flatten_bottom(shape: Manifold, depth: float) -> Manifold:
    """Cut the lowest ``depth`` off, giving a round shape a flat patch to rest on (real fruit is soft)."""
    bottom = shape.bounding_box()[2]
    return shape.trim_by_plane((0.0, 0.0, 1.0), bottom + depth)


# ---------------------------------------------------------------- fruit


def apple(color: str, scale: float) -> Model:
    radius, half_height = 3.7 * scale, 3.4 * scale
    phi = np.linspace(0.0, math.pi, 33)[1:-1]
    r = radius * np.sin(phi) * (1.0 - 0.12 * np.cos(phi))  # wider shoulders than base
    z = -half_height * np.cos(phi)
    top_dimple = 0.8 * scale * np.exp(-((r / (1.2 * scale)) ** 2))
    base_dimple = 0.45 * scale * np.exp(-((r / (1.0 * scale)) ** 2))
    z = np.where(z > 0, z - top_dimple, z + base_dimple)
    outline = [(0.0, float(-half_height + 0.45 * scale))] + list(zip(r.tolist(), z.tolist(), strict=True))
    outline.append((0.0, float(half_height - 0.8 * scale)))
    body = revolve(outline)
    body = body.translate((0.0, 0.0, -body.bounding_box()[2]))
    dimple_z = body.bounding_box()[5] - 0.95 * scale
    stem = cylinder(0.16 * scale, 1.5 * scale).rotate((14.0, 0.0, 0.0)).translate((0.0, 0.0, dimple_z))
    return Model(((body, PALETTE[color]), (stem, PALETTE["brown"])), (Solid(body),))


def orange() -> Model:
    z = np.linspace(-3.4, 3.4, 31)[1:-1]
    body = flatten_bottom(revolve(profile_curve(lambda z: 3.6 * np.sqrt(1.0 - (z / 3.4) ** 2), z)), 0.25)
    body = body.translate((0.0, 0.0, -body.bounding_box()[2]))
    calyx = cylinder(0.4, 0.3, body.bounding_box()[5] - 0.2)
    return Model(((body, PALETTE["orange"]), (calyx, PALETTE["green"])), (Solid(body),))


def lemon() -> Model:
    half_length, radius, tip_length = 3.0, 2.3, 0.45

    def lemon_radius(z: np.ndarray) -> np.ndarray:
        body = radius * np.clip(1.0 - (z / half_length) ** 2, 0.0, None) ** 0.65
        tip = 0.32 * np.sqrt(np.clip(1.0 - ((np.abs(z) - half_length + 0.1) / (tip_length + 0.1)) ** 2, 0.0, None))
        return np.maximum(body, tip)  # the pointed nub at each end

    z = np.linspace(-half_length - tip_length, half_length + tip_length, 37)[1:-1]
    body = flatten_bottom(revolve(profile_curve(lemon_radius, z)).rotate((0.0, 90.0, 0.0)), 0.2)  # lies on its side
    return Model(((body, PALETTE["yellow"]),), (Solid(body),))


def banana() -> Model:
    """A tapered tube bent in the horizontal plane, lying on its side as bananas do."""
    bend_radius, span = 12.0, math.radians(80.0)
    rings, around = 32, 20
    t = np.linspace(0.0, 1.0, rings)
    angle = -span / 2 + span * t
    centres = np.stack([bend_radius * np.sin(angle), bend_radius * np.cos(angle) - bend_radius, np.zeros(rings)], 1)
    radial = np.stack([np.sin(angle), np.cos(angle), np.zeros(rings)], 1)
    tube_radius = 1.8 * np.clip(np.sin(math.pi * t), 0.0, 1.0) ** 0.35 + 0.25
    theta = np.linspace(0.0, 2 * math.pi, around, endpoint=False)
    ridges = 1.0 + 0.05 * np.cos(5 * theta)  # a banana's five faint edges
    offsets = np.cos(theta)[None, :, None] * radial[:, None, :] + np.sin(theta)[None, :, None] * np.array([0, 0, 1.0])
    vertices = centres[:, None, :] + (tube_radius[:, None] * ridges[None, :])[:, :, None] * offsets
    vertices = np.vstack([vertices.reshape(-1, 3), centres[0], centres[-1]])
    faces = []
    for i in range(rings - 1):
        for j in range(around):
            a, b = i * around + j, i * around + (j + 1) % around
            faces += [(a, a + around, b), (b, a + around, b + around)]
    first_cap, last_cap = rings * around, rings * around + 1
    for j in range(around):
        faces.append((first_cap, (j + 1) % around, j))
        faces.append((last_cap, (rings - 1) * around + j, (rings - 1) * around + (j + 1) % around))
    tube = trimesh.Trimesh(vertices, np.asarray(faces), process=True)
    tube.fix_normals()
    # A flat underside: a round tube on a curved arc rocks, a real banana settles on a face.
    body = flatten_bottom(to_manifold(tube), 0.35)
    tangent_end = np.array([math.cos(angle[-1]), -math.sin(angle[-1]), 0.0])
    stalk_axis = math.degrees(math.atan2(tangent_end[1], tangent_end[0]))
    stalk = Manifold.cylinder(2.2, 0.45, 0.4, 16).rotate((0.0, 90.0, 0.0)).rotate((0.0, 0.0, stalk_axis))
    stalk = stalk.translate(tuple(centres[-1] - 0.4 * tangent_end))
    tip = Manifold.sphere(0.35, 16).translate(tuple(centres[0]))
    shift = -np.asarray((body + stalk).bounding_box()[:3])
    body, stalk, tip = (part.translate(tuple(shift)) for part in (body, stalk, tip))
    visual = ((body, PALETTE["yellow"]), (stalk, PALETTE["brown"]), (tip, PALETTE["brown"]))
    return Model(visual, (Solid(body, convex=False, max_hulls=6), Solid(stalk)))


# ---------------------------------------------------------------- soda cans


def soda_can(body_color: str, band_color: str, diameter: float, height: float) -> Model:
    """A drawn can: bottom dome and ring, straight wall, necked top with a rim and a recessed lid."""
    r = diameter / 2
    neck_r = r - 0.6
    outline = [
        (0.0, 0.6), (r - 0.75, 0.0), (r - 0.45, 0.05), (r, 0.9), (r, height - 1.6),
        (neck_r, height - 0.55), (neck_r, height), (neck_r - 0.15, height), (neck_r - 0.2, height - 0.3),
        (0.0, height - 0.3),
    ]  # fmt: skip
    can = revolve(outline)
    bottom = can.trim_by_plane((0.0, 0.0, -1.0), -0.9)
    top = can.trim_by_plane((0.0, 0.0, 1.0), height - 1.6)
    wall = can.trim_by_plane((0.0, 0.0, 1.0), 0.9).trim_by_plane((0.0, 0.0, -1.0), -(height - 1.6))
    band_z = 0.9 + 0.45 * (height - 2.5)
    band = cylinder(r + 0.02, 0.22 * (height - 2.5), band_z) - cylinder(r - 0.05, height, 0.0)
    tab = box((1.8, 1.0, 0.12), (0.5, 0.0, height - 0.24))
    visual = (
        (bottom, PALETTE["silver"]),
        (wall, PALETTE[body_color]),
        (band, PALETTE[band_color]),
        (top, PALETTE["silver"]),
        (tab, PALETTE["gray"]),
    )
    return Model(visual, (Solid(can),))


# ---------------------------------------------------------------- food containers


def rectangular_container(color: str, width: float, length: float, height: float) -> Model:
    lid_height = 0.9
    # Tapered walls (narrower base), as moulded containers are.
    body = rounded_box(length - 1.2, width - 1.2, height - lid_height + 0.1, 0.9, top=(length - 0.4, width - 0.4))
    lid = rounded_box(length, width, lid_height - 0.25, 1.1).translate((0.0, 0.0, height - lid_height))
    panel = rounded_box(length - 1.4, width - 1.4, 0.25, 0.8).translate((0.0, 0.0, height - 0.25))
    visual = ((body, PALETTE[color]), (lid + panel, shade(color, 0.85)))
    return Model(visual, (Solid(body), Solid(lid + panel)))


def round_container(color: str, diameter: float, height: float) -> Model:
    r, lid_height = diameter / 2, 0.9
    body = cylinder(r - 0.45, height - lid_height + 0.1, 0.0, r - 0.15)
    lid = cylinder(r, lid_height - 0.25, height - lid_height)
    ring = cylinder(r - 0.7, 0.25, height - 0.25)
    visual = ((body, PALETTE[color]), (lid + ring, shade(color, 0.85)))
    return Model(visual, (Solid(body), Solid(lid + ring)))


# ---------------------------------------------------------------- spray bottles


def spray_bottle(color: str, head_color: str, diameter: float = 5.3, body_height: float = 14.0) -> Model:
    r = diameter / 2
    shoulder, neck_r = body_height + 2.5, 1.4
    bottle = revolve(
        [(0.0, 0.0), (r - 0.3, 0.0), (r, 0.3), (r, body_height), (neck_r + 0.3, shoulder - 0.4),
         (neck_r, shoulder), (neck_r, shoulder + 1.0), (0.0, shoulder + 1.0)]
    )  # fmt: skip
    collar_top = shoulder + 2.3
    collar = cylinder(1.7, collar_top - shoulder - 0.3, shoulder + 0.3)
    block = Manifold.batch_hull(
        [
            box((2.2, 2.6, 2.4), (0.0, 0.0, collar_top + 1.2)),
            box((1.0, 2.0, 1.4), (3.6, 0.0, collar_top + 1.7)),
        ]
    )
    nozzle = Manifold.cylinder(0.9, 0.5, 0.4, 16).rotate((0.0, 90.0, 0.0)).translate((4.05, 0.0, collar_top + 1.8))
    trigger = box((0.7, 1.5, 3.4), (0.0, 0.0, -1.7)).rotate((0.0, -14.0, 0.0)).translate((3.0, 0.0, collar_top + 1.1))
    head = block + nozzle + trigger
    visual = ((bottle, PALETTE[color]), (collar + head, PALETTE[head_color]))
    return Model(visual, (Solid(bottle), Solid(collar), Solid(head, convex=False, max_hulls=4)))


# ---------------------------------------------------------------- hardware


def charger_adapter(color: str, width: float, length: float, height: float) -> Model:
    """A wall plug with two flat prongs standing up from its top face."""
    scale = height / 3.4
    body = rounded_box(length, width, height, 0.5 * scale)
    prongs = [
        box((0.18 * scale, 0.65 * scale, 1.6 * scale), (0.0, side * 0.635 * scale, height + 0.8 * scale - 0.05))
        for side in (-1.0, 1.0)
    ]
    port = box((0.06, 1.2 * scale, 0.45 * scale), (length / 2, 0.0, 0.45 * height))
    visual = ((body, PALETTE[color]), (prongs[0] + prongs[1], PALETTE["silver"]), (port, PALETTE["dark gray"]))
    return Model(visual, (Solid(body), Solid(prongs[0]), Solid(prongs[1])))


def power_bank(color: str) -> Model:
    length, width, height = 9.2, 4.8, 2.6
    body = rounded_box(length, width, height, 0.8)
    leds = [cylinder(0.12, 0.05, height).translate((2.6 + 0.45 * k, 0.0, 0.0)) for k in range(4)]
    port = box((0.06, 1.1, 0.4), (length / 2, 0.0, height / 2))
    visual = (
        (body, PALETTE[color]),
        (leds[0] + leds[1] + leds[2] + leds[3], PALETTE["white"]),
        (port, PALETTE["black"]),
    )
    return Model(visual, (Solid(body),))


def tape_roll(color: str) -> Model:
    outer, inner, core_inner, width = 3.5, 2.0, 1.75, 3.0
    tape = cylinder(outer, width) - cylinder(inner, width + 1.0, -0.5)
    core = cylinder(inner + 0.02, width) - cylinder(core_inner, width + 1.0, -0.5)
    visual = ((tape, PALETTE[color]), (core, PALETTE["beige"]))
    return Model(visual, (Solid(tape + core, convex=False, max_hulls=MAX_HULLS),))


def computer_mouse(color: str) -> Model:
    length, width, height = 10.5, 6.2, 3.6

    def hump(points: np.ndarray) -> np.ndarray:
        # Taller towards the palm (-x), lower over the buttons (+x), as a mouse is.
        out = points.copy()
        out[:, 2] *= 1.0 - 0.22 * (points[:, 0] / (length / 2))
        return out

    shell = Manifold.sphere(1.0, 48).scale((length / 2, width / 2, height * 1.35)).warp_batch(hump)
    shell = shell.translate((0.0, 0.0, -0.55)).trim_by_plane((0.0, 0.0, 1.0), 0.0)
    unscaled_height = shell.bounding_box()[5]
    shell = shell.scale((1.0, 1.0, height / unscaled_height))
    wheel_x = 2.3
    ellipsoid_top = (
        height * 1.35 * math.sqrt(1.0 - (wheel_x / (length / 2)) ** 2) * (1.0 - 0.22 * wheel_x / (length / 2))
    )
    top_at_wheel = (ellipsoid_top - 0.55) * height / unscaled_height
    wheel = Manifold.cylinder(0.7, 0.45, 0.45, 20, center=True).rotate((90.0, 0.0, 0.0))
    wheel = wheel.translate((wheel_x, 0.0, top_at_wheel - 0.2))
    visual = ((shell, PALETTE[color]), (wheel, PALETTE["black"]))
    return Model(visual, (Solid(shell),))


# ---------------------------------------------------------------- the catalog

FRUIT = ("fruit",)
CAN = ("soda can", "can", "soda", "soda pop can", "drink can")
CONTAINER = ("food container", "container", "food box", "lunch box", "plastic container")
SPRAY = ("spray bottle", "bottle", "sprayer", "spray")
HARDWARE = ("hardware", "device", "gadget")

VARIANTS: tuple[Variant, ...] = (
    Variant("apple_red_large", "apple", "fruit", "red", "round", 0.20, 0.7, ("apple",), FRUIT, lambda: apple("apple red", 1.0)),
    Variant("apple_red_small", "apple", "fruit", "red", "round", 0.11, 0.7, ("apple",), FRUIT, lambda: apple("apple red", 0.8)),
    Variant("apple_green", "apple", "fruit", "green", "round", 0.17, 0.7, ("apple",), FRUIT, lambda: apple("apple green", 0.93)),
    Variant("orange", "orange", "fruit", "orange", "round", 0.18, 0.8, ("orange",), FRUIT, orange),
    Variant("lemon", "lemon", "fruit", "yellow", "oval", 0.10, 0.8, ("lemon",), FRUIT, lemon),
    Variant("banana", "banana", "fruit", "yellow", "curved", 0.12, 0.7, ("banana",), FRUIT, banana, upright=False),
    Variant("coke_can", "coke can", "soda can", "red", "cylindrical", 0.35, 0.5, ("coke can", "coke", "coca cola", "coca-cola can"), CAN, lambda: soda_can("red", "white", 6.6, 12.2)),
    Variant("pepsi_can", "pepsi can", "soda can", "blue", "cylindrical", 0.35, 0.5, ("pepsi can", "pepsi"), CAN, lambda: soda_can("blue", "red", 6.6, 12.2)),
    Variant("sprite_can", "sprite can", "soda can", "green", "cylindrical", 0.35, 0.5, ("sprite can", "sprite"), CAN, lambda: soda_can("green", "yellow", 6.6, 12.2)),
    Variant("fanta_can", "fanta can", "soda can", "orange", "cylindrical", 0.35, 0.5, ("fanta can", "fanta"), CAN, lambda: soda_can("orange", "blue", 6.6, 12.2)),
    Variant("red_bull_can", "red bull can", "soda can", "silver", "cylindrical", 0.27, 0.5, ("red bull can", "red bull", "energy drink"), CAN, lambda: soda_can("silver", "blue", 5.3, 13.5)),
    Variant("container_blue_long", "food container", "food container", "blue", "rectangular", 0.22, 0.6, ("food container",), CONTAINER, lambda: rectangular_container("blue", 7.6, 15.0, 6.0)),
    Variant("container_blue_short", "food container", "food container", "blue", "rectangular", 0.16, 0.6, ("food container",), CONTAINER, lambda: rectangular_container("blue", 7.6, 11.0, 6.0)),
    Variant("container_red", "food container", "food container", "red", "rectangular", 0.18, 0.6, ("food container",), CONTAINER, lambda: rectangular_container("red", 7.6, 12.5, 5.0)),
    Variant("container_green_round", "food container", "food container", "green", "round", 0.15, 0.6, ("food container",), CONTAINER, lambda: round_container("green", 7.4, 7.0)),
    Variant("container_white_round", "food container", "food container", "white", "round", 0.10, 0.6, ("food container",), CONTAINER, lambda: round_container("white", 6.2, 5.0)),
    Variant("spray_bottle_white", "spray bottle", "spray bottle", "white", "cylindrical", 0.45, 0.6, ("spray bottle", "sprayer"), SPRAY, lambda: spray_bottle("white", "dark gray")),
    Variant("spray_bottle_black", "spray bottle", "spray bottle", "black", "cylindrical", 0.45, 0.6, ("spray bottle", "sprayer"), SPRAY, lambda: spray_bottle("black", "gray")),
    Variant("spray_bottle_blue", "spray bottle", "spray bottle", "blue", "cylindrical", 0.45, 0.6, ("spray bottle", "sprayer"), SPRAY, lambda: spray_bottle("blue", "white")),
    Variant("spray_bottle_green", "spray bottle", "spray bottle", "green", "cylindrical", 0.35, 0.6, ("spray bottle", "sprayer"), SPRAY, lambda: spray_bottle("green", "white", 5.3, 11.0)),
    Variant("charger_white_large", "charger adapter", "hardware", "white", "square", 0.09, 0.7, ("charger adapter", "charger", "adapter", "plug"), HARDWARE, lambda: charger_adapter("white", 4.4, 4.4, 3.4)),
    Variant("charger_white_small", "charger adapter", "hardware", "white", "square", 0.05, 0.7, ("charger adapter", "charger", "adapter", "plug"), HARDWARE, lambda: charger_adapter("white", 3.4, 3.4, 2.6)),
    Variant("charger_black", "charger adapter", "hardware", "black", "rectangular", 0.15, 0.7, ("charger adapter", "charger", "adapter", "plug"), HARDWARE, lambda: charger_adapter("black", 4.2, 6.4, 3.0)),
    Variant("power_bank_blue", "power bank", "hardware", "blue", "rectangular", 0.20, 0.7, ("power bank", "battery pack", "battery"), HARDWARE, lambda: power_bank("blue")),
    Variant("tape_roll_gray", "tape roll", "hardware", "gray", "round", 0.10, 0.9, ("tape roll", "tape", "roll of tape", "duct tape"), HARDWARE, lambda: tape_roll("gray")),
    Variant("mouse_black", "computer mouse", "hardware", "black", "oval", 0.09, 0.7, ("computer mouse", "mouse"), HARDWARE, lambda: computer_mouse("black")),
)  # fmt: skip


# ---------------------------------------------------------------- mesh conversion and output


def to_trimesh(shape: Manifold) -> trimesh.Trimesh:
    mesh = shape.to_mesh()
    return trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts), process=True)


def to_manifold(mesh: trimesh.Trimesh) -> Manifold:
    return Manifold(Mesh(np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32)))


_coacd_cache: dict[str, list[trimesh.Trimesh]] = {}


def convex_parts(solid: Solid) -> list[trimesh.Trimesh]:
    mesh = to_trimesh(solid.shape)
    if solid.convex:
        return [mesh.convex_hull]
    # Identical solids (same trigger head on every spray bottle) are decomposed once per run.
    key = hashlib.sha256(mesh.vertices.round(6).tobytes() + mesh.faces.tobytes()).hexdigest() + str(solid.max_hulls)
    if key not in _coacd_cache:
        parts = coacd.run_coacd(
            coacd.Mesh(mesh.vertices, mesh.faces),
            threshold=0.03,
            max_convex_hull=solid.max_hulls,
            mcts_iterations=100,
            seed=COACD_SEED,
        )
        _coacd_cache[key] = [trimesh.Trimesh(v, f).convex_hull for v, f in parts]
    return _coacd_cache[key]


def write_obj(path: Path, mesh: trimesh.Trimesh) -> None:
    """Plain OBJ in metres, 10 micrometre resolution: small files, identical bytes on every run."""
    # Snap to the written resolution first and merge what coincides, so the file stays watertight.
    mesh = trimesh.Trimesh(np.round(np.asarray(mesh.vertices) * CM, 5), mesh.faces, process=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    lines = [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in np.asarray(mesh.vertices)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(mesh.faces)]
    path.write_text("\n".join(lines) + "\n")


def build_variant(variant: Variant, out_dir: Path) -> dict:
    if variant.category not in CATEGORIES:
        raise ValueError(f"category of {variant.variant}: {variant.category!r} is not one of {CATEGORIES}")
    model = variant.build()
    visuals = [to_trimesh(shape) for shape, _ in model.visual]
    hulls = [hull for solid in model.collision for hull in convex_parts(solid)]
    if len(hulls) > MAX_HULLS:
        raise ValueError(f"{variant.variant} has {len(hulls)} collision hulls, at most {MAX_HULLS} allowed")
    # Mesh frame convention: resting face at z = 0, centred in x/y (see ObjectAsset).
    lower, upper = np.min([m.bounds[0] for m in visuals], 0), np.max([m.bounds[1] for m in visuals], 0)
    offset = -np.array([(lower[0] + upper[0]) / 2, (lower[1] + upper[1]) / 2, lower[2]])
    folder = out_dir / variant.variant
    folder.mkdir(parents=True)
    for kind, meshes in (("visual", visuals), ("collision", hulls)):
        for k, mesh in enumerate(meshes):
            write_obj(folder / f"{kind}_{k}.obj", mesh.copy().apply_translation(offset))
    return {
        "variant": variant.variant,
        "name": variant.name,
        "category": variant.category,
        "color": variant.color,
        "shape": variant.shape,
        "size_cm": [round(float(v), 2) for v in upper - lower],
        "mass_kg": variant.mass_kg,
        "friction": variant.friction,
        "nouns": list(variant.nouns),
        "category_nouns": list(variant.category_nouns),
        "visual_parts": [
            {"mesh": f"{variant.variant}/visual_{k}.obj", "rgba": [round(c, 3) for c in rgba]}
            for k, (_, rgba) in enumerate(model.visual)
        ],
        "collision_meshes": [f"{variant.variant}/collision_{k}.obj" for k in range(len(hulls))],
        "upright": variant.upright,
        "split": variant.split,
    }


def generate(out_dir: Path = OBJECTS_DIR) -> list[dict]:
    """Rebuild every variant's meshes and the catalog file in ``out_dir`` (replacing what was there)."""
    coacd.set_log_level("error")
    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    records = [build_variant(variant, out_dir) for variant in VARIANTS]
    (out_dir / "catalog.json").write_text(json.dumps(records, indent=1) + "\n")
    return records


def main() -> None:
    start = time.perf_counter()
    records = generate()
    for record in records:
        size = " x ".join(f"{v:.1f}" for v in record["size_cm"])
        print(f"{record['variant']:24s} {size:>20s} cm  hulls={len(record['collision_meshes'])}")
    print(f"{len(records)} objects written to {OBJECTS_DIR} in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
