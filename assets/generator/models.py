"""Parametric shape builders: one function per kind of object, modelled in centimetres.

A builder returns a ``Model``: its visual parts (each a solid with its colour, surface finish and
optionally a texture painter with the UV projection that maps it) and its collision solids.
Sizes follow real products (the paper's soda can is 6.6 cm across, its spray bottle 5.3 cm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
from manifold3d import Manifold

from assets.generator.solids import (
    MAX_HULLS,
    Solid,
    box,
    cylinder,
    flatten_bottom,
    on_table,
    prism_along_x,
    profile_curve,
    revolve,
    rounded_box,
    to_manifold,
)
from assets.generator.textures import Label, Painter, Skin

RGBA = tuple[float, float, float, float]
PALETTE: dict[str, RGBA] = {
    "red": (0.80, 0.06, 0.07, 1.0),
    "apple red": (0.70, 0.05, 0.08, 1.0),
    "dark red": (0.42, 0.04, 0.08, 1.0),
    "apple green": (0.50, 0.80, 0.22, 1.0),
    "orange": (1.00, 0.50, 0.04, 1.0),
    "yellow": (0.98, 0.85, 0.15, 1.0),
    "green": (0.10, 0.62, 0.22, 1.0),
    "dark green": (0.12, 0.30, 0.10, 1.0),
    "lime green": (0.45, 0.75, 0.12, 1.0),
    "blue": (0.08, 0.28, 0.85, 1.0),
    "light blue": (0.55, 0.75, 0.95, 1.0),
    "purple": (0.40, 0.12, 0.55, 1.0),
    "pink": (0.95, 0.50, 0.65, 1.0),
    "white": (0.95, 0.95, 0.94, 1.0),
    "black": (0.07, 0.07, 0.08, 1.0),
    "gray": (0.52, 0.53, 0.55, 1.0),
    "silver": (0.78, 0.79, 0.81, 1.0),
    "dark gray": (0.22, 0.22, 0.24, 1.0),
    "brown": (0.38, 0.23, 0.10, 1.0),
    "beige": (0.82, 0.70, 0.52, 1.0),
    "gold": (0.80, 0.62, 0.22, 1.0),
}


def shade(color: str, factor: float) -> RGBA:
    """A darker (factor < 1) or lighter shade of a palette colour, e.g. for a lid."""
    r, g, b, a = PALETTE[color]
    return (min(r * factor, 1.0), min(g * factor, 1.0), min(b * factor, 1.0), a)


@dataclass(frozen=True)
class Finish:
    """MuJoCo material highlights; reflectance stays 0 (reflections are ~10x slower on llvmpipe)."""

    specular: float
    shininess: float


MATTE = Finish(0.05, 0.1)  # paper, cardboard, rubber
SATIN = Finish(0.3, 0.3)  # moulded plastic, fruit with a dull skin
GLOSSY = Finish(0.6, 0.7)  # waxed apples, glossy plastic, glass
METAL = Finish(0.8, 0.9)  # cans, foil, prongs


@dataclass(frozen=True)
class Part:
    """One visual part. ``color`` is its dominant colour; a textured part shows its painter's image
    (which carries the colours) through ``projection`` instead."""

    shape: Manifold
    color: RGBA
    finish: Finish = SATIN
    painter: Painter | None = None
    projection: str | None = None


@dataclass(frozen=True)
class Model:
    visual: tuple[Part, ...]
    collision: tuple[Solid, ...]


def painted(shape: Manifold, painter: Painter, projection: str, finish: Finish) -> Part:
    return Part(shape, (*painter.base[:3], 1.0), finish, painter, projection)


# ---------------------------------------------------------------- fruit


def apple(skin: Skin, scale: float) -> Model:
    radius, half_height = 3.7 * scale, 3.4 * scale
    phi = np.linspace(0.0, math.pi, 33)[1:-1]
    r = radius * np.sin(phi) * (1.0 - 0.12 * np.cos(phi))  # wider shoulders than base
    z = -half_height * np.cos(phi)
    top_dimple = 0.8 * scale * np.exp(-((r / (1.2 * scale)) ** 2))
    base_dimple = 0.45 * scale * np.exp(-((r / (1.0 * scale)) ** 2))
    z = np.where(z > 0, z - top_dimple, z + base_dimple)
    outline = [(0.0, float(-half_height + 0.45 * scale))] + list(zip(r.tolist(), z.tolist(), strict=True))
    outline.append((0.0, float(half_height - 0.8 * scale)))
    body = on_table(revolve(outline))
    dimple_z = body.bounding_box()[5] - 0.95 * scale
    stem = cylinder(0.16 * scale, 1.5 * scale).rotate((14.0, 0.0, 0.0)).translate((0.0, 0.0, dimple_z))
    return Model((painted(body, skin, "spherical", GLOSSY), Part(stem, PALETTE["brown"], MATTE)), (Solid(body),))


def round_fruit(
    skin: Skin, radius: float, half_height: float, top: str = "calyx", top_color: str = "green", finish: Finish = SATIN
) -> Model:
    """A near-spherical fruit (orange, peach, plum, tomato, pomegranate) on a flattened patch, with a
    small calyx or, for ``top="crown"``, a pomegranate's crown."""
    z = np.linspace(-half_height, half_height, 31)[1:-1]
    body = on_table(
        flatten_bottom(revolve(profile_curve(lambda z: radius * np.sqrt(1.0 - (z / half_height) ** 2), z)), 0.25)
    )
    top_z = body.bounding_box()[5]
    if top == "crown":
        crown = cylinder(0.7, 1.0, top_z - 0.3, radius_top=0.9)
    else:
        crown = cylinder(0.4, 0.3, top_z - 0.2)
    return Model((painted(body, skin, "spherical", finish), Part(crown, PALETTE[top_color], MATTE)), (Solid(body),))


