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
from grasping.pose import MAX_WIDTH, PREGRASP_DISTANCE

LIFT_HEIGHT = 0.15  # m
SUCCESS_LIFT = 0.05  # m above the rest height
# Durations (simulated seconds): slow enough for the position servos to track closely.
MOVE_TIME = 1.0
APPROACH_TIME = 0.6
CLOSE_TIME = 0.6
# The servos lag a motion's last waypoint (~8 mm on a low grasp): the approach starts once the joints
# are within SETTLE_JOINT_TOLERANCE of the pre-grasp, the fingers close once the TCP is within
# SETTLE_TOLERANCE of the grasp, each after SETTLE_TIME at most.
SETTLE_TIME = 0.4
SETTLE_TOLERANCE = 0.002
SETTLE_JOINT_TOLERANCE = 0.01
LIFT_TIME = 1.0
HOLD_TIME = 1.0
CONTROL_STEPS = 10  # physics steps per control update (50 Hz at dt = 0.002)
APPROACH_WAYPOINTS = 6
# The arm moves (in joint space) to a point HOVER_HEIGHT above the table over the pre-grasp, clear of
# every object (the tallest is 21 cm), and goes straight down to the pre-grasp: a joint-space sweep
# straight to a low pre-grasp can swing the hand through a tall neighbour.
HOVER_HEIGHT = 0.28
HOVER_MOVE_TIME = 0.7  # to the hover point: a free-space move, so faster than MOVE_TIME's
DESCENT_TIME = 0.4
DESCENT_WAYPOINTS = 4
LIFT_WAYPOINTS = 8
IK_POSITION_TOL = 3e-3
# The pre-grasp only has to be near the approach line's start; the line itself is solved to 3 mm.
PREGRASP_POSITION_TOL = 1e-2
IK_ORIENTATION_TOL = 3e-2
# A non-target object pushed further than this during the approach means the hand ran into it.
SHOVE_DISTANCE = 0.03
# rad^2 over joints 1-6 from the start posture turned to face the grasp: a plan within it is taken at
# once. A natural low grasp measured 1.7; a folded-back one (joints 1 and 3 off by ~2 rad) 9.6.
NATURAL_POSTURE_COST = 3.0
NO_HOVER_COST = 1000.0
TABLE_PENETRATION = 0.003

# The executor's four, and the env's for a "no grasp" action (agents may refine it to the planner's
# no_points / no_grasp; see hifics_sim.env).
FAILURE_REASONS = ("unreachable", "collision", "missed", "slipped", "no_grasp", "no_points")


