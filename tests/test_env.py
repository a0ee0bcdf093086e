"""HiFiCS-Grasp-v0: registration, spaces, protocol and scoring, validation, determinism."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hifics_sim  # noqa: F401  (registers the env)
from grounding import load_grounder
from hifics_sim.agent import RGSAgent
from hifics_sim.env import NO_GRASP, HiFiCSGraspEnv
from scenes.language import FRAMES, frame_of

SMALL = (160, 120)


@pytest.fixture(scope="module")
def env():
    environment = HiFiCSGraspEnv(level=2, image_size=SMALL)
    yield environment
    environment.close()


def ground_action(mask):
    return {"mask": np.asarray(mask, dtype=np.uint8), "grasp": NO_GRASP.copy()}


def test_registered_ids_make_the_env():
    for env_id in ("HiFiCS-Grasp-v0", "hifics_sim:HiFiCS-Grasp-v0"):
        environment = gym.make(env_id, level=1, image_size=SMALL)
        assert isinstance(environment.unwrapped, HiFiCSGraspEnv)
        environment.close()


def test_check_env_passes():
    environment = HiFiCSGraspEnv(level=1, image_size=SMALL)
    check_env(environment, skip_render_check=True)
    environment.close()


def test_observation_matches_space_and_docs(env):
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert obs["rgb"].shape == (120, 160, 3) and obs["depth"].dtype == np.float32
    assert obs["phase"] == 0 and obs["round"] == 0
    assert obs["query"] == info["ladder"][0]["text"]
    assert info["target_mask"].shape == (120, 160) and info["target_mask"].any()
    assert info["level"] == 2 and info["seed"] == 1
    assert info["sa"] is None and info["ga"] is None


def test_minimal_query_grounded_gives_sa_100(env):
    obs, info = env.reset(seed=2)
    obs, reward, terminated, truncated, info = env.step(ground_action(info["target_mask"]))
    assert info["sa"] == 100.0 and reward == pytest.approx(1.0)
    assert obs["phase"] == 1 and not terminated
    assert info["iou"] == [1.0]


def test_each_extra_attribute_costs_25_and_exhaustion_gives_0(env):
    obs, info = env.reset(seed=3)
    ladder = info["ladder"]
    assert len(ladder) >= 2
    empty = np.zeros_like(info["target_mask"])
    obs, _, _, _, info = env.step(ground_action(empty))
    assert obs["phase"] == 0 and obs["round"] == 1 and obs["query"] == ladder[1]["text"]
    obs, reward, _, _, info = env.step(ground_action(info["target_mask"]))
    assert info["sa"] == 75.0 and obs["phase"] == 1
    # the grasp phase shows the query that grounded the top view
    assert obs["query"] == ladder[1]["text"]

    obs, info = env.reset(seed=3)
    for _ in range(len(ladder)):
        obs, reward, _, _, info = env.step(ground_action(empty))
    assert info["sa"] == 0.0 and obs["phase"] == 1 and reward == 0.0


def test_oracle_episode_grasps_and_terminates(env):
    agent = RGSAgent(load_grounder("oracle"))
    obs, info = env.reset(seed=0)
    terminated = False
    steps = 0
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))
        steps += 1
    assert steps == 2
    assert info["ga"] in (0.0, 100.0)
    assert (info["ga"] == 100.0) == (info["failure"] is None)
    with pytest.raises(RuntimeError, match="terminated"):
        env.step(agent.act(obs, info))


def test_no_grasp_is_a_no_grasp_failure(env):
    obs, info = env.reset(seed=4)
    env.step(ground_action(info["target_mask"]))
    obs, reward, terminated, _, info = env.step(ground_action(np.zeros_like(info["target_mask"])))
    assert terminated and info["ga"] == 0.0 and info["failure"] == "no_grasp"


class EmptyMaskGrounder:
    """Grounds nothing: the planner gets no target points."""

    def predict(self, rgb, query, depth=None, camera=None):
        return np.zeros(rgb.shape[:2], dtype=bool)


def test_the_agent_says_why_it_proposed_no_grasp(env):
    agent = RGSAgent(EmptyMaskGrounder())
    obs, info = env.reset(seed=4)
    done = False
    while not done:
        obs, _, done, _, info = env.step(agent.act(obs, info))
    assert info["failure"] == "no_grasp" and agent.last_plan.failure == "no_points"
    assert agent.failure(info) == "no_points"


def test_same_seed_same_observation_and_info():
    first = HiFiCSGraspEnv(level=3, image_size=SMALL)
    second = HiFiCSGraspEnv(level=3, image_size=SMALL)
    try:
        obs_a, info_a = first.reset(seed=11)
        first.reset(seed=5)  # state from a previous episode must not leak
        obs_a2, info_a2 = first.reset(seed=11)
        obs_b, info_b = second.reset(seed=11)
        for obs in (obs_a2, obs_b):
            for key in ("rgb", "depth", "intrinsics", "camera_pose"):
                np.testing.assert_array_equal(obs_a[key], obs[key])
            assert obs["query"] == obs_a["query"]
        for info in (info_a2, info_b):
            assert info["ladder"] == info_a["ladder"]
            np.testing.assert_array_equal(info["target_mask"], info_a["target_mask"])
    finally:
        first.close()
        second.close()


@pytest.mark.parametrize(
    "action, match",
    [
        ("not a dict", "must be a dict"),
        ({"mask": np.zeros((120, 160), np.uint8)}, "missing"),
        ({"mask": np.zeros((120, 161), np.uint8), "grasp": NO_GRASP}, r"mask'\] must have shape"),
        ({"mask": np.full((120, 160), 2, np.uint8), "grasp": NO_GRASP}, "0 or 1"),
        ({"mask": np.zeros((120, 160), np.uint8), "grasp": np.zeros(7, np.float32)}, r"shape \(8,\)"),
        (
            {"mask": np.zeros((120, 160), np.uint8), "grasp": np.array([np.nan, 0, 0.1, 1, 0, 0, 0, 0.05])},
            "x must be finite",
        ),
        ({"mask": np.zeros((120, 160), np.uint8), "grasp": np.array([0.5, 0, 0.1, 1, 0, 0, 0, 0.09])}, "width"),
        ({"mask": np.zeros((120, 160), np.uint8), "grasp": np.array([1.5, 0, 0.1, 1, 0, 0, 0, 0.05])}, "field x"),
        (
            {"mask": np.zeros((120, 160), np.uint8), "grasp": np.array([0.5, 0, 0, 1, 0, 0, 0, 0], dtype=np.int64)},
            "float",
        ),
    ],
)
def test_malformed_actions_raise_value_error(env, action, match):
    env.reset(seed=6)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def full(value, dtype):
    return np.full((120, 160), value, dtype=dtype)


@pytest.mark.parametrize(
    "mask, match",
    [
        (full(np.nan, np.float32), r"action\['mask'\] \(float32\) holds 19200 NaN and 0 inf of 19200 values"),
        (full(np.inf, np.float64), "holds 0 NaN and 19200 inf"),
        (full(0.5, np.float32), r"strictly between 0 and 1 \(min 0.5, max 0.5\).*the grounder must threshold it"),
        (full(2, np.int64), r"action\['mask'\] values must be 0 or 1, got min 2, max 2"),
        (full(0, object), "must be a bool, integer or float array holding only 0 and 1, got dtype object"),
        (full("1", str), "got dtype <U1"),
        (full(1, np.complex64), "got dtype complex64"),
    ],
    ids=["nan", "inf", "probability", "two", "object", "str", "complex"],
)
def test_non_binary_masks_raise_value_error(env, mask, match):
    env.reset(seed=6)
    with pytest.raises(ValueError, match=match):
        env.step({"mask": mask, "grasp": NO_GRASP.copy()})


@pytest.mark.parametrize("dtype", [bool, np.uint8, np.int64, np.float32, np.float64])
def test_binary_masks_of_any_numeric_dtype_are_accepted(env, dtype):
    obs, info = env.reset(seed=2)
    obs, reward, _, _, info = env.step({"mask": info["target_mask"].astype(dtype), "grasp": NO_GRASP.copy()})
    assert info["iou"] == [1.0] and info["sa"] == 100.0


class _NaNGrounder:
    def predict(self, rgb, query, depth=None, camera=None):
        return np.full(rgb.shape[:2], np.nan)


def test_agent_rejects_a_non_binary_mask_naming_the_grounder(env):
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"mask returned by _NaNGrounder.predict \(float64\) holds 19200 NaN"):
        RGSAgent(_NaNGrounder()).act(obs, info)


def test_impossible_grasps_are_failed_attempts(env):
    obs, info = env.reset(seed=7)
    env.step(ground_action(info["target_mask"]))
    # far corner of the action box, hand pointing up: not reachable
    unreachable = np.array([0.81, 0.40, 0.0, 0.0, 0.0, 0.0, 1.0, 0.08], dtype=np.float32)
    _, _, terminated, _, info = env.step({"mask": np.zeros((120, 160), np.uint8), "grasp": unreachable})
    assert terminated and info["ga"] == 0.0 and info["failure"] in ("unreachable", "collision")

    obs, info = env.reset(seed=7)
    env.step(ground_action(info["target_mask"]))
    # straight down into the table
    into_table = np.array([0.45, 0.0, -0.02, 0.0, 1.0, 0.0, 0.0, 0.08], dtype=np.float32)
    _, _, terminated, _, info = env.step({"mask": np.zeros((120, 160), np.uint8), "grasp": into_table})
    assert terminated and info["ga"] == 0.0 and info["failure"] in ("collision", "unreachable")


def test_random_actions_never_crash():
    environment = HiFiCSGraspEnv(level=1, image_size=SMALL)
    environment.action_space.seed(0)
    environment.reset(seed=0)
    for _ in range(50):
        _, _, terminated, _, _ = environment.step(environment.action_space.sample())
        if terminated:
            environment.reset()
    environment.close()


def test_five_views():
    environment = HiFiCSGraspEnv(level=1, views=5, image_size=SMALL)
    try:
        obs, info = environment.reset(seed=0)
        assert environment.observation_space.contains(obs)
        assert obs["rgb"].shape == (5, 120, 160, 3) and obs["camera_pose"].shape == (5, 4, 4)
        assert info["target_mask"].shape == (5, 120, 160) and all(m.any() for m in info["target_mask"])
        # five distinct viewpoints; the oblique ones are tilted away from straight down
        positions = obs["camera_pose"][:, :3, 3]
        assert len({tuple(np.round(p, 3)) for p in positions}) == 5
        assert all(obs["camera_pose"][v, 2, 2] > -0.95 for v in range(1, 5))
        masks = info["target_mask"].copy()
        masks[3] = False  # one view wrong in every round
        ladder_length = len(info["ladder"])
        for _ in range(ladder_length):
            obs, _, _, _, info = environment.step({"mask": masks.astype(np.uint8), "grasp": NO_GRASP.copy()})
            if obs["phase"] == 1:
                break
        assert info["sa"] == pytest.approx(4 * 100.0 / 5)
    finally:
        environment.close()


def test_render_returns_overview_image():
    environment = HiFiCSGraspEnv(level=1, image_size=SMALL, render_mode="rgb_array")
    environment.reset(seed=0)
    frame = environment.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 5
    environment.close()


def test_async_vector_env():
    envs = gym.make_vec(
        "HiFiCS-Grasp-v0",
        num_envs=2,
        vectorization_mode="async",
        vector_kwargs={"context": "spawn"},
        level=1,
        image_size=SMALL,
    )
    try:
        obs, info = envs.reset(seed=[0, 1])
        assert obs["rgb"].shape == (2, 120, 160, 3)
        assert not np.array_equal(obs["rgb"][0], obs["rgb"][1])
        masks = np.stack([info["target_mask"][0], info["target_mask"][1]]).astype(np.uint8)
        grasps = np.stack([NO_GRASP, NO_GRASP])
        obs, reward, terminated, truncated, info = envs.step({"mask": masks, "grasp": grasps})
        np.testing.assert_allclose(reward, [1.0, 1.0])
    finally:
        envs.close()


def test_bad_constructor_and_reset_arguments():
    with pytest.raises(ValueError, match="level"):
        HiFiCSGraspEnv(level=4)
    with pytest.raises(ValueError, match="views"):
        HiFiCSGraspEnv(views=3)
    with pytest.raises(ValueError, match="image_size"):
        HiFiCSGraspEnv(image_size=(10, 10))
    with pytest.raises(ValueError, match=r"objects must be one of \('seen', 'novel-instance', 'novel-class'\)"):
        HiFiCSGraspEnv(objects="novel")


def test_bad_reset_options(env):
    with pytest.raises(ValueError, match="level"):
        env.reset(seed=0, options={"level": 7})
    with pytest.raises(ValueError, match="target_category"):
        env.reset(seed=0, options={"target_category": "vegetable"})
    with pytest.raises(ValueError, match=r"options\['objects'\] must be one of"):
        env.reset(seed=0, options={"objects": "unseen"})
    with pytest.raises(ValueError, match=r"unknown reset options \['levels'\]; known: 'level', 'target_category'"):
        env.reset(seed=0, options={"levels": 1})
    with pytest.raises(ValueError, match=r"options\['phrasing'\] must be one of \('seen', 'novel'\), got 'odd'"):
        env.reset(seed=0, options={"phrasing": "odd"})
    with pytest.raises(ValueError, match=r"options\['target'\] must be one of \('present', 'absent'\)"):
        env.reset(seed=0, options={"target": "missing"})
    obs, info = env.reset(seed=0, options={"level": 1, "target_category": "spray bottle"})
    assert info["level"] == 1 and info["target_category"] == "spray bottle"


@pytest.mark.parametrize("options", ["x", ["level", 1], 0])
def test_reset_options_that_are_not_a_dict_raise_type_error(env, options):
    known = "'level', 'target_category', 'objects', 'conditions', 'phrasing', 'target'"
    message = rf"must be a dict \(or None\), got {type(options).__name__}; accepted keys: {known}"
    with pytest.raises(TypeError, match=message):
        env.reset(seed=0, options=options)


def test_a_closed_env_says_so():
    environment = HiFiCSGraspEnv(level=1, image_size=SMALL, render_mode="rgb_array")
    obs, info = environment.reset(seed=0)
    environment.close()
    environment.close()  # closing twice is harmless
    for call in (environment.reset, environment.render, lambda: environment.step(ground_action(info["target_mask"]))):
        with pytest.raises(RuntimeError, match=r"\(\) on a closed HiFiCSGraspEnv: .*make a new env"):
            call()


def test_object_split_of_the_target():
    environment = gym.make("HiFiCS-Grasp-v0", level=2, image_size=SMALL, objects="novel-class")
    try:
        _, info = environment.reset(seed=3)
        assert info["target_split"] == "novel-class"
        _, info = environment.reset(seed=3, options={"objects": "novel-instance", "target_category": "hardware"})
        assert info["target_split"] == "novel-instance" and info["target_category"] == "hardware"
        _, info = environment.reset(seed=3, options={"objects": "seen"})
        assert info["target_split"] == "seen"
    finally:
        environment.close()


@pytest.mark.slow
def test_resets_do_not_leak_memory():
    import resource

    def rss_mb():
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmRSS"):
                    return int(line.split()[1]) / 1024
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    environment = HiFiCSGraspEnv(level=1, image_size=SMALL, render_mode="rgb_array")
    for seed in range(20):
        environment.reset(seed=seed)
    environment.render()
    before = rss_mb()
    for seed in range(200):
        environment.reset(seed=seed)
    grown = rss_mb() - before
    renderer = environment.world.renderer
    environment.close()
    # close() frees the GL contexts (wrist and overview renderers) and drops the world
    assert renderer._renderer is None and environment._overview is None and environment.world is None
    assert grown < 50, f"RSS grew {grown:.1f} MB over 200 resets"


def test_novel_phrasing_words_the_same_scene_anew(env):
    obs, info = env.reset(seed=4)
    novel_obs, novel = env.reset(seed=4, options={"phrasing": "novel"})
    assert (info["phrasing"], novel["phrasing"]) == ("seen", "novel") and info["position_frame"] == "robot"
    assert np.array_equal(obs["rgb"], novel_obs["rgb"]) and novel["target_variant"] == info["target_variant"]
    assert [q["attributes"] for q in novel["ladder"]] == [q["attributes"] for q in info["ladder"]]
    assert frame_of(novel_obs["query"]) in FRAMES["novel"] and frame_of(obs["query"]) in FRAMES["seen"]
    with pytest.raises(ValueError, match="phrasing must be one of"):
        HiFiCSGraspEnv(phrasing="odd")


def test_absent_target_empty_mask_ends_the_episode(env):
    obs, info = env.reset(seed=5, options={"target": "absent"})
    assert info["target_present"] is False and not info["target_mask"].any() and len(info["ladder"]) == 1
    assert info["no_target_correct"] is None
    obs, reward, terminated, _, info = env.step(ground_action(info["target_mask"]))
    assert terminated and reward == 1.0 and info["no_target_correct"] is True and info["false_grasp"] is False
    assert info["sa"] is None and info["ga"] is None and info["failure"] is None


def test_absent_target_any_mask_is_wrong_and_the_grasp_runs(env):
    obs, info = env.reset(seed=5, options={"target": "absent"})
    full = np.ones_like(info["target_mask"])
    obs, reward, terminated, _, info = env.step(ground_action(full))
    assert not terminated and reward == 0.0 and obs["phase"] == 1 and info["no_target_correct"] is False
    obs, reward, terminated, _, info = env.step({"mask": full.astype(np.uint8), "grasp": NO_GRASP.copy()})
    assert terminated and reward == 0.0 and info["false_grasp"] is False and info["failure"] == "no_grasp"
    # The oracle answers absent targets right: its mask is the (empty) target mask.
    agent = RGSAgent(load_grounder("oracle"))
    obs, info = env.reset(seed=6, options={"target": "absent"})
    obs, reward, terminated, _, info = env.step(agent.act(obs, info))
    assert terminated and info["no_target_correct"] is True


def test_camera_frame_position_words_per_view():
    robot = HiFiCSGraspEnv(level=3, views=5, image_size=SMALL)
    camera = HiFiCSGraspEnv(level=3, views=5, image_size=SMALL, position_frame="camera")
    agent = RGSAgent(load_grounder("oracle"))
    differing = 0
    for seed in range(4):
        robot_obs, robot_info = robot.reset(seed=seed)
        obs, info = camera.reset(seed=seed)
        assert "view_queries" not in robot_obs and camera.observation_space.contains(obs)
        assert info["position_frame"] == "camera" and len(obs["view_queries"]) == 5
        # The top camera looks straight down with image-left at the robot's left: the same ladder.
        assert info["view_ladders"][0] == robot_info["ladder"] == info["ladder"]
        differing += len({tuple(q["text"] for q in ladder) for ladder in info["view_ladders"]}) > 1
        done = False
        while not done:
            obs, _, done, _, info = camera.step(agent.act(obs, info))
        assert info["sa"] == 100.0
    assert differing, "some view should word a position otherwise"
    robot.close()
    camera.close()
