"""Execute a 6-DoF grasp on the simulated Panda: pre-grasp, approach, close, lift, hold, verdict.

Motions are planned with mink IK on Cartesian waypoints (straight approach and lift lines) and
tracked by the arm's joint position actuators; physics decides whether the object comes along.

Success (GA = 100): after the hold, the target is at least ``SUCCESS_LIFT`` above its rest height
and both fingers touch it. Failure reasons: ``unreachable`` (IK cannot reach a waypoint, or the
pose is degenerate), ``collision`` (the hand would hit or hits the table, or shoves another
object), ``missed`` (the fingers closed without holding the target), ``slipped`` (the target was
held but did not stay up through the lift and hold).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from grasping.ik import TcpIK

PREGRASP_DISTANCE = 0.10  # m back along the approach axis
LIFT_HEIGHT = 0.15  # m
SUCCESS_LIFT = 0.05  # m above the rest height
MAX_WIDTH = 0.08
# Durations (simulated seconds): slow enough for the position servos to track closely.
MOVE_TIME = 1.0
APPROACH_TIME = 0.6
CLOSE_TIME = 0.6
LIFT_TIME = 1.0
HOLD_TIME = 1.0
CONTROL_STEPS = 10  # physics steps per control update (50 Hz at dt = 0.002)
APPROACH_WAYPOINTS = 6
LIFT_WAYPOINTS = 8
IK_POSITION_TOL = 3e-3
# The pre-grasp only has to be near the approach line's start; the line itself is solved to 3 mm.
PREGRASP_POSITION_TOL = 1e-2
IK_ORIENTATION_TOL = 3e-2
# A non-target object pushed further than this during the approach means the hand ran into it.
SHOVE_DISTANCE = 0.03
TABLE_PENETRATION = 0.003

FAILURE_REASONS = ("unreachable", "collision", "missed", "slipped", "no_points")


@dataclass(frozen=True)
class RobotHandles:
    """Names of the robot parts the executor drives (defaults: ``hifics_sim.robot``)."""

    arm_joints: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
    arm_actuators: tuple[str, ...] = tuple(f"actuator{i}" for i in range(1, 8))
    gripper_actuator: str = "gripper"
    tcp_site: str = "tcp"
    robot_bodies: tuple[str, ...] = (
        "link1", "link2", "link3", "link4", "link5", "link6", "link7", "hand", "left_finger", "right_finger",
    )
    finger_bodies: tuple[str, ...] = ("left_finger", "right_finger")
    table_geom: str = "table"


@dataclass
class GraspOutcome:
    success: bool
    reason: str | None  # None on success, else one of FAILURE_REASONS
    lift_height: float = 0.0  # m above rest at the end
    sim_time: float = 0.0
    wall_time: float = 0.0
    detail: str = ""
    phases: list[str] = field(default_factory=list)


def quaternion_to_matrix(quaternion_wxyz: np.ndarray) -> np.ndarray:
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, np.asarray(quaternion_wxyz, dtype=float))
    return matrix.reshape(3, 3)


class GraspExecutor:
    """Runs grasp attempts in ``model``/``data``; ``target_body`` is given per attempt."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        handles: RobotHandles | None = None,
        kinematic_model: mujoco.MjModel | None = None,
    ) -> None:
        """``kinematic_model``: the robot alone, for fast IK (see ``TcpIK``); default: solve in ``model``."""
        self.model = model
        self.data = data
        self.handles = handles or RobotHandles()
        h = self.handles
        self.ik = TcpIK(model, site=h.tcp_site, arm_joints=h.arm_joints, kinematic_model=kinematic_model)
        self._arm_qpos = np.array([model.jnt_qposadr[model.joint(n).id] for n in h.arm_joints])
        self._arm_ctrl = np.array([model.actuator(n).id for n in h.arm_actuators])
        self._gripper = model.actuator(h.gripper_actuator).id
        self._is_robot_body = np.zeros(model.nbody, dtype=bool)
        self._is_robot_body[[model.body(n).id for n in h.robot_bodies]] = True
        self._fingers = [model.body(n).id for n in h.finger_bodies]
        self._table = model.geom(h.table_geom).id
        self.frame_callback: Callable[[mujoco.MjData, str], None] | None = None
        self.frame_every = 25  # physics steps between frame callbacks
        self._steps = 0
        self._last_frame = -(10**9)

    # -- motion -------------------------------------------------------------------------------

    def _run(self, steps: int, phase: str) -> None:
        for _ in range(steps // CONTROL_STEPS):
            mujoco.mj_step(self.model, self.data, nstep=CONTROL_STEPS)
            self._steps += CONTROL_STEPS
            if self.frame_callback is not None and self._steps - self._last_frame >= self.frame_every:
                self._last_frame = self._steps
                self.frame_callback(self.data, phase)

    def _track(self, joint_path: list[np.ndarray], duration: float, phase: str, watch: Callable[[], str | None] | None = None) -> str | None:
        """Follow joint waypoints (smoothly interpolated) for ``duration`` seconds."""
        start = self.data.ctrl[self._arm_ctrl].copy()
        path = [start, *joint_path]
        updates = max(1, round(duration / (self.model.opt.timestep * CONTROL_STEPS)))
        for k in range(1, updates + 1):
            s = k / updates
            s = 0.5 - 0.5 * np.cos(np.pi * s)  # ease in and out: no jerk at the ends
            position = s * (len(path) - 1)
            i = min(int(position), len(path) - 2)
            alpha = position - i
            self.data.ctrl[self._arm_ctrl] = (1 - alpha) * path[i] + alpha * path[i + 1]
            self._run(CONTROL_STEPS, phase)
            if watch is not None:
                problem = watch()
                if problem:
                    return problem
        return None

    def _solve_pregrasp(self, seed: np.ndarray, pregrasp: np.ndarray, quaternion: np.ndarray):
        """IK for the pre-grasp; differential IK from the current posture can stall at a joint limit,
        so a failed solve is retried from a top-down posture above the pre-grasp point."""
        result = self.ik.solve(seed, pregrasp, quaternion, max_iterations=200)
        if result.converged(PREGRASP_POSITION_TOL, IK_ORIENTATION_TOL):
            return result
        above = np.array([pregrasp[0], pregrasp[1], max(pregrasp[2], 0.35)])
        down = np.array([0.0, 1.0, 0.0, 0.0])  # hand z = world -z
        via = self.ik.solve(seed, above, down, max_iterations=200)
        retry = self.ik.solve(via.qpos, pregrasp, quaternion, max_iterations=300)
        return retry if retry.position_error < result.position_error else result

    def _solve_line(self, seed: np.ndarray, start: np.ndarray, end: np.ndarray, quaternion: np.ndarray, n: int) -> list[np.ndarray] | None:
        path = []
        qpos = seed.copy()
        for s in np.linspace(0.0, 1.0, n + 1)[1:]:
            result = self.ik.solve(qpos, (1 - s) * start + s * end, quaternion, max_iterations=80)
            if not result.converged(IK_POSITION_TOL, IK_ORIENTATION_TOL):
                return None
            qpos = result.qpos
            path.append(qpos[self._arm_qpos].copy())
        return path

    # -- checks -------------------------------------------------------------------------------

    def _contact_bodies(self) -> np.ndarray:
        """(ncon, 2) body ids of the current contacts' geoms."""
        return self.model.geom_bodyid[self.data.contact.geom[: self.data.ncon]]

    def _touches(self, body_a: set[int], body_b: set[int]) -> bool:
        bodies = self._contact_bodies()
        in_a, in_b = np.isin(bodies, list(body_a)), np.isin(bodies, list(body_b))
        return bool(np.any((in_a[:, 0] & in_b[:, 1]) | (in_a[:, 1] & in_b[:, 0])))

    def _robot_hits_table(self) -> bool:
        ncon = self.data.ncon
        geoms = self.data.contact.geom[:ncon]
        deep = self.data.contact.dist[:ncon] < -TABLE_PENETRATION
        other = np.concatenate([geoms[deep & (geoms[:, 0] == self._table), 1], geoms[deep & (geoms[:, 1] == self._table), 0]])
        return bool(self._is_robot_body[self.model.geom_bodyid[other]].any())

    def _kinematic_collision(self, arm_q: np.ndarray, width: float) -> bool:
        """Would the hand at ``arm_q`` with the fingers at ``width`` penetrate the table?"""
        scratch = mujoco.MjData(self.model)
        scratch.qpos[:] = self.data.qpos
        scratch.qpos[self._arm_qpos] = arm_q
        finger_joints = [self.model.body_jntadr[b] for b in self._fingers]
        for joint in finger_joints:
            scratch.qpos[self.model.jnt_qposadr[joint]] = width / 2.0
        mujoco.mj_forward(self.model, scratch)
        saved, self.data = self.data, scratch
        try:
            return self._robot_hits_table()
        finally:
            self.data = saved

    # -- the attempt --------------------------------------------------------------------------

    def execute(
        self,
        position: np.ndarray,
        quaternion_wxyz: np.ndarray,
        width: float,
        target_body: int,
        other_bodies: list[int] | None = None,
    ) -> GraspOutcome:
        """Attempt the grasp at TCP ``position`` / hand ``quaternion_wxyz`` opened to ``width``."""
        wall_start = time.perf_counter()
        sim_start = self.data.time
        outcome = self._attempt(np.asarray(position, float), np.asarray(quaternion_wxyz, float), float(width),
                                target_body, other_bodies or [])
        outcome.sim_time = self.data.time - sim_start
        outcome.wall_time = time.perf_counter() - wall_start
        return outcome

    def _attempt(self, position, quaternion, width, target_body, other_bodies) -> GraspOutcome:
        norm = np.linalg.norm(quaternion)
        if not np.isfinite(norm) or norm < 1e-6:
            return GraspOutcome(False, "unreachable", detail="zero-norm quaternion")
        quaternion = quaternion / norm
        width = float(np.clip(width, 0.0, MAX_WIDTH))
        approach = quaternion_to_matrix(quaternion)[:, 2]
        pregrasp = position - PREGRASP_DISTANCE * approach
        lifted = position + np.array([0.0, 0.0, LIFT_HEIGHT])
        seed = self.data.qpos.copy()

        first = self._solve_pregrasp(seed, pregrasp, quaternion)
        if not first.converged(PREGRASP_POSITION_TOL, IK_ORIENTATION_TOL):
            return GraspOutcome(False, "unreachable", detail=f"pre-grasp IK error {first.position_error * 1000:.1f} mm")
        approach_path = self._solve_line(first.qpos, pregrasp, position, quaternion, APPROACH_WAYPOINTS)
        if approach_path is None:
            return GraspOutcome(False, "unreachable", detail="approach line leaves the reachable set")
        grasp_qpos = first.qpos.copy()
        grasp_qpos[self._arm_qpos] = approach_path[-1]
        lift_path = self._solve_line(grasp_qpos, position, lifted, quaternion, LIFT_WAYPOINTS)
        if lift_path is None:
            return GraspOutcome(False, "unreachable", detail="lift line leaves the reachable set")
        if self._kinematic_collision(approach_path[-1], width):
            return GraspOutcome(False, "collision", detail="the hand would penetrate the table at the grasp pose")

        rest_z = self.data.xpos[target_body][2]
        others = np.asarray(other_bodies, dtype=int)
        others_start = self.data.xpos[others, :2].copy()
        phases: list[str] = []

        def approach_watch() -> str | None:
            if self._robot_hits_table():
                return "the hand hit the table"
            shoved = np.flatnonzero(np.linalg.norm(self.data.xpos[others, :2] - others_start, axis=1) > SHOVE_DISTANCE)
            if len(shoved):
                return f"the hand shoved object body {self.model.body(int(others[shoved[0]])).name}"
            return None

        self.data.ctrl[self._gripper] = width
        phases.append("pregrasp")
        problem = self._track([first.qpos[self._arm_qpos]], MOVE_TIME, "pregrasp", approach_watch)
        if problem is None:
            phases.append("approach")
            problem = self._track(approach_path, APPROACH_TIME, "approach", approach_watch)
        if problem is not None:
            return GraspOutcome(False, "collision", detail=problem, phases=phases)

        phases.append("close")
        self.data.ctrl[self._gripper] = 0.0
        self._run(round(CLOSE_TIME / self.model.opt.timestep), "close")
        target = {target_body}
        gripped = all(self._touches({finger}, target) for finger in self._fingers)

        phases.append("lift")
        self._track(lift_path, LIFT_TIME, "lift")
        phases.append("hold")
        self._run(round(HOLD_TIME / self.model.opt.timestep), "hold")
        lift = float(self.data.xpos[target_body][2] - rest_z)
        held = all(self._touches({finger}, target) for finger in self._fingers)
        if lift >= SUCCESS_LIFT and held:
            return GraspOutcome(True, None, lift_height=lift, phases=phases)
        reason = "slipped" if gripped else "missed"
        return GraspOutcome(False, reason, lift_height=lift, detail=f"lifted {lift * 100:.1f} cm", phases=phases)
