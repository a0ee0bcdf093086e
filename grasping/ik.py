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


ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))


class TcpIK:
    """Solves for arm joints that put a site (default ``tcp``) at a target pose in ``model``.

    Seeds and results are full ``model`` qpos vectors; only the arm joints change. The QP is solved
    in ``kinematic_model`` when given: a model of the robot alone with the same arm joints and site.
    Every free object in ``model`` adds 6 variables to each QP (a level-3 world: 165 instead of 9),
    which made a solve ~5x slower for the same answer, since the objects do not enter the TCP's
    kinematics.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str = "tcp",
        arm_joints: tuple[str, ...] = ARM_JOINTS,
        kinematic_model: mujoco.MjModel | None = None,
    ) -> None:
        self.model = model
        self.site = site
        solver_model = kinematic_model if kinematic_model is not None else model
        self._arm_qpos = self._qpos_addresses(model, arm_joints)
        self._solver_arm_qpos = self._qpos_addresses(solver_model, arm_joints)
        arm_dofs = [solver_model.jnt_dofadr[solver_model.joint(name).id] for name in arm_joints]
        self._frozen_dofs = np.setdiff1d(np.arange(solver_model.nv), arm_dofs)
        try:
            solver_model.site(site)
        except KeyError:
            raise ValueError(f"no site {site!r} in the model IK solves in") from None
        self._solver_qpos = solver_model.qpos0.copy()
        self.configuration = mink.Configuration(solver_model)
        self.task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=1.0)
        self.posture = mink.PostureTask(solver_model, cost=POSTURE_COST)
        self.limits = [mink.ConfigurationLimit(solver_model)]

    @staticmethod
    def _qpos_addresses(model: mujoco.MjModel, joints: tuple[str, ...]) -> np.ndarray:
        try:
            return np.array([model.jnt_qposadr[model.joint(name).id] for name in joints])
        except KeyError as error:
            raise ValueError(f"the model has no arm joint named in {joints}: {error}") from None

    def solve(
        self,
        qpos_seed: np.ndarray,
        position: np.ndarray,
        quaternion_wxyz: np.ndarray,
        max_iterations: int = 60,
        dt: float = 0.2,
    ) -> IKResult:
        """Iterate differential IK from ``qpos_seed`` (a full ``model`` qpos); only the arm joints move."""
        seed = np.asarray(qpos_seed, dtype=float)
        if seed.shape != (self.model.nq,):
            raise ValueError(f"qpos_seed must have shape ({self.model.nq},), got {seed.shape}")
        start = self._solver_qpos.copy()
        start[self._solver_arm_qpos] = seed[self._arm_qpos]
        self.configuration.update(start)
        target = mink.SE3.from_rotation_and_translation(
            mink.SO3(np.asarray(quaternion_wxyz, dtype=float)), np.asarray(position, dtype=float)
        )
        self.task.set_target(target)
        self.posture.set_target(start)
        iterations = 0
        for iterations in range(1, max_iterations + 1):  # noqa: B007 (the count is reported)
            velocity = mink.solve_ik(self.configuration, [self.task, self.posture], dt, "daqp", limits=self.limits)
            velocity[self._frozen_dofs] = 0.0  # only the arm is ours to move (not fingers or objects)
            self.configuration.integrate_inplace(velocity, dt)
            error = self.task.compute_error(self.configuration)
            if np.linalg.norm(error[:3]) < 1e-4 and np.linalg.norm(error[3:]) < 1e-3:
                break
        error = self.task.compute_error(self.configuration)
        qpos = seed.copy()
        qpos[self._arm_qpos] = self.configuration.q[self._solver_arm_qpos]
        return IKResult(
            qpos=qpos,
            position_error=float(np.linalg.norm(error[:3])),
            orientation_error=float(np.linalg.norm(error[3:])),
            iterations=iterations,
        )
