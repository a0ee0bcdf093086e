"""The object catalog: committed files, MuJoCo compilation, settling on the table, coverage."""

from __future__ import annotations

import itertools
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest
import trimesh

from assets import CATEGORIES, add_object_body, catalog, get_asset
from assets.catalog import COLLISION_GROUP, OBJECTS_DIR, VISUAL_GROUP
from assets.contact_sheet import render_contact_sheet
from assets.generate_objects import MAX_HULLS, VARIANTS, build_variant

GRIPPER_LIMIT_CM = 7.6  # 8 cm Panda opening, less a grasp margin
SETTLE_SECONDS = 2.0


def _mesh_paths(asset) -> list[Path]:
    return [part.mesh for part in asset.visual_parts] + list(asset.collision_meshes)


def _table_spec() -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=(0.0, 0.0, 0.05))
    return spec


def test_committed_files_are_exactly_what_the_catalog_lists():
    listed = [path for asset in catalog() for path in _mesh_paths(asset)]
    on_disk = {path for path in OBJECTS_DIR.rglob("*") if path.is_file() and path.name != "catalog.json"}
    assert len(listed) == len(set(listed))
    assert set(listed) == on_disk
    assert sum(path.stat().st_size for path in on_disk) <= 15 * 2**20


def test_convex_variants_rebuild_byte_for_byte(tmp_path):
    # Variants without coacd parts rebuild in milliseconds; the full rebuild is the slow test below.
    for variant in VARIANTS:
        if all(solid.convex for solid in variant.build().collision):
            build_variant(variant, tmp_path)
            for path in _mesh_paths(get_asset(variant.variant)):
                assert (tmp_path / variant.variant / path.name).read_bytes() == path.read_bytes(), path


@pytest.mark.slow
def test_generator_reproduces_every_committed_file(tmp_path):
    from assets.generate_objects import generate

    generate(tmp_path)
    for path in OBJECTS_DIR.rglob("*"):
        if path.is_file():
            assert (tmp_path / path.relative_to(OBJECTS_DIR)).read_bytes() == path.read_bytes(), path


def test_records_follow_the_conventions():
    assets = catalog()
    assert len({asset.variant for asset in assets}) == len(assets)
    for asset in assets:
        assert asset.category in CATEGORIES
        assert asset.nouns[0] == asset.name and asset.category_nouns[0] == asset.category
        assert 1 <= len(asset.collision_meshes) <= MAX_HULLS
        assert 0.0 < asset.mass_kg <= 0.5 and 0.3 <= asset.friction <= 1.2
        visuals = [trimesh.load(part.mesh, force="mesh") for part in asset.visual_parts]
        lower = np.min([mesh.bounds[0] for mesh in visuals], axis=0)
        upper = np.max([mesh.bounds[1] for mesh in visuals], axis=0)
        # Mesh frame: resting face at z = 0, centred in x/y; size_cm is the visual extent.
        np.testing.assert_allclose(lower[2], 0.0, atol=1e-5)
        np.testing.assert_allclose((lower[:2] + upper[:2]) / 2, 0.0, atol=1e-4)
        np.testing.assert_allclose(asset.size_cm, (upper - lower) * 100, atol=0.01)
        assert min(asset.size_cm[:2]) <= GRIPPER_LIMIT_CM, asset.variant
        assert asset.size_cm[2] >= 2.5, f"{asset.variant} is too flat for the fingertip pads"


def test_catalog_covers_what_the_queries_need():
    assets = catalog()
    twin_categories = set()
    for category in CATEGORIES:
        members = [asset for asset in assets if asset.category == category]
        assert len(members) >= 4, category
        assert len({asset.color for asset in members}) >= 3, category
        for a, b in itertools.combinations(members, 2):
            if (a.name, a.color, a.shape) == (b.name, b.color, b.shape) and a.size_cm != b.size_cm:
                twin_categories.add(category)  # told apart only by "smaller" / "larger"
    assert len(twin_categories) >= 2
    assert len({asset.shape for asset in assets}) >= 2


