"""Robustness conditions: validation, per-seed determinism, each condition's effect."""

import json

import numpy as np
import pytest

import hifics_sim  # noqa: F401  (registers the env)
from hifics_sim.conditions import CONDITION_VALUES, NOMINAL, Conditions, draw_conditions, parse_assignments
from hifics_sim.env import HiFiCSGraspEnv
from hifics_sim.rendering import D455_BASELINE_M, d455_depth, luminance
from scenes import sample_scene

SMALL = (160, 120)
SEEDS = (0, 1, 2)
EVERYTHING = {
    "lighting": "dark",
    "background": "random",
    "depth_noise": "d455",
    "rgb_noise": "strong",
    "camera_jitter": "uncalibrated",
}
K = np.array([[433.0, 0.0, 319.5], [0.0, 433.0, 239.5], [0.0, 0.0, 1.0]])  # the 640x480 wrist camera


@pytest.fixture(scope="module")
def env():
    environment = HiFiCSGraspEnv(level=1, image_size=SMALL)
    yield environment
    environment.close()


def observe(env, seed, conditions=None):
    return env.reset(seed=seed, options={"conditions": conditions or {}})


def test_unknown_names_and_values_raise_listing_the_valid_ones(env):
    with pytest.raises(ValueError, match="valid conditions: lighting, background"):
        Conditions.from_mapping({"lightning": "dark"})
    with pytest.raises(ValueError, match="lighting must be one of default, bright, medium, dark, got 'dim'"):
        Conditions(lighting="dim")
    with pytest.raises(ValueError, match="clutter must be one of sparse, default, dense"):
        HiFiCSGraspEnv(level=1, image_size=SMALL, conditions={"clutter": "high"})
    with pytest.raises(ValueError, match="depth_noise must be one of none, d455"):
        env.reset(seed=0, options={"conditions": {"depth_noise": "kinect"}})
    with pytest.raises(ValueError, match="NAME=VALUE"):
        parse_assignments(["lighting:dark"])
    with pytest.raises(ValueError, match="clutter must be one of"):
        sample_scene(1, 0, world=env.world, clutter="medium")
    assert parse_assignments(["lighting=dark", "depth_noise = d455"]) == {"lighting": "dark", "depth_noise": "d455"}


def test_conditions_are_json_hashable_and_ordered():
    dark = Conditions.from_mapping({"lighting": "dark"})
    assert Conditions.from_mapping(json.loads(json.dumps(dark.as_dict()))) == dark
    assert len({dark, Conditions(lighting="dark"), NOMINAL}) == 2
    assert sorted([dark, NOMINAL]) == [dark, NOMINAL]  # "dark" < "default"
    assert dark.label == "lighting=dark" and NOMINAL.label == "nominal"
    assert NOMINAL.updated({"clutter": "dense"}).updated({"lighting": "dark"}) == Conditions(
        lighting="dark", clutter="dense"
    )


def test_defaults_render_as_without_conditions_and_nothing_leaks(env):
    reference, info = observe(env, 4)
    assert info["conditions"] == NOMINAL.as_dict()
    observe(env, 4, {**EVERYTHING, "background": "marble"})  # every look-changing condition at once
    explicit, _ = observe(env, 4, NOMINAL.as_dict())
    for key in ("rgb", "depth", "camera_pose", "intrinsics"):
        np.testing.assert_array_equal(explicit[key], reference[key])


def test_the_same_seed_gives_the_same_draw_and_images(env):
    first, info = observe(env, 5, EVERYTHING)
    observe(env, 6, EVERYTHING)
    second, info_again = observe(env, 5, EVERYTHING)
    for key in ("rgb", "depth", "camera_pose"):
        np.testing.assert_array_equal(first[key], second[key])
    assert info["condition_draw"] == info_again["condition_draw"]
    json.dumps(info["condition_draw"])
    assert draw_conditions(Conditions(**EVERYTHING), 5) != draw_conditions(Conditions(**EVERYTHING), 6)
    # Each condition draws from its own stream: the lighting does not depend on the background.
    assert (
        draw_conditions(Conditions(lighting="dark"), 5).lighting
        == draw_conditions(Conditions(**EVERYTHING), 5).lighting
    )


def test_lighting_bands_order_mean_luminance(env):
    factors = {value: [] for value in ("bright", "medium", "dark")}
    for seed in SEEDS:
        nominal = luminance(observe(env, seed)[0]["rgb"]).mean()
        for value in factors:
            factors[value].append(luminance(observe(env, seed, {"lighting": value})[0]["rgb"]).mean() / nominal)
    assert max(factors["dark"]) <= 0.4  # visibly dark, not a 10 % dimming
    assert 0.6 <= min(factors["medium"]) and max(factors["medium"]) <= 1.1
    assert min(factors["bright"]) >= 1.15


def test_every_background_changes_the_table_but_not_the_scene(env):
    nominal, info = observe(env, 7)
    table = info["target_mask"] == 0
    for value in CONDITION_VALUES["background"][1:]:
        obs, other = observe(env, 7, {"background": value})
        assert np.abs(obs["rgb"].astype(int) - nominal["rgb"]).sum(axis=2)[table].mean() > 10, value
        assert other["ladder"] == info["ladder"]
        np.testing.assert_allclose(obs["depth"], nominal["depth"], atol=1.1e-3)  # the 1 mm workspace mat is hidden
    draws = {draw_conditions(Conditions(background="random"), seed).background for seed in range(20)}
    assert len(draws) >= 4