def oval_fruit(skin: Skin, half_length: float, radius: float, tip_length: float, squash: float = 1.0) -> Model:
    """An ellipsoidal fruit lying on its side (lemon, lime, kiwi, mango); ``squash`` < 1 flattens its
    height (a mango lies on a broad side), the tips are the nubs at both ends."""

    def fruit_radius(z: np.ndarray) -> np.ndarray:
        body = radius * np.clip(1.0 - (z / half_length) ** 2, 0.0, None) ** 0.65
        tip = 0.32 * np.sqrt(np.clip(1.0 - ((np.abs(z) - half_length + 0.1) / (tip_length + 0.1)) ** 2, 0.0, None))
        return np.maximum(body, tip)

    z = np.linspace(-half_length - tip_length, half_length + tip_length, 37)[1:-1]
    lying = revolve(profile_curve(fruit_radius, z)).rotate((0.0, 90.0, 0.0)).scale((1.0, 1.0, squash))
    body = on_table(flatten_bottom(lying, 0.2))
    return Model((painted(body, skin, "spherical", SATIN),), (Solid(body),))


def pear(skin: Skin, scale: float, neck: float = 1.7) -> Model:
    """A pear (or, with a thinner neck and bumpy skin, an avocado) standing on its flattened base."""
    bulb_r, bulb_z, neck_z, top = 3.2 * scale, 3.1 * scale, 7.0 * scale, 9.4 * scale

    def pear_radius(z: np.ndarray) -> np.ndarray:
        bulb = bulb_r * np.sqrt(np.clip(1.0 - ((z - bulb_z) / bulb_z) ** 2, 0.0, None))
        upper = neck * scale * np.sqrt(np.clip(1.0 - ((z - neck_z) / (top - neck_z)) ** 2, 0.0, None))
        return np.sqrt(bulb**2 + upper**2)  # a smooth blend of bulb and neck

    z = np.linspace(0.0, top, 41)[1:-1]
    body = on_table(flatten_bottom(revolve(profile_curve(pear_radius, z)), 0.3 * scale))
    stem = (
        cylinder(0.15 * scale, 1.4 * scale).rotate((12.0, 0.0, 0.0)).translate((0.0, 0.0, body.bounding_box()[5] - 0.3))
    )
    return Model((painted(body, skin, "spherical", SATIN), Part(stem, PALETTE["brown"], MATTE)), (Solid(body),))


def banana(skin: Skin) -> Model:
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
    visual = (
        painted(body, skin, "box", SATIN),
        Part(stalk, shade("brown", 1.3), MATTE),
        Part(tip, PALETTE["brown"], MATTE),
    )
    return Model(visual, (Solid(body, convex=False, max_hulls=6), Solid(stalk)))


# ---------------------------------------------------------------- soda cans


