"""The optional Contact-GraspNet grasp planner: its frame conversion and a real grasp in the env.

Skipped where ``cgn-pytorch`` is not installed (it is an optional extra with a manual install; see
the README's "Contact-GraspNet grasp planner").
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

cgn_pytorch = pytest.importorskip("cgn_pytorch")
torch = pytest.importorskip("torch")

from grasping.contact_graspnet import CGN_GRIPPER_DEPTH, ContactGraspNetSampler, cgn_to_hand  # noqa: E402
from grasping.hand_model import TCP_OFFSET  # noqa: E402
from grasping.planners import load_grasp_planner  # noqa: E402
from grasping.pose import MAX_WIDTH  # noqa: E402


def _cgn_pose(contact: np.ndarray, baseline: np.ndarray, approach: np.ndarray, width: float) -> np.ndarray:
    """A gripper pose built by the package's own ``CGN.build_6d_grasps`` (not by our conversion)."""
    build = cgn_pytorch.contact_graspnet.CGN.build_6d_grasps
    tensor = lambda a: torch.tensor(np.asarray(a, dtype=np.float32)[None])  # noqa: E731
    poses = build(
        SimpleNamespace(device="cpu"), tensor(contact), tensor(baseline), tensor(approach), tensor([width])[0],
        CGN_GRIPPER_DEPTH,
    )  # fmt: skip
    return poses.numpy().astype(np.float64)


def test_gripper_depth_is_our_tcp_offset():
    assert CGN_GRIPPER_DEPTH == pytest.approx(TCP_OFFSET)


def test_known_cgn_pose_maps_to_tcp_between_the_fingers_and_closing_axis():
    # A tilted grasp: contact on one side of a 5 cm object, closing towards +x-ish, approach mostly down.
    contact = np.array([0.45, -0.10, 0.06])
    baseline = np.array([0.8, 0.6, 0.0])  # unit, horizontal: the direction from the contact to the other finger
    approach = np.array([0.0, 0.0, -1.0]) * np.cos(0.3) + np.array([-0.6, 0.8, 0.0]) * np.sin(0.3)
    width = 0.05
    pose = _cgn_pose(contact, baseline, approach, width)[0]
    # The package's convention, checked on its output: x = baseline, z = approach, origin at the hand base.
    np.testing.assert_allclose(pose[:3, 0], baseline, atol=1e-6)
    np.testing.assert_allclose(pose[:3, 2], approach, atol=1e-6)
    np.testing.assert_allclose(pose[:3, 3], contact + width / 2 * baseline - CGN_GRIPPER_DEPTH * approach, atol=1e-6)

    tcp, rotation = cgn_to_hand(pose[None])
    # The TCP is midway between the two contacts (contact and contact + width * baseline) ...
    np.testing.assert_allclose(tcp[0], contact + width / 2 * baseline, atol=1e-6)
    # ... the hand closes along the baseline and approaches along the CGN approach.
    assert abs(rotation[0][:, 1] @ baseline) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(rotation[0][:, 2], approach, atol=1e-6)
    assert np.linalg.det(rotation[0]) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(rotation[0].T @ rotation[0], np.eye(3), atol=1e-9)
    assert rotation[0][0, 0] >= 0  # sign convention: hand x has a non-negative world x component


def test_conversion_hand_axes_are_a_half_turn_apart_for_opposite_baselines():
    contact = np.array([0.5, 0.0, 0.05])
    approach = np.array([0.0, 0.0, -1.0])
    first = _cgn_pose(contact, [0.0, 1.0, 0.0], approach, 0.04)
    second = _cgn_pose(contact + [0.0, 0.04, 0.0], [0.0, -1.0, 0.0], approach, 0.04)
    tcp_a, rot_a = cgn_to_hand(first)
    tcp_b, rot_b = cgn_to_hand(second)
    # The same physical grasp seen from either finger: the same TCP and, after the sign convention, the same frame.
    np.testing.assert_allclose(tcp_a, tcp_b, atol=1e-6)
    np.testing.assert_allclose(tcp_a[0], [0.5, 0.02, 0.05], atol=1e-6)
    np.testing.assert_allclose(rot_a, rot_b, atol=1e-6)
    # Top-down, closing along world y: hand y = +-world y, hand x = +world x.
    np.testing.assert_allclose(rot_a[0][:, 0], [1.0, 0.0, 0.0], atol=1e-6)


def test_registry_builds_it_and_rejects_bad_options():
    planner = load_grasp_planner("contact-graspnet", max_grasps=3)
    assert isinstance(planner, ContactGraspNetSampler) and planner.max_grasps == 3
    with pytest.raises(ValueError, match="frame"):
        ContactGraspNetSampler(frame="robot")


def test_farthest_point_sampling_matches_torch_cluster():
    torch_cluster = pytest.importorskip("torch_cluster")
    from grasping.contact_graspnet import farthest_point_sample

    points = torch.rand(3000, 3, generator=torch.Generator().manual_seed(0))
    ours = farthest_point_sample(points, None, 0.1, start=0)
    theirs = torch_cluster.fps(points, None, 0.1, random_start=False)
    assert torch.equal(ours, theirs)


@pytest.fixture(scope="module")
def planner():
    return ContactGraspNetSampler()


@pytest.fixture(scope="module")
def grasp_phase():
    """A level-1 scene after oracle grounding: the env, the agent and the grasp-phase observation."""
    from grounding import load_grounder
    from hifics_sim.agent import RGSAgent
    from hifics_sim.env import HiFiCSGraspEnv

    environment = HiFiCSGraspEnv(level=1)
    agent = RGSAgent(load_grounder("oracle"), planner=ContactGraspNetSampler(), seed=1100)
    obs, info = environment.reset(seed=1100, options={"target_category": "soda can"})
    while obs["phase"] == 0:
        obs, _, _, _, info = environment.step(agent.act(obs, info))
    yield environment, agent, obs, info
    environment.close()


def test_sampling_is_deterministic_and_on_the_target(planner, grasp_phase):
    from grasping.sampler import observe

    _, _, obs, info = grasp_phase
    observation = observe(info["target_mask"], obs["depth"], obs["intrinsics"], obs["camera_pose"])
    first = planner.sample(observation, np.random.default_rng(3))
    second = planner.sample(observation, np.random.default_rng(3))
    assert first, "no grasp on a soda can in a level-1 scene"
    assert [g.to_action().tolist() for g in first] == [g.to_action().tolist() for g in second]
    target = observation.target_points
    centre, top = target[:, :2].mean(axis=0), target[:, 2].max()
    for grasp in first:
        # On the can (6.6 cm across): the TCP within its radius of the axis, below its top, fingers open wider.
        assert np.linalg.norm(grasp.position[:2] - centre) < 0.033 + 0.01
        assert 0.0 < grasp.position[2] < top
        assert 0.066 <= grasp.width <= MAX_WIDTH
        assert grasp.approach[2] <= -np.cos(np.deg2rad(planner.max_tilt_deg)) + 1e-9


def test_best_grasp_lifts_the_target_in_the_env(grasp_phase):
    """The user's code path: env + RGSAgent(oracle, contact-graspnet) on a level-1 scene, real physics."""
    environment, agent, obs, info = grasp_phase
    obs, _, done, _, info = environment.step(agent.act(obs, info))
    assert done
    plan = agent.last_plan
    assert plan.grasps, plan.failure
    scores = [grasp.score for grasp in plan.grasps]
    assert scores == sorted(scores, reverse=True) and all(0.2 <= s <= 1 for s in scores)
    assert info["ga"] == 100.0, (info["failure"], info["grasp_detail"])