def test_d455_noise_on_a_flat_plane_at_half_a_metre():
    plane = np.full((480, 640), 0.5, dtype=np.float32)
    noisy = d455_depth(plane, K, np.ones_like(plane), np.random.default_rng(0))
    assert (noisy > 0).mean() > 0.999  # a bright plane facing the camera returns everywhere
    # sigma = 0.005 m^-1 z^2 = 1.25 mm at 0.5 m (Intel's < 2 % at 4 m), plus 1 mm quantisation.
    assert noisy[noisy > 0].std() == pytest.approx(np.hypot(1.25e-3, 1e-3 / np.sqrt(12)), rel=0.05)
    np.testing.assert_allclose(noisy * 1000, np.round(noisy * 1000), atol=1e-3)
    far = d455_depth(np.full_like(plane, 1.0), K, np.ones_like(plane), np.random.default_rng(0))
    assert far[far > 0].std() == pytest.approx(np.hypot(5e-3, 1e-3 / np.sqrt(12)), rel=0.05)  # grows with z^2
    assert not d455_depth(plane, K, np.zeros_like(plane), np.random.default_rng(0)).any()  # dark: no returns
    np.testing.assert_array_equal(
        noisy, d455_depth(plane, K, np.ones_like(plane), np.random.default_rng(0))
    )  # deterministic per seed


def test_d455_holes_at_depth_edges_and_the_occlusion_shadow_on_the_left():
    depth = np.full((480, 640), 0.52, dtype=np.float32)
    depth[200:280, 300:380] = 0.40  # a box top 12 cm above the table
    noisy = d455_depth(depth, K, np.ones_like(depth), np.random.default_rng(1))
    shadow = K[0, 0] * D455_BASELINE_M * (1 / 0.40 - 1 / 0.52)  # ~24 px: the right imager's blind band
    rows = slice(210, 270)
    assert not noisy[rows, 300 - int(shadow) + 1 : 300].any()
    assert (noisy[rows, 300 - int(shadow) - 10 : 300 - int(shadow) - 2] > 0).all()
    assert (noisy[rows, 383:400] > 0).all()  # right of the box: seen by both imagers
    assert (noisy[rows, 302:378] > 0).mean() > 0.99  # the box top itself returns
    assert (noisy[199:201, 310:370] == 0).mean() > 0.3  # edge pixels drop out


def test_depth_noise_in_the_env_keeps_the_target_visible(env):
    nominal, info = observe(env, 8)
    obs, _ = observe(env, 8, {"depth_noise": "d455"})
    target = info["target_mask"].astype(bool)
    valid = obs["depth"] > 0
    assert 0.02 < 1 - valid.mean() < 0.4
    assert valid[target].mean() > 0.5  # at 160x120 a third of a small target's pixels are edge pixels
    np.testing.assert_array_equal(obs["rgb"], nominal["rgb"])


def test_rgb_noise_adds_noise_and_exposure(env):
    nominal = observe(env, 9)[0]["rgb"].astype(float)
    mild = observe(env, 9, {"rgb_noise": "mild"})[0]["rgb"].astype(float)
    strong = observe(env, 9, {"rgb_noise": "strong"})[0]["rgb"].astype(float)
    assert 0 < np.abs(mild - nominal).mean() < np.abs(strong - nominal).mean()


def test_camera_jitter_moves_the_image_and_reports_per_calibration(env):
    nominal, _ = observe(env, 10)
    calibrated, info = observe(env, 10, {"camera_jitter": "calibrated"})
    uncalibrated, _ = observe(env, 10, {"camera_jitter": "uncalibrated"})
    np.testing.assert_array_equal(calibrated["rgb"], uncalibrated["rgb"])
    assert np.abs(calibrated["depth"] - nominal["depth"]).mean() > 1e-3
    np.testing.assert_allclose(uncalibrated["camera_pose"], nominal["camera_pose"], atol=1e-9)
    offset = np.array(info["condition_draw"]["camera_offset"])
    np.testing.assert_allclose(calibrated["camera_pose"], nominal["camera_pose"] @ offset, atol=1e-9)
    assert 0.0 < np.abs(offset[:3, 3]).max() <= 0.02
    angle = np.degrees(np.arccos((np.trace(offset[:3, :3]) - 1) / 2))
    assert 0.0 < angle <= 3.0 * np.sqrt(3)


def test_clutter_sets_how_close_objects_stand(env):
    def nearest_neighbour(clutter):
        distances = []
        for seed in SEEDS:
            scene = sample_scene(2, seed, world=env.world, clutter=clutter)
            xy = np.array([obj.position[:2] for obj in scene.objects])
            pairwise = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.diag(np.full(len(xy), np.inf))
            distances.append(pairwise.min(axis=1).mean())
        return np.mean(distances)

    dense, default, sparse = (nearest_neighbour(clutter) for clutter in ("dense", "default", "sparse"))
    assert dense < 0.9 * default and default < sparse  # level 2 often falls back from the widest gaps
    obs, info = observe(env, 11, {"clutter": "dense"})
    assert info["conditions"]["clutter"] == "dense" and info["target_mask"].any()