def soda_can(label: Label, diameter: float, height: float) -> Model:
    """A drawn can: bottom dome and ring, printed straight wall, necked top with a rim and a recessed lid."""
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
    tab = box((1.8, 1.0, 0.12), (0.5, 0.0, height - 0.24))
    visual = (
        Part(bottom, PALETTE["silver"], METAL),
        painted(wall, label, "cylindrical", METAL),
        Part(top, PALETTE["silver"], METAL),
        Part(tab, PALETTE["gray"], METAL),
    )
    return Model(visual, (Solid(can),))


# ---------------------------------------------------------------- food containers


def rectangular_container(color: str, width: float, length: float, height: float, lid: Label) -> Model:
    lid_height = 0.9
    # Tapered walls (narrower base), as moulded containers are.
    body = rounded_box(length - 1.2, width - 1.2, height - lid_height + 0.1, 0.9, top=(length - 0.4, width - 0.4))
    rim = rounded_box(length, width, lid_height - 0.25, 1.1).translate((0.0, 0.0, height - lid_height))
    panel = rounded_box(length - 1.4, width - 1.4, 0.25, 0.8).translate((0.0, 0.0, height - 0.25))
    visual = (Part(body, PALETTE[color], SATIN), painted(rim + panel, lid, "box", SATIN))
    return Model(visual, (Solid(body), Solid(rim + panel)))


def round_container(color: str, diameter: float, height: float, lid: Label) -> Model:
    r, lid_height = diameter / 2, 0.9
    body = cylinder(r - 0.45, height - lid_height + 0.1, 0.0, r - 0.15)
    rim = cylinder(r, lid_height - 0.25, height - lid_height)
    ring = cylinder(r - 0.7, 0.25, height - 0.25)
    visual = (Part(body, PALETTE[color], SATIN), painted(rim + ring, lid, "box", SATIN))
    return Model(visual, (Solid(body), Solid(rim + ring)))


def cup(wall: Label, lid: Label, diameter: float, height: float) -> Model:
    """A yogurt cup: tapered printed wall with a rolled rim, sealed by a printed foil lid."""
    r = diameter / 2
    body = revolve([(0.0, 0.0), (0.78 * r, 0.0), (r - 0.15, height - 0.35), (r, height - 0.2), (0.0, height - 0.2)])
    foil = cylinder(r, 0.2, height - 0.2)
    visual = (painted(body, wall, "cylindrical", SATIN), painted(foil, lid, "box", METAL))
    return Model(visual, (Solid(body + foil),))


def jar(wall: Label, lid: Label, diameter: float, height: float) -> Model:
    """A glass jar showing its contents under a paper label, with a screw lid."""
    r, lid_height = diameter / 2, 1.4
    shoulder = height - lid_height - 0.3
    glass = revolve(
        [(0.0, 0.0), (r - 0.4, 0.0), (r, 0.4), (r, shoulder - 0.8), (r - 0.5, shoulder), (r - 0.5, shoulder + 0.4),
         (0.0, shoulder + 0.4)]
    )  # fmt: skip
    cap = cylinder(r - 0.3, lid_height, shoulder + 0.3)
    visual = (painted(glass, wall, "cylindrical", GLOSSY), painted(cap, lid, "box", METAL))
    return Model(visual, (Solid(glass), Solid(cap)))


def carton(label: Label, width: float, depth: float, height: float, gable: bool) -> Model:
    """A milk carton (``gable``: a pitched top with a sealed fin) or a juice box with its straw."""
    walls = height - (0.3 * width + 0.8 if gable else 0.0)
    body = box((width, depth, walls), (0.0, 0.0, walls / 2))
    if gable:
        roof = Manifold.batch_hull(
            [box((width, depth, 0.01), (0.0, 0.0, walls)), box((0.02, depth, 0.01), (0.0, 0.0, walls + 0.3 * width))]
        )
        fin = box((0.3, depth, 0.8), (0.0, 0.0, walls + 0.3 * width + 0.4))
        visual = (painted(body, label, "box", MATTE), Part(roof + fin, (*label.base[:3], 1.0), MATTE))
        return Model(visual, (Solid(body + roof), Solid(fin)))
    straw = cylinder(0.25, 3.0, walls - 0.2).translate((0.25 * width, 0.2 * depth, 0.0))
    visual = (painted(body, label, "box", MATTE), Part(straw, PALETTE["white"], SATIN))
    return Model(visual, (Solid(body),))