@dataclass(frozen=True)
class RobotHandles:
    """Names of the robot parts the executor drives (defaults: ``hifics_sim.robot``)."""

    arm_joints: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
    arm_actuators: tuple[str, ...] = tuple(f"actuator{i}" for i in range(1, 8))
    gripper_actuator: str = "gripper"
    tcp_site: str = "tcp"
    robot_bodies: tuple[str, ...] = (
        "link1",
        "link2",
        "link3",
        "link4",
        "link5",
        "link6",
        "link7",
        "hand",
        "left_finger",
        "right_finger",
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


def _half_turn_about_z(quaternion_wxyz: np.ndarray) -> np.ndarray:
    """The orientation turned by 180 deg about its own z axis: q * (0, 0, 0, 1)."""
    w, x, y, z = quaternion_wxyz
    return np.array([-z, y, -x, w])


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
        self._base_body = model.body(h.robot_bodies[0]).id  # on the first joint's axis
        self._tcp = model.site(h.tcp_site).id
        self._table = model.geom(h.table_geom).id
        self._table_top = float(model.geom_pos[self._table][2] + model.geom_size[self._table][2])  # a box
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

    def _track(
        self, joint_path: list[np.ndarray], duration: float, phase: str, watch: Callable[[], str | None] | None = None
    ) -> str | None:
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

    def _settle(self, arrived: Callable[[], bool], phase: str, watch: Callable[[], str | None]) -> str | None:
        """Hold the last waypoint until ``arrived()`` (or SETTLE_TIME passed); ``watch`` as in ``_track``."""
        for _ in range(max(1, round(SETTLE_TIME / (self.model.opt.timestep * CONTROL_STEPS)))):
            if arrived():
                return None
            self._run(CONTROL_STEPS, phase)
            problem = watch()
            if problem:
                return problem
        return None

    def _azimuth(self, point: np.ndarray) -> float:
        """The first joint's angle that faces ``point`` (its axis is vertical through the base)."""
        base = self.data.xpos[self._base_body]
        return float(np.arctan2(point[1] - base[1], point[0] - base[0]))

    def _pregrasp_seeds(self, seed: np.ndarray, pregrasp: np.ndarray, grasp: np.ndarray, quaternion: np.ndarray):
        """Postures to start the pre-grasp IK from, most natural first (a generator: later ones cost a solve).

        Differential IK from the current posture can stall at a joint limit or diverge on a tilted
        approach far to one side, while the grasp pose itself solves; so the later starts are the
        solution at the grasp pose (10 cm from the pre-grasp), a top-down posture above the
        pre-grasp point, and the current posture turned to face the target.
        """
        yield seed
        yield self.ik.solve(seed, grasp, quaternion, max_iterations=200).qpos
        above = np.array([pregrasp[0], pregrasp[1], max(pregrasp[2], 0.35)])
        down = np.array([0.0, 1.0, 0.0, 0.0])  # hand z = world -z
        yield self.ik.solve(seed, above, down, max_iterations=200).qpos
        facing = seed.copy()
        facing[self._arm_qpos[0]] = self._azimuth(pregrasp)
        yield facing

    def _plan_motion(self, seed: np.ndarray, position: np.ndarray, quaternion: np.ndarray, width: float):
        """Joint paths to the pre-grasp, along the approach and up the lift, or the reason there are none.

        The hand is symmetric under a half turn about its approach axis, so that turned hand is the
        same grasp; both are tried, each from the postures of ``_pregrasp_seeds``. The first plan
        whose three motions solve with the arm near its start posture (``NATURAL_POSTURE_COST``) is
        used, else the nearest one. Returns ``(transfer, approach, lift, None)`` — joint waypoints to
        the pre-grasp (via the hover point above it when that line solves), along the approach and up
        the lift — or ``(None, None, None, (reason, detail))`` with the first attempt's reason.
        """
        approach = quaternion_to_matrix(quaternion)[:, 2]
        pregrasp = position - PREGRASP_DISTANCE * approach
        lifted = position + np.array([0.0, 0.0, LIFT_HEIGHT])
        turned = _half_turn_about_z(quaternion)
        reference = seed[self._arm_qpos].copy()  # the posture the arm starts from, turned to face the grasp
        reference[0] = self._azimuth(position)
        failure, best, best_cost = None, None, np.inf
        for hand_quaternion in (quaternion, turned):
            for start in self._pregrasp_seeds(seed, pregrasp, position, hand_quaternion):
                first = self.ik.solve(start, pregrasp, hand_quaternion, max_iterations=300)
                if not first.converged(PREGRASP_POSITION_TOL, IK_ORIENTATION_TOL):
                    failure = failure or ("unreachable", f"pre-grasp IK error {first.position_error * 1000:.1f} mm")
                    continue
                approach_path = self._solve_line(first.qpos, pregrasp, position, hand_quaternion, APPROACH_WAYPOINTS)
                if approach_path is None:
                    failure = failure or ("unreachable", "approach line leaves the reachable set")
                    continue
                grasp_qpos = first.qpos.copy()
                grasp_qpos[self._arm_qpos] = approach_path[-1]
                lift_path = self._solve_line(grasp_qpos, position, lifted, hand_quaternion, LIFT_WAYPOINTS)
                if lift_path is None:
                    failure = failure or ("unreachable", "lift line leaves the reachable set")
                    continue
                if self._kinematic_collision(approach_path[-1], width):
                    failure = failure or ("collision", "the hand would penetrate the table at the grasp pose")
                    continue
                transfer = [first.qpos[self._arm_qpos].copy()]
                hover = np.array([pregrasp[0], pregrasp[1], max(pregrasp[2], self._table_top + HOVER_HEIGHT)])
                if hover[2] > pregrasp[2] + 0.01:
                    # solved upwards from the pre-grasp so that the descent ends exactly on it
                    up = self._solve_line(first.qpos, pregrasp, hover, hand_quaternion, DESCENT_WAYPOINTS)
                    if up is not None:
                        transfer = [*up[::-1], transfer[0]]
                # A folded-back arm (IK can land there from the high observation posture) tracks
                # worse and sweeps more of the table; take the first plan near the reference posture.
                # A plan without the hover point (its line did not solve) ranks after every plan with one.
                offset = approach_path[-1][:6] - reference[:6]  # joint 7 only turns the hand
                cost = float(offset @ offset) + (0.0 if len(transfer) > 1 else NO_HOVER_COST)
                if cost < best_cost:
                    best, best_cost = (transfer, approach_path, lift_path, None), cost
                if cost <= NATURAL_POSTURE_COST:
                    return best
        return best if best is not None else (None, None, None, failure)

    def _solve_line(
        self, seed: np.ndarray, start: np.ndarray, end: np.ndarray, quaternion: np.ndarray, n: int
    ) -> list[np.ndarray] | None:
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
        other = np.concatenate(
            [geoms[deep & (geoms[:, 0] == self._table), 1], geoms[deep & (geoms[:, 1] == self._table), 0]]
        )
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
        outcome = self._attempt(
            np.asarray(position, float),
            np.asarray(quaternion_wxyz, float),
            float(width),
            target_body,
            other_bodies or [],
        )
        outcome.sim_time = self.data.time - sim_start
        outcome.wall_time = time.perf_counter() - wall_start
        return outcome

    def _attempt(self, position, quaternion, width, target_body, other_bodies) -> GraspOutcome:
        norm = np.linalg.norm(quaternion)
        if not np.isfinite(norm) or norm < 1e-6:
            return GraspOutcome(False, "unreachable", detail="zero-norm quaternion")
        quaternion = quaternion / norm
        width = float(np.clip(width, 0.0, MAX_WIDTH))
        transfer, approach_path, lift_path, failure = self._plan_motion(
            self.data.qpos.copy(), position, quaternion, width
        )
        if failure is not None:
            return GraspOutcome(False, failure[0], detail=failure[1])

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
        pregrasp_q = transfer[-1]
        problem = self._track(
            transfer[:1], HOVER_MOVE_TIME if len(transfer) > 1 else MOVE_TIME, "pregrasp", approach_watch
        )
        if problem is None and len(transfer) > 1:
            problem = self._track(transfer[1:], DESCENT_TIME, "pregrasp", approach_watch)
        if problem is None:  # the approach line starts from the pre-grasp, not from where the lag left the arm
            problem = self._settle(
                lambda: np.abs(self.data.qpos[self._arm_qpos] - pregrasp_q).max() <= SETTLE_JOINT_TOLERANCE,
                "pregrasp",
                approach_watch,
            )
        if problem is None:
            phases.append("approach")
            problem = self._track(approach_path, APPROACH_TIME, "approach", approach_watch)
        if problem is None:
            problem = self._settle(
                lambda: np.linalg.norm(self.data.site_xpos[self._tcp] - position) <= SETTLE_TOLERANCE,
                "approach",
                approach_watch,
            )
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
