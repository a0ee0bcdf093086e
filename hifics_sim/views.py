"""Arm configurations for the wrist camera's views: the top view and four oblique views.

The paper captured each scene from five wrist-camera views; the top view's mask went to the
grasp planner. Here the oblique views look at the workspace centre from the front, back, left
and right, tilted ``OBLIQUE_TILT_DEG`` from vertical.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hifics_sim.robot import (
    ARM_JOINTS,
    HAND_BODY,
    OBSERVE_CAMERA_HEIGHT,
    TABLE_TOP_Z,
    WORKSPACE_CENTER,
    WRIST_CAMERA,
)

OBLIQUE_TILT_DEG = 25.0
# A wrist camera rolls with the hand: the first roll whose pose the arm reaches is used.
ROLLS_DEG = (0.0, 90.0, -90.0, 180.0)
OBLIQUE_DIRECTIONS = {"front": (-1.0, 0.0), "back": (1.0, 0.0), "left": (0.0, 1.0), "right": (0.0, -1.0)}
VIEW_NAMES = ("top", *OBLIQUE_DIRECTIONS)


def _look_at_hand_pose(
    model: mujoco.MjModel, camera_position: np.ndarray, look_at: np.ndarray, roll_deg: float
) -> np.ndarray:
    """World pose (4x4) of the hand that puts the wrist camera at ``camera_position`` looking at
    ``look_at``, rolled by ``roll_deg`` about the optical axis from "image up = world up"."""
    forward = look_at - camera_position
    forward /= np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0]) - forward[2] * forward
    up /= np.linalg.norm(up)
    side = np.cross(forward, up)
    roll = np.deg2rad(roll_deg)
    up = np.cos(roll) * up + np.sin(roll) * side
    right = np.cross(forward, up)
    # MuJoCo camera axes: x right, y up, z backwards.
    camera_rotation = np.column_stack([right, up, -forward])
    camera = model.camera(WRIST_CAMERA)
    camera_in_hand = np.eye(4)
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, camera.quat)
    camera_in_hand[:3, :3] = rotation.reshape(3, 3)
    camera_in_hand[:3, 3] = camera.pos
    camera_world = np.eye(4)
    camera_world[:3, :3] = camera_rotation
    camera_world[:3, 3] = camera_position
    return camera_world @ np.linalg.inv(camera_in_hand)


def oblique_arm_configurations(model: mujoco.MjModel, observe_qpos: np.ndarray) -> dict[str, np.ndarray]:
    """Arm joint angles (7,) for each oblique view, solved with mink from the ``observe`` pose."""
    import mink

    center = np.array([WORKSPACE_CENTER[0], WORKSPACE_CENTER[1], TABLE_TOP_Z])
    distance = OBSERVE_CAMERA_HEIGHT - 0.04  # a little closer than observe: the back view is at the edge of reach
    tilt = np.deg2rad(OBLIQUE_TILT_DEG)
    configuration = mink.Configuration(model)
    arm_adr = np.array([model.jnt_qposadr[model.joint(name).id] for name in ARM_JOINTS])
    result = {}
    task = mink.FrameTask(HAND_BODY, "body", position_cost=1.0, orientation_cost=1.0)
    posture = mink.PostureTask(model, cost=1e-3)
    posture.set_target(observe_qpos)
    limits = [mink.ConfigurationLimit(model)]
    for name, (dx, dy) in OBLIQUE_DIRECTIONS.items():
        position = center + distance * np.array([dx * np.sin(tilt), dy * np.sin(tilt), np.cos(tilt)])
        errors = []
        for roll in ROLLS_DEG:
            configuration.update(observe_qpos.copy())
            task.set_target(mink.SE3.from_matrix(_look_at_hand_pose(model, position, center, roll)))
            for _ in range(300):
                velocity = mink.solve_ik(configuration, [task, posture], 0.1, "daqp", limits=limits)
                velocity[len(ARM_JOINTS) :] = 0.0
                configuration.integrate_inplace(velocity, 0.1)
                if np.linalg.norm(task.compute_error(configuration)) < 1e-5:
                    break
            errors.append(float(np.linalg.norm(task.compute_error(configuration))))
            if errors[-1] <= 1e-3:
                result[name] = configuration.q[arm_adr].copy()
                break
        else:
            raise RuntimeError(f"the {name} view is not reachable at any roll (IK errors {errors})")
    return result