def takeout_box(label: Label, width: float, length: float, height: float) -> Model:
    """A folded paper takeout box: flared walls and a pinched lid ridge."""
    body = rounded_box(length - 1.5, width - 1.0, height - 0.8, 0.3, top=(length, width))
    ridge = Manifold.batch_hull(
        [box((length, width, 0.01), (0.0, 0.0, height - 0.8)), box((length - 1.0, 0.3, 0.01), (0.0, 0.0, height))]
    )
    visual = (painted(body, label, "box", MATTE), Part(ridge, (*label.base[:3], 1.0), MATTE))
    return Model(visual, (Solid(body + ridge),))


# ---------------------------------------------------------------- spray bottles


def trigger_sprayer(label: Label, head_color: str, diameter: float = 5.3, body_height: float = 14.0) -> Model:
    """A trigger spray bottle (cleaner, plant mister): round bottle, collar, head with nozzle and trigger."""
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
    visual = (painted(bottle, label, "cylindrical", GLOSSY), Part(collar + head, PALETTE[head_color], SATIN))
    return Model(visual, (Solid(bottle), Solid(collar), Solid(head, convex=False, max_hulls=4)))


def pump_bottle(label: Label, head_color: str, diameter: float, body_height: float) -> Model:
    """A pump dispenser (soap, sanitizer): rounded bottle, collar, stem and a head with a spout."""
    r = diameter / 2
    shoulder = body_height + 1.2
    bottle = revolve(
        [(0.0, 0.0), (r - 0.4, 0.0), (r, 0.4), (r, body_height), (1.4, shoulder), (1.2, shoulder + 0.6),
         (0.0, shoulder + 0.6)]
    )  # fmt: skip
    collar = cylinder(1.5, 1.0, shoulder + 0.3)
    stem = cylinder(0.45, 1.4, shoulder + 1.3)
    cap = cylinder(1.1, 1.2, shoulder + 2.6)
    spout = box((2.6, 0.8, 0.7), (1.9, 0.0, shoulder + 3.35))
    visual = (
        painted(bottle, label, "cylindrical", GLOSSY),
        Part(collar + stem + cap + spout, PALETTE[head_color], SATIN),
    )
    return Model(visual, (Solid(bottle), Solid(collar + stem + cap), Solid(spout)))


def aerosol_can(label: Label, cap_color: str, diameter: float, height: float) -> Model:
    """An aerosol can (hairspray, air freshener): printed cylinder, domed shoulder, plastic cap."""
    r = diameter / 2
    cap_height = 0.22 * height
    wall_top = height - cap_height - 0.9
    can = revolve(
        [(0.0, 0.3), (r - 0.4, 0.0), (r, 0.4), (r, wall_top), (r - 0.6, wall_top + 0.9), (0.0, wall_top + 0.9)]
    )
    cap = cylinder(r - 0.15, cap_height, wall_top + 0.1)
    visual = (painted(can, label, "cylindrical", METAL), Part(cap, PALETTE[cap_color], GLOSSY))
    return Model(visual, (Solid(can + cap),))


def perfume_bottle(label: Label, cap_color: str, width: float, depth: float, height: float) -> Model:
    """A flat glass perfume bottle with a neck and a cylindrical cap."""
    body_height = 0.68 * height
    glass = rounded_box(width, depth, body_height, 0.6)
    neck = cylinder(0.6, 0.6, body_height)
    cap = cylinder(1.3, height - body_height - 0.6, body_height + 0.6)
    visual = (
        painted(glass, label, "box", GLOSSY),
        Part(neck, PALETTE["silver"], METAL),
        Part(cap, PALETTE[cap_color], METAL),
    )
    return Model(visual, (Solid(glass), Solid(neck + cap)))


# ---------------------------------------------------------------- hardware


def charger_adapter(label: Label, width: float, length: float, height: float) -> Model:
    """A wall plug with two flat prongs standing up from its top face."""
    scale = height / 3.4
    body = rounded_box(length, width, height, 0.5 * scale)
    prongs = [
        box((0.18 * scale, 0.65 * scale, 1.6 * scale), (0.0, side * 0.635 * scale, height + 0.8 * scale - 0.05))
        for side in (-1.0, 1.0)
    ]
    port = box((0.06, 1.2 * scale, 0.45 * scale), (length / 2, 0.0, 0.45 * height))
    visual = (
        painted(body, label, "box", SATIN),
        Part(prongs[0] + prongs[1], PALETTE["silver"], METAL),
        Part(port, PALETTE["dark gray"], MATTE),
    )
    return Model(visual, (Solid(body), Solid(prongs[0]), Solid(prongs[1])))