def test_real_world_dimensions():
    by_category = {category: [asset for asset in catalog() if asset.category == category] for category in CATEGORIES}
    assert any(np.allclose(asset.size_cm, (6.6, 6.6, 12.2), atol=0.05) for asset in by_category["soda can"])
    assert any(abs(min(asset.size_cm[:2]) - 7.6) < 0.05 for asset in by_category["food container"])
    assert all(abs(min(asset.size_cm[:2]) - 5.3) < 0.05 for asset in by_category["spray bottle"])


def test_get_asset_rejects_an_unknown_variant():
    assert get_asset("coke_can").name == "coke can"
    with pytest.raises(ValueError, match="variant 'teapot'"):
        get_asset("teapot")


@pytest.mark.parametrize("bad", [{"pos": (0.0, 0.0)}, {"quat": (0.0, 0.0, 0.0, 0.0)}, {"name": ""}])
def test_add_object_body_rejects_bad_input(bad):
    arguments = {"name": "can", "pos": (0.0, 0.0, 0.0), "quat": (1.0, 0.0, 0.0, 0.0)} | bad
    with pytest.raises(ValueError, match=next(iter(bad))):
        add_object_body(mujoco.MjSpec().worldbody, get_asset("coke_can"), **arguments)


@pytest.mark.parametrize("variant", [asset.variant for asset in catalog()])
def test_every_asset_compiles_with_named_geoms_and_its_mass(variant):
    asset = get_asset(variant)
    spec = _table_spec()
    spec.meshdir = "elsewhere"  # a robot spec sets its own meshdir; catalog paths are absolute
    add_object_body(spec.worldbody, asset, "target", (0.4, 0.0, 0.0))
    model = spec.compile()
    body = model.body("target")
    assert model.body_mass[body.id] == pytest.approx(asset.mass_kg)
    assert model.jnt_type[model.joint("target/free").id] == mujoco.mjtJoint.mjJNT_FREE
    geoms = [model.geom(g) for g in range(model.ngeom) if model.geom_bodyid[g] == body.id]
    assert all(geom.name.startswith("target/") for geom in geoms)
    visual = [geom for geom in geoms if geom.group[0] == VISUAL_GROUP]
    collision = [geom for geom in geoms if geom.group[0] == COLLISION_GROUP]
    assert len(visual) == len(asset.visual_parts) and len(collision) == len(asset.collision_meshes)
    assert all(geom.contype[0] == 0 and geom.conaffinity[0] == 0 for geom in visual)
    assert all(geom.friction[0] == pytest.approx(asset.friction) for geom in collision)


def test_objects_settle_on_the_table():
    assets = catalog()
    spec = _table_spec()
    for index, asset in enumerate(assets):
        row, column = divmod(index, 6)
        yaw = 0.4 * index  # arbitrary yaws: a resting pose must not depend on the heading
        add_object_body(
            spec.worldbody,
            asset,
            asset.variant,
            (0.3 * column, 0.3 * row, 0.0),
            (np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)),
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    start = {asset.variant: data.body(asset.variant).xpos.copy() for asset in assets}
    mujoco.mj_step(model, data, nstep=round(SETTLE_SECONDS / model.opt.timestep))
    for asset in assets:
        body = data.body(asset.variant)
        moved_mm = 1000 * np.linalg.norm(body.xpos - start[asset.variant])
        assert moved_mm < 5.0, f"{asset.variant} moved {moved_mm:.1f} mm"
        if asset.upright:
            tilt = np.degrees(np.arccos(np.clip(body.xmat[8], -1.0, 1.0)))
            assert tilt < 10.0, f"{asset.variant} tilted {tilt:.1f} deg"


def test_contact_sheet_shows_every_object(tmp_path):
    path = render_contact_sheet(tmp_path / "sheet.png", image_size=64, columns=9)
    image = cv2.imread(str(path))
    assert image is not None and image.shape[1] == 9 * 64
    tiles = len(catalog())
    assert image.shape[0] > -(-tiles // 9) * 64
    assert image.std() > 10  # not a blank page
