"""Inverse kinematics for the Panda TCP with mink (differential IK, joint limits respected)."""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

# A small posture cost keeps solutions near the seed (no elbow flips between waypoints).
POSTURE_COST = 1e-3


@dataclass(frozen=True)
class IKResult:
    qpos: np.ndarray  # full model qpos with the arm joints solved
    position_error: float  # metres
    orientation_error: float  # radians
    iterations: int

    def converged(self, position_tol: float = 1e-3, orientation_tol: float = 1e-2) -> bool:
        return self.position_error <= position_tol and self.orientation_error <= orientation_tol


class TcpIK:
    """Solves for arm joints that put a site (default ``tcp``) at a target pose."""

    def __init__(self, model: mujoco.MjModel, site: str = "tcp", arm_dofs: int = 7) -> None:
        self.model = model
        self.site = site
        self.configuration = mink.Configuration(model)
        self.task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=1.0)
        self.posture = mink.PostureTask(model, cost=POSTURE_COST)
        self.limits = [mink.ConfigurationLimit(model)]
        self.arm_dofs = arm_dofs

    def solve(
        self,
        qpos_seed: np.ndarray,
        position: np.ndarray,
        quaternion_wxyz: np.ndarray,
        max_iterations: int = 60,
        dt: float = 0.2,
    ) -> IKResult:
        """Iterate differential IK from ``qpos_seed``; only the arm joints move (objects are held fixed)."""
        seed = np.asarray(qpos_seed, dtype=float).copy()
        self.configuration.update(seed)
        target = mink.SE3.from_rotation_and_translation(
            mink.SO3(np.asarray(quaternion_wxyz, dtype=float)), np.asarray(position, dtype=float)
        )
        self.task.set_target(target)
        self.posture.set_target(seed)
        iterations = 0
        for iterations in range(1, max_iterations + 1):  # noqa: B007 (the count is reported)
            velocity = mink.solve_ik(self.configuration, [self.task, self.posture], dt, "daqp", limits=self.limits)
            # Only the arm is ours to move: zero everything else (fingers, free objects).
            velocity[self.arm_dofs :] = 0.0
            self.configuration.integrate_inplace(velocity, dt)
            error = self.task.compute_error(self.configuration)
            if np.linalg.norm(error[:3]) < 1e-4 and np.linalg.norm(error[3:]) < 1e-3:
                break
        error = self.task.compute_error(self.configuration)
        return IKResult(
            qpos=self.configuration.q.copy(),
            position_error=float(np.linalg.norm(error[:3])),
            orientation_error=float(np.linalg.norm(error[3:])),
            iterations=iterations,
        )