def power_bank(label: Label) -> Model:
    length, width, height = 9.2, 4.8, 2.6
    body = rounded_box(length, width, height, 0.8)
    leds = [cylinder(0.12, 0.05, height).translate((2.6 + 0.45 * k, 0.0, 0.0)) for k in range(4)]
    port = box((0.06, 1.1, 0.4), (length / 2, 0.0, height / 2))
    visual = (
        painted(body, label, "box", SATIN),
        Part(leds[0] + leds[1] + leds[2] + leds[3], PALETTE["white"], GLOSSY),
        Part(port, PALETTE["black"], MATTE),
    )
    return Model(visual, (Solid(body),))


def tape_roll(skin: Skin) -> Model:
    outer, inner, core_inner, width = 3.5, 2.0, 1.75, 3.0
    tape = cylinder(outer, width) - cylinder(inner, width + 1.0, -0.5)
    core = cylinder(inner + 0.02, width) - cylinder(core_inner, width + 1.0, -0.5)
    visual = (painted(tape, skin, "cylindrical", SATIN), Part(core, PALETTE["beige"], MATTE))
    return Model(visual, (Solid(tape + core, convex=False, max_hulls=MAX_HULLS),))


def computer_mouse(label: Label) -> Model:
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
    visual = (painted(shell, label, "box", GLOSSY), Part(wheel, PALETTE["black"], MATTE))
    return Model(visual, (Solid(shell),))


def screwdriver(handle: Label, length: float, handle_radius: float) -> Model:
    """A screwdriver lying on a facet of its eight-sided handle, its steel shaft along +x."""
    handle_length = 0.45 * length
    grip = prism_along_x(handle_radius, handle_length, 8, -length / 2)
    shaft = Manifold.cylinder(length - handle_length, 0.3, 0.3, 16).rotate((0.0, 90.0, 0.0))
    shaft = shaft.translate((-length / 2 + handle_length, 0.0, 0.0))
    blade = box((0.8, 0.7, 0.12), (length / 2 - 0.4, 0.0, 0.0))
    apothem = handle_radius * math.cos(math.pi / 8)
    lift = (0.0, 0.0, apothem)
    grip, shaft, blade = grip.translate(lift), shaft.translate(lift), blade.translate(lift)
    visual = (painted(grip, handle, "box", GLOSSY), Part(shaft + blade, PALETTE["silver"], METAL))
    return Model(visual, (Solid(grip), Solid(shaft + blade)))


def remote_control(label: Label, length: float, width: float, height: float) -> Model:
    """A TV remote: a rounded slab whose printed top shows its button rows."""
    body = rounded_box(length, width, height, 0.9)
    power = cylinder(0.35, 0.1, height).translate((0.38 * length, 0.0, 0.0))
    visual = (painted(body, label, "box", SATIN), Part(power, PALETTE["red"], GLOSSY))
    return Model(visual, (Solid(body),))


def stapler(arm_label: Label, length: float, width: float) -> Model:
    """A desk stapler: dark base plate and the printed top arm hinged at the back."""
    base = rounded_box(length, width, 1.0, 0.5)
    arm = Manifold.batch_hull(
        [
            box((length - 0.6, width - 0.4, 0.1), (0.0, 0.0, 1.3)),
            box((0.5 * length, width - 0.5, 0.1), (-0.2 * length, 0.0, 4.6)),
        ]
    )
    visual = (Part(base, PALETTE["dark gray"], SATIN), painted(arm, arm_label, "box", GLOSSY))
    return Model(visual, (Solid(base), Solid(arm)))


def multimeter(label: Label, length: float, width: float, height: float) -> Model:
    """A handheld multimeter in its coloured holster: printed display panel and a selector dial."""
    body = rounded_box(length, width, height, 1.0)
    dial = cylinder(1.6, 0.5, height).translate((-0.18 * length, 0.0, 0.0))
    visual = (painted(body, label, "box", SATIN), Part(dial, PALETTE["black"], SATIN))
    return Model(visual, (Solid(body), Solid(dial)))


def glue_stick(label: Label, cap_color: RGBA, diameter: float, height: float) -> Model:
    """A glue stick standing on its base: printed tube and a cap of a darker shade."""
    r = diameter / 2
    tube = cylinder(r, 0.7 * height)
    cap = cylinder(r + 0.05, 0.3 * height, 0.7 * height)
    visual = (painted(tube, label, "cylindrical", SATIN), Part(cap, cap_color, GLOSSY))
    return Model(visual, (Solid(tube + cap),))
