"""Asset packs: a pack made of trimesh primitives loads, is prepared once, and bad packs say what is wrong."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from assets.packs import PackError, load_pack, pack_paths, scene_objects

BRICK = {
    "id": "brick",
    "mesh": "brick.stl",
    "name": "brick",
    "category": "hardware",
    "color": "red",
    "shape": "rectangular",
    "nouns": ["brick", "toy brick"],
    "split": "novel-class",
    "mass_kg": 0.2,
    "rgba": [0.8, 0.1, 0.1, 1.0],
}
TIN = {
    "id": "tin",
    "mesh": "tin.obj",
    "name": "tin",
    "category": "food container",
    "color": "gray",
    "shape": "cylindrical",
    "nouns": ["tin", "tin can"],
    "split": "novel-class",
    "density_kg_m3": 400.0,
    "size_cm": 12.0,
}


def write_pack(folder: Path, objects: list[dict], name: str = "prims") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box((0.05, 0.04, 0.10)).export(folder / "brick.stl")
    # In millimetres, as many scans are: size_cm scales it.
    trimesh.creation.cylinder(radius=30.0, height=120.0, sections=32).export(folder / "tin.obj")
    pack = {"name": name, "license": "CC0-1.0", "attribution": "made by the test", "objects": objects}
    (folder / "pack.json").write_text(json.dumps(pack))
    return folder


@pytest.fixture()
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_a_pack_of_primitives_loads_prepared_once(tmp_path: Path, cache: Path) -> None:
    pack = load_pack(write_pack(tmp_path / "pack", [BRICK, TIN]))
    assert pack.name == "prims" and pack.license == "CC0-1.0" and len(pack.content_hash) == 12
    brick, tin = pack.objects
    assert brick.variant == "prims_brick" and brick.size_cm == (5.0, 4.0, 10.0) and brick.mass_kg == 0.2
    assert brick.category_nouns[0] == "hardware" and brick.split == "novel-class"
    assert tin.size_cm == pytest.approx((6.0, 6.0, 12.0), abs=0.05)
    assert tin.mass_kg == pytest.approx(400.0 * np.pi * 0.03**2 * 0.12, rel=0.02)  # density x volume
    for asset in pack.objects:
        hull = trimesh.load(asset.collision_meshes[0], force="mesh")
        assert hull.bounds[0][2] == pytest.approx(0.0, abs=1e-4)  # resting face at z = 0, as the catalog's
        assert np.allclose(hull.bounds[:, :2].sum(axis=0), 0.0, atol=1e-4)  # centred
    prepared = sorted(p.name for p in (cache / "hifics_sim" / "packs").iterdir() if p.is_dir())
    assert len(prepared) == 2
    stamps = [p.stat().st_mtime_ns for p in (cache / "hifics_sim" / "packs").rglob("prepared.json")]
    again = load_pack(tmp_path / "pack")
    assert again == pack  # from the cache, unchanged
    assert stamps == [p.stat().st_mtime_ns for p in (cache / "hifics_sim" / "packs").rglob("prepared.json")]


def test_pack_objects_join_the_catalog_and_the_split_rules(tmp_path: Path, cache: Path, monkeypatch) -> None:
    folder = write_pack(tmp_path / "pack", [BRICK])
    assets, packs = scene_objects([folder])
    assert assets[-1].variant == "prims_brick" and [p.name for p in packs] == ["prims"]
    monkeypatch.setenv("HIFICS_OBJECT_PACKS", os.pathsep.join([str(folder)]))
    assert pack_paths() == [folder.resolve()]
    # a "novel-class" object must not carry a seen name
    clash = write_pack(tmp_path / "clash", [{**BRICK, "name": "apple", "nouns": ["apple"]}], name="clash")
    with pytest.raises(PackError, match=r"novel class 'clash_brick': \['apple'\] already name seen objects"):
        scene_objects([clash])


def open_box(folder: Path) -> None:
    box = trimesh.creation.box((0.05, 0.04, 0.10))
    trimesh.Trimesh(box.vertices, box.faces[:-2]).export(folder / "brick.stl")


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda r: {**r, "category": "vegetable"}, r"object 'brick': field 'category': 'vegetable' is not one of"),
        (lambda r: {**r, "mesh": "nowhere.obj"}, r"object 'brick': field 'mesh': .*nowhere.obj does not exist"),
        (lambda r: {**r, "mesh": "brick.fbx"}, r"object 'brick': field 'mesh': 'brick.fbx' must be one of"),
        (lambda r: {**r, "split": "unseen"}, r"object 'brick': field 'split': 'unseen' is not one of"),
        (lambda r: {**r, "density_kg_m3": 500}, r"object 'brick': field 'mass_kg': give exactly one of"),
        (lambda r: {**r, "nouns": ["block"]}, r"object 'brick': field 'nouns': must start with the name 'brick'"),
        (lambda r: {**r, "colour": "red"}, r"object 'brick': missing fields \[\], unknown fields \['colour'\]"),
        (lambda r: {k: v for k, v in r.items() if k != "split"}, r"object 'brick': missing fields \['split'\]"),
        (lambda r: {**r, "size_cm": 40.0}, r"object 'brick': field 'mesh': extents .* each must be in"),
        (lambda r: {**r, "scale": 2.0}, r"object 'brick': field 'mesh': 8.0 cm across at its narrowest.*oversized"),
    ],
)
def test_malformed_packs_name_the_object_and_the_field(tmp_path: Path, cache: Path, change, match) -> None:
    folder = write_pack(tmp_path / "pack", [change(dict(BRICK))])
    with pytest.raises(PackError, match=match):
        load_pack(folder)


def test_a_mesh_that_is_not_closed_is_refused(tmp_path: Path, cache: Path) -> None:
    folder = write_pack(tmp_path / "pack", [BRICK])
    open_box(folder)
    with pytest.raises(PackError, match=r"object 'brick': field 'mesh': brick.stl is not a closed.*\(watertight\)"):
        load_pack(folder)


def test_pack_level_errors(tmp_path: Path, cache: Path) -> None:
    with pytest.raises(PackError, match="has no pack.json"):
        load_pack(tmp_path)
    folder = write_pack(tmp_path / "pack", [BRICK, BRICK])
    with pytest.raises(PackError, match=r"object ids must be unique, repeated: \['brick'\]"):
        load_pack(folder)
    (folder / "pack.json").write_text(json.dumps({"name": "x y", "license": "MIT", "attribution": "a", "objects": []}))
    with pytest.raises(PackError, match="field 'name' must be letters"):
        load_pack(folder)


def test_an_env_with_a_pack_grasps_one_of_its_objects(tmp_path: Path, cache: Path) -> None:
    from grounding import load_grounder
    from hifics_sim.agent import RGSAgent
    from hifics_sim.env import HiFiCSGraspEnv

    folder = write_pack(tmp_path / "pack", [{**BRICK, "split": "seen", "name": "toy brick", "nouns": ["toy brick"]}])
    env = HiFiCSGraspEnv(level=1, image_size=(160, 120), object_packs=[folder])
    try:
        assert [pack.name for pack in env.object_packs] == ["prims"]
        # Seen hardware at level 1: the brick is one of 11 candidates; find a seed whose target it is.
        for seed in range(60):
            obs, info = env.reset(seed=seed, options={"target_category": "hardware"})
            if info["target_variant"] == "prims_brick":
                break
        else:
            pytest.fail("no level-1 hardware scene of 60 had the pack's brick as its target")
        assert "toy brick" in obs["query"] or "hardware" in obs["query"] or "device" in obs["query"]
        agent, done = RGSAgent(load_grounder("oracle")), False
        while not done:
            obs, _, done, _, info = env.step(agent.act(obs, info))
        assert info["ga"] == 100.0, info["failure"]
    finally:
        env.close()


def test_a_benchmark_config_pins_its_packs(tmp_path: Path, cache: Path) -> None:
    from hifics_sim.bench.cli import build_parser, config_from_args
    from hifics_sim.bench.runner import prepare_output

    folder = write_pack(tmp_path / "pack", [BRICK])
    args = build_parser().parse_args(["--object-pack", str(folder), "--objects", "novel-class", "--out", "x"])
    config = config_from_args(args, ("oracle",))
    assert config.object_packs == ((str(folder.resolve()), load_pack(folder).content_hash),)
    out = tmp_path / "run"
    prepare_output(out, config, resume=False)
    assert json.loads((out / "config.json").read_text())["object_packs"] == [list(config.object_packs[0])]
    # the pack changes: a resumed run would meet other objects, so it is refused, naming the key
    write_pack(folder, [{**BRICK, "mass_kg": 0.3}])
    changed = config_from_args(args, ("oracle",))
    with pytest.raises(ValueError, match=r"different config \(object_packs: "):
        prepare_output(out, changed, resume=True)


@pytest.mark.slow
def test_the_robosuite_pack_fetches_prepares_and_is_grasped(tmp_path: Path, cache: Path) -> None:
    from assets.robosuite_pack import fetch_robosuite_pack
    from grounding import load_grounder
    from hifics_sim.agent import RGSAgent
    from hifics_sim.env import HiFiCSGraspEnv

    folder = fetch_robosuite_pack(tmp_path / "robosuite")  # $HIFICS_ROBOSUITE_WHEEL or a 157 MB download
    assert (folder / "LICENSE").read_text().startswith("MIT License")
    pack = load_pack(folder)
    assert {a.variant: a.split for a in pack.objects} == {
        "robosuite_can": "novel-class",
        "robosuite_lemon": "novel-instance",
        "robosuite_milk": "novel-class",
        "robosuite_cereal": "novel-class",
    }
    env = HiFiCSGraspEnv(level=1, image_size=(320, 240), object_packs=[folder])
    try:
        grasped = {}
        for seed in range(40):
            obs, info = env.reset(seed=seed, options={"target_category": "soda can", "objects": "novel-class"})
            if info["target_variant"] != "robosuite_can":
                continue
            agent, done = RGSAgent(load_grounder("oracle")), False
            while not done:
                obs, _, done, _, info = env.step(agent.act(obs, info))
            grasped[seed] = info["ga"]
            if len(grasped) == 2:
                break
        assert grasped and max(grasped.values()) == 100.0, grasped
    finally:
        env.close()


def outside_box(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box((0.05, 0.04, 0.10)).export(path)
    return path


CLIMBS_OUT = [("mesh", "../outside.stl"), ("mesh", "meshes/../../outside.stl"), ("texture", "../outside.png")]


@pytest.mark.parametrize(("field", "given"), CLIMBS_OUT)
def test_a_path_that_climbs_out_of_the_pack_is_refused(tmp_path: Path, cache: Path, field: str, given: str) -> None:
    outside_box(tmp_path / "outside.stl")
    Image.new("RGB", (8, 8)).save(tmp_path / "outside.png")
    folder = write_pack(tmp_path / "pack", [{**BRICK, field: given}])
    (folder / "meshes").mkdir()  # so that the path, followed, reaches the file
    with pytest.raises(PackError, match=rf"object 'brick': field '{field}': .* outside the pack folder.*must stay"):
        load_pack(folder)


def test_an_absolute_mesh_path_is_refused(tmp_path: Path, cache: Path) -> None:
    outside = outside_box(tmp_path / "outside.stl")
    folder = write_pack(tmp_path / "pack", [{**BRICK, "mesh": str(outside)}])
    with pytest.raises(PackError, match=r"object 'brick': field 'mesh': .* is an absolute path; paths must be"):
        load_pack(folder)


def test_a_symlinked_mesh_that_leads_out_of_the_pack_is_refused(tmp_path: Path, cache: Path) -> None:
    folder = write_pack(tmp_path / "pack", [{**BRICK, "mesh": "linked.stl"}])
    (folder / "linked.stl").symlink_to(outside_box(tmp_path / "outside.stl"))
    with pytest.raises(PackError, match=r"object 'brick': field 'mesh': 'linked.stl' leads to .*outside.stl, outside"):
        load_pack(folder)


def test_a_symlinked_folder_that_leads_out_of_the_pack_is_refused(tmp_path: Path, cache: Path) -> None:
    outside_box(tmp_path / "elsewhere" / "brick.stl")
    folder = write_pack(tmp_path / "pack", [{**BRICK, "mesh": "meshes/brick.stl"}])
    (folder / "meshes").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    with pytest.raises(PackError, match=r"field 'mesh': 'meshes/brick.stl' leads to .*elsewhere.*, outside the pack"):
        load_pack(folder)


@pytest.mark.parametrize(
    ("write", "match"),
    [
        (lambda path: path.write_text("not an image\n"), r"'skin.png' could not be read as an image"),
        (lambda path: Image.new("RGB", (8, 8)).save(path, format="GIF"), r"'skin.png' is a GIF image"),
    ],
)
def test_a_texture_that_is_not_a_png_or_jpeg_is_refused(tmp_path: Path, cache: Path, write, match) -> None:
    folder = write_pack(tmp_path / "pack", [{**BRICK, "texture": "skin.png"}])
    write(folder / "skin.png")
    with pytest.raises(PackError, match=rf"object 'brick': field 'texture': {match}.*; give a PNG or JPEG image"):
        load_pack(folder)


def test_a_jpeg_texture_is_prepared_as_a_png(tmp_path: Path, cache: Path) -> None:
    folder = write_pack(tmp_path / "pack", [{**BRICK, "texture": "skin.jpg"}])
    Image.new("RGB", (16, 16), (200, 40, 40)).save(folder / "skin.jpg", format="JPEG")
    (brick,) = load_pack(folder).objects
    with Image.open(brick.visual_parts[0].texture) as prepared:
        assert prepared.format == "PNG" and prepared.size == (16, 16)
        assert np.allclose(np.asarray(prepared)[8, 8], (200, 40, 40), atol=8)


def test_a_mesh_over_the_face_limit_is_refused(tmp_path: Path, cache: Path, monkeypatch) -> None:
    monkeypatch.setattr("assets.packs.MAX_MESH_FACES", 10)  # the brick has 12
    folder = write_pack(tmp_path / "pack", [BRICK])
    with pytest.raises(PackError, match=r"field 'mesh': brick.stl has 12 faces, more than the limit of 10.*decimate"):
        load_pack(folder)


@pytest.mark.parametrize(
    ("mesh", "content"),
    [
        ("brick.stl", b""),
        ("brick.stl", b"solid? no\x00\xff\x13 garbage\n" * 20),
        ("brick.obj", b"not an obj\n"),
        ("brick.ply", b"not a ply\n"),
        ("brick.glb", b""),
    ],
)
def test_an_empty_or_garbage_mesh_says_it_could_not_be_read(tmp_path: Path, cache: Path, mesh, content) -> None:
    folder = write_pack(tmp_path / "pack", [{**BRICK, "mesh": mesh}])
    (folder / mesh).write_bytes(content)
    suffix = Path(mesh).suffix
    with pytest.raises(PackError, match=rf"object 'brick': field 'mesh': {mesh} could not be read as a \{suffix} mesh"):
        load_pack(folder)


@pytest.mark.parametrize(
    ("name", "damage"),
    [
        ("collision_0.obj", lambda data: data[: len(data) // 2]),  # an interrupted copy
        ("visual_0.obj", lambda data: b"\x00\xff garbage" * 10),
        ("prepared.json", lambda data: data[:-5]),
    ],
)
def test_a_damaged_cache_entry_is_prepared_again(tmp_path: Path, cache: Path, name: str, damage) -> None:
    pack = load_pack(write_pack(tmp_path / "pack", [BRICK]))
    (entry,) = [p for p in (cache / "hifics_sim" / "packs").iterdir() if p.is_dir()]
    intact = {p.name: p.read_bytes() for p in entry.iterdir()}
    (entry / name).write_bytes(damage(intact[name]))
    assert load_pack(tmp_path / "pack") == pack
    assert {p.name: p.read_bytes() for p in entry.iterdir()} == intact
