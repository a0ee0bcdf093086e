"""The grasp executor's motion planning: equivalent hands, IK starts, and the posture it moves in."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from grasping.executor import NATURAL_POSTURE_COST, GraspExecutor, _half_turn_about_z, quaternion_to_matrix
from grasping.pose import PREGRASP_DISTANCE
from hifics_sim.robot import TABLE_TOP_Z, build_scene_spec


@pytest.fixture()
def executor():
    model = build_scene_spec().compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("observe").id)
    mujoco.mj_forward(model, data)
    return GraspExecutor(model, data)


def test_half_turn_keeps_the_approach_and_flips_the_closing_axis() -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        before, after = quaternion_to_matrix(q), quaternion_to_matrix(_half_turn_about_z(q))
        np.testing.assert_allclose(after[:, 2], before[:, 2], atol=1e-12)
        np.testing.assert_allclose(after[:, :2], -before[:, :2], atol=1e-12)


def test_a_low_grasp_differential_ik_folds_the_arm_for_is_executed_facing_it(executor) -> None:
    # A top-down grasp 1.4 cm above the table: IK from the observation posture solves it with the
    # arm folded back (joint 1 at -2.3 rad), whose servos then stopped 2.3 cm short of the grasp.
    position = np.array([0.476, -0.156, TABLE_TOP_Z + 0.014])
    quaternion = np.array([0.0, 0.866, 0.5, 0.0])
    quaternion /= np.linalg.norm(quaternion)
    pregrasp = position - PREGRASP_DISTANCE * quaternion_to_matrix(quaternion)[:, 2]
    direct = executor.ik.solve(executor.data.qpos.copy(), pregrasp, quaternion, max_iterations=300)
    assert direct.qpos[0] < -2.0  # the folded solution this test is about

    _, approach, lift, failure = executor._plan_motion(executor.data.qpos.copy(), position, quaternion, 0.05)
    assert failure is None and len(approach) and len(lift)
    azimuth = np.arctan2(position[1], position[0])
    assert abs(approach[-1][0] - azimuth) < 1.0
    tcp_at_close = []
    executor.frame_callback = lambda data, phase: phase == "close" and tcp_at_close.append(data.site("tcp").xpos.copy())
    executor.frame_every = 10
    target = executor.model.body("hand").id  # nothing to grasp: only the motion is checked
    outcome = executor.execute(position, quaternion, 0.05, target_body=target)
    assert outcome.phases[:3] == ["pregrasp", "approach", "close"]
    assert np.linalg.norm(tcp_at_close[0] - position) < 0.005, tcp_at_close[0]
    reference = executor.model.key("observe").qpos[:7].copy()
    reference[0] = azimuth
    offset = approach[-1][:6] - reference[:6]
    assert float(offset @ offset) <= NATURAL_POSTURE_COST
