"""The object catalog: committed files, MuJoCo compilation, settling on the table, coverage."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest
import trimesh

from assets import CATEGORIES, SPLITS, add_object_body, catalog, catalog_version, check_splits, get_asset
from assets.catalog import COLLISION_GROUP, OBJECTS_DIR, VISUAL_GROUP
from assets.contact_sheet import render_contact_sheet, render_split_sheets
from assets.generate_objects import MAX_HULLS, VARIANTS, build_variant

# 8 cm Panda opening less a grasp margin: version 1's objects (the paper's 7.6 cm food container)
# use the margin to the full, every later object leaves the fingers at least 1 cm.
GRIPPER_LIMIT_CM = 7.6
NEW_OBJECT_WIDTH_LIMIT_CM = 7.0
VERSION_1_VARIANTS = {variant.variant for variant in VARIANTS[:26]}
SETTLE_SECONDS = 2.0


def _mesh_paths(asset) -> list[Path]:
    textures = [part.texture for part in asset.visual_parts if part.texture is not None]
    return [part.mesh for part in asset.visual_parts] + textures + list(asset.collision_meshes)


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
    assert sum(path.stat().st_size for path in on_disk) <= 30 * 2**20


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
        limit = GRIPPER_LIMIT_CM if asset.variant in VERSION_1_VARIANTS else NEW_OBJECT_WIDTH_LIMIT_CM
        assert min(asset.size_cm[:2]) <= limit, f"{asset.variant} is too wide for the gripper"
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
    trigger_sprayers = [asset for asset in by_category["spray bottle"] if asset.name == "spray bottle"]
    assert trigger_sprayers and all(abs(min(asset.size_cm[:2]) - 5.3) < 0.05 for asset in trigger_sprayers)
    # Every object is a tabletop product: a hand span at most, and not heavier than a full bottle.
    for asset in catalog():
        assert max(asset.size_cm) <= 25.0 and asset.mass_kg <= 0.5, asset.variant
        density = asset.mass_kg / np.prod(np.asarray(asset.size_cm) / 100)  # kg per m^3 of bounding box
        assert 30.0 <= density <= 2000.0, f"{asset.variant}: {density:.0f} kg/m^3"


def test_catalog_size_and_vocabulary():
    assets = catalog()
    assert len(assets) >= 100
    assert len({asset.name for asset in assets}) >= 40
    assert len({asset.color for asset in assets}) >= 8
    for category in CATEGORIES:
        members = [asset for asset in assets if asset.category == category]
        assert len(members) >= 12 and len({asset.name for asset in members}) >= 6, category
    assert [asset.variant for asset in assets[:26]] == [variant.variant for variant in VARIANTS[:26]]
    assert all(asset.split == "seen" for asset in assets[:26])


def test_splits_follow_the_rules():
    assets = catalog()
    check_splits(assets)  # the loader runs it too; here its verdict is the test's
    seen = [asset for asset in assets if asset.split == "seen"]
    seen_words = {noun for asset in seen for noun in asset.nouns}
    category_words = {noun for asset in assets for noun in asset.category_nouns}
    novel_class = [asset for asset in assets if asset.split == "novel-class"]
    for asset in novel_class:
        assert not ({asset.name, *asset.nouns} & (seen_words | category_words)), asset.variant
    seen_names = {asset.name for asset in seen}
    assert all(asset.name in seen_names for asset in assets if asset.split == "novel-instance")
    assert sum(asset.split != "seen" for asset in assets) >= 0.25 * len(assets)
    for category in CATEGORIES:
        members = {split: [a for a in assets if a.category == category and a.split == split] for split in SPLITS}
        assert len(members["seen"]) >= 3 and len(members["novel-instance"]) >= 2, category
        assert len({asset.name for asset in members["novel-class"]}) >= 2, category
    assert catalog("seen") == seen and catalog("novel-class") == novel_class
    assert sorted(a.variant for split in SPLITS for a in catalog(split)) == sorted(a.variant for a in assets)


def test_check_splits_names_each_broken_rule():
    assets = catalog()
    pear = next(asset for asset in assets if asset.split == "seen" and asset.name == "pear")
    novel = next(asset for asset in assets if asset.split == "novel-class")
    copy = dataclasses.replace(pear, variant="pear_copy", split="novel-instance")
    clash = dataclasses.replace(novel, nouns=(*novel.nouns, "apple"))
    unknown = dataclasses.replace(novel, name="pearl", split="novel-instance")
    for broken, message in ((copy, "has the colour, shape and size"), (clash, "'apple'"), (unknown, "no seen")):
        with pytest.raises(ValueError, match=message):
            check_splits([*assets, broken] if broken is copy else [broken if a is novel else a for a in assets])
    with pytest.raises(ValueError, match="novel-class names"):
        check_splits([a for a in assets if not (a.category == "fruit" and a.split == "novel-class")])
    seen = [a for a in assets if a.split == "seen"]
    more_seen = [dataclasses.replace(a, variant=f"{a.variant}_copy") for a in seen]
    with pytest.raises(ValueError, match="are novel"):
        check_splits(seen + more_seen + [a for a in assets if a.split != "seen"][: len(seen) // 3])


def test_catalog_rejects_an_unknown_split_and_has_a_version():
    with pytest.raises(ValueError, match="novel-instance"):
        catalog("unseen")
    version = catalog_version()
    assert len(version) == 12 and version == catalog_version()


def test_textures_load_with_their_texture_coordinates():
    assets = catalog()
    spec = _table_spec()
    for index, asset in enumerate(assets):
        add_object_body(spec.worldbody, asset, asset.variant, (0.3 * index, 0.0, 0.0))
    model = spec.compile()
    textured = 0
    for asset in assets:
        parts = [part for part in asset.visual_parts if part.texture is not None]
        assert parts, f"{asset.variant} has no textured part"
        for k, part in enumerate(asset.visual_parts):
            geom = model.geom(f"{asset.variant}/visual_{k}")
            material = int(geom.matid[0])
            texture = int(model.mat_texid[material, mujoco.mjtTextureRole.mjTEXROLE_RGB])
            mesh = int(geom.dataid[0])
            assert model.mat_reflectance[material] == 0.0
            if part.texture is None:
                assert texture == -1
                np.testing.assert_allclose(model.mat_rgba[material], part.rgba, atol=1e-6)
            else:
                textured += 1
                assert texture >= 0 and model.mesh_texcoordnum[mesh] > 0, f"{asset.variant} part {k}"
                np.testing.assert_allclose(model.mat_rgba[material], 1.0)  # the texture carries the colour
                # Geoms keep the default rgba, so MuJoCo shows the material's colour and texture.
                np.testing.assert_allclose(geom.rgba, (0.5, 0.5, 0.5, 1.0))
    assert textured == model.ntex


def test_dominant_colour_of_each_texture_is_its_colour_word():
    """The base colour fills most of every label and skin: the texture's median is near the part's rgba."""
    for asset in catalog():
        for part in asset.visual_parts:
            if part.texture is not None:
                image = cv2.cvtColor(cv2.imread(str(part.texture)), cv2.COLOR_BGR2RGB).reshape(-1, 3) / 255.0
                median = np.median(image, axis=0)
                assert np.abs(median - np.asarray(part.rgba[:3])).max() < 0.12, (asset.variant, median, part.rgba)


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


def test_split_sheets_cover_their_splits(tmp_path):
    paths = render_split_sheets(tmp_path / "sheet.png", image_size=64, columns=12)
    assert [path.name for path in paths] == [f"sheet_{split}.png" for split in SPLITS]
    for path, split in zip(paths, SPLITS, strict=True):
        image = cv2.imread(str(path))
        assert image is not None and image.shape[0] > -(-len(catalog(split)) // 12) * 64


def test_contact_sheet_shows_every_object(tmp_path):
    path = render_contact_sheet(tmp_path / "sheet.png", image_size=64, columns=9)
    image = cv2.imread(str(path))
    assert image is not None and image.shape[1] == 9 * 64
    tiles = len(catalog())
    assert image.shape[0] > -(-tiles // 9) * 64
    assert image.std() > 10  # not a blank page
