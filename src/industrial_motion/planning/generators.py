"""PTP / LIN / CIRC trajectory generators behind one template method (Pilz industrial motion planner).

:meth:`TrajectoryGenerator.generate` = validate the request (shared) -> command-specific
validation -> extract the plan info (shared goal parsing: start pose, goal pose or goal joints)
-> plan the joint path (per command) -> time parameterization (shared). One subclass per motion
type; no ROS here (``industrial_motion.ros.planner`` turns PlanMotion requests into
:class:`MotionRequest` and :class:`MotionPlan` into the response).

* PTP: OMPL (RRTConnect by default) in joint space with FCL collision checks, the vertices
  densified, then time-optimal timing within the joint limits (a synchronised joint motion when
  the straight segment is free).
* LIN: paper Eq. 1-3 (Eq. 2 corrected, see docs/paper.md) line waypoints, IK along the path with branch
  continuity and deviation checks (``path.joint_path``), timing within joint and Cartesian limits
  with the commanded TCP speed.
* CIRC: paper Eq. 4-7 (Eq. 6 corrected, Eq. 7 evaluated directly) arc through an interim point
  or about a centre, same pipeline as LIN.
"""
import abc
import enum
import time
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from industrial_motion.planning.cartesian import arc_waypoints, line_waypoints
from industrial_motion.errors import InvalidInput, MoveItErrorCode, UnreachablePose
from industrial_motion.model.kinematics import fk, fk_batch, solve_ik
from industrial_motion.model.kinematics.pose import check_pose
from industrial_motion.planning.plan_summary import summarize
from industrial_motion.planning.ompl_planner import DEFAULT_PLANNER, OmplPlanner, StartOutOfLimits, check_joint_limits
from industrial_motion.planning.joint_path import joint_path
from industrial_motion.timing.spline import validate_scaling
from industrial_motion.timing.constraints import CartesianConstraint
from industrial_motion.timing.parameterize import time_parameterize
from industrial_motion.timing.trajectory import JointTrajectory, sample_at_period


#: rad, a joint goal this close to the start on every joint is already reached.
AT_GOAL_TOLERANCE = 1e-9
#: Velocity / acceleration scaling used when the request gives 0 (PlanMotion.srv, as MoveIt's default 1.0).
DEFAULT_SCALING = 1.0


class MotionType(enum.IntEnum):
    """srv/PlanMotion.srv motion_type."""

    PTP = 0
    LIN = 1
    CIRC = 2


class AuxMode(enum.IntEnum):
    """srv/PlanMotion.srv circ_aux_mode of a given auxiliary point (AUX_NONE 0 = absent: aux_point None)."""

    INTERIM = 1
    CENTER = 2


class InvalidMotionRequest(InvalidInput):
    """A PlanMotion field is malformed or inconsistent with the motion type."""

    code = MoveItErrorCode.INVALID_GOAL_CONSTRAINTS


@dataclass(frozen=True)
class PlannerConfig:
    """Defaults of the generators (config/planner.yaml, namespace ``motion_planner``).

    Attributes
    ----------
    default_tcp_speed : float, m/s
        LIN/CIRC TCP speed when the request gives 0.
    max_step : float, m
        Largest Cartesian distance between LIN/CIRC waypoints (paper's ΔL).
    max_angle_step : float, rad
        Largest orientation change between LIN/CIRC waypoints.
    default_planning_time : float, s
        PTP time limit when the request gives 0.
    ptp_max_joint_step : float, rad
        PTP vertices are densified so that no joint moves more than this between waypoints.
    output_period : float, s
        The timed trajectory is sampled every ``output_period`` (plus its end) for the
        JointTrajectory sent to the trajectory server. At the bus period (default, 1 ms) the
        server's 1 kHz fine interpolation falls on the samples, so the time-optimal profile is
        played exactly; coarser samples make the quintic overshoot the TOPP acceleration steps
        (measured up to 21 % above the limit at 2 ms for an IRB 120 PTP).
    jerk_limited : bool
        Time the path jerk-limited (continuous acceleration within the robot's ``max_jerk``,
        ``timing.jerk``; default) or time-optimal under velocity and acceleration limits only.
    """

    default_tcp_speed: float = 0.25
    max_step: float = 0.002
    max_angle_step: float = 0.02
    default_planning_time: float = 1.0
    ptp_max_joint_step: float = 0.1
    output_period: float = 0.001
    jerk_limited: bool = True


@dataclass(frozen=True)
class MotionRequest:
    """A planning request in core types (SI units, base frame of the robot model).

    Attributes
    ----------
    motion_type : MotionType
    start_position : (n,) array, rad
    goal_position : (n,) array, rad, or None — joint goal in planning-group order
    base_M_goal : (4, 4) array or None — TCP goal pose in the base frame
    aux_point : (3,) array, m, or None — CIRC interim or centre point in the base frame (None = absent:
        rejected by CIRC; PTP and LIN reject a given one)
    aux_mode : AuxMode
    tcp_speed : float, m/s (0 = default)
    velocity_scaling, acceleration_scaling : float in (0, 1] (0 = 1)
    planner_id : str ("" = RRTConnect)
    planning_time : float, s (0 = default)
    """

    motion_type: MotionType
    start_position: np.ndarray
    goal_position: Optional[np.ndarray] = None
    base_M_goal: Optional[np.ndarray] = None
    aux_point: Optional[np.ndarray] = None
    aux_mode: AuxMode = AuxMode.INTERIM
    tcp_speed: float = 0.0
    velocity_scaling: float = 0.0
    acceleration_scaling: float = 0.0
    planner_id: str = ""
    planning_time: float = 0.0


@dataclass(frozen=True)
class PlanInfo:
    """Goal parsing shared by every generator (Pilz ``PlanningInfo``)."""

    start_position: np.ndarray     # (n,) rad
    base_M_start: np.ndarray       # (4, 4)
    base_M_goal: np.ndarray        # (4, 4)
    goal_position: Optional[np.ndarray]  # (n,) rad when the goal was given in joints
    velocity_scaling: float
    acceleration_scaling: float


@dataclass(frozen=True)
class MotionPlan:
    """A timed plan.

    Attributes
    ----------
    motion_type : MotionType
    trajectory : JointTrajectory — timed waypoints (pos, vel, acc), time_from_start from 0
    tcp_poses : (K, 4, 4) array — TCP pose of each waypoint (the Cartesian path)
    planning_time : float, s — wall time of :meth:`TrajectoryGenerator.generate`
    duration : float, s — trajectory duration
    detail : str — planner used, waypoints, deviations
    warnings : tuple of str — what the limits changed (the speed rule of plan_summary)
    path_length : float, m — TCP path length
    max_tcp_speed : float, m/s — peak TCP speed of the trajectory
    """

    motion_type: MotionType
    trajectory: JointTrajectory
    tcp_poses: np.ndarray
    planning_time: float
    duration: float
    detail: str = ""
    warnings: Tuple[str, ...] = ()
    path_length: float = 0.0
    max_tcp_speed: float = 0.0


def _scaling(name, value):
    """A request scaling: 0 selects DEFAULT_SCALING (PlanMotion.srv), else spline.validate_scaling's (0, 1]."""
    if float(value) == 0.0:
        return DEFAULT_SCALING
    return validate_scaling(name, value, InvalidMotionRequest, f" (0 = {DEFAULT_SCALING})")


class GoalUnreachable(UnreachablePose):
    """The goal pose itself has no IK solution (checked before any waypoint is planned)."""


def _check_goal_reachable(model, base_M_goal, seed):
    """Raise GoalUnreachable (with ``distance``, m, from the reachable set where known) for a goal pose
    without an IK solution within the joint limits; InvalidInput naming ``base_M_goal`` for a malformed one."""
    base_M_goal = check_pose(base_M_goal, "base_M_goal")
    try:
        solve_ik(model, base_M_goal, np.asarray(seed, dtype=float))
    except UnreachablePose as exc:
        p = np.round(np.asarray(base_M_goal, dtype=float)[:3, 3], 4).tolist()
        err = GoalUnreachable(f"goal_pose is unreachable: position {p} m: {exc}")
        err.distance = getattr(exc, "distance", None)
        raise err from None


class TrajectoryGenerator(abc.ABC):
    """Template method for one motion type (subclasses: :class:`PtpGenerator`, :class:`LinGenerator`,
    :class:`CircGenerator`).

    Parameters
    ----------
    model : RobotModel
    scene : CollisionScene
    config : PlannerConfig
    """

    motion_type: MotionType

    def __init__(self, model, scene, config: PlannerConfig):
        self.model = model
        self.scene = scene
        self.config = config

    def generate(self, request: MotionRequest) -> MotionPlan:
        """validate -> command-specific validation -> plan info -> plan -> timing.

        Raises
        ------
        MotionError
            Any subclass; its ``code`` is the MoveIt error code of the response.
        """
        t_begin = time.perf_counter()
        scalings = self._validate(request)
        self._validate_command(request)
        info = self._plan_info(request, scalings)
        if info.goal_position is not None and np.max(np.abs(info.goal_position - info.start_position)) \
                <= AT_GOAL_TOLERANCE:
            # Already there: a one-point trajectory (nothing to execute), as MoveIt returns.
            q = info.start_position[None]
            trajectory = JointTrajectory(self.model.joint_names, np.zeros(1), q, np.zeros_like(q), np.zeros_like(q))
            return MotionPlan(self.motion_type, trajectory, info.base_M_start[None], time.perf_counter() - t_begin,
                              0.0, "start state already at the joint goal")
        positions, constraint, tcp_poses, detail = self._plan(request, info)
        timed = time_parameterize(positions, self.model, info.velocity_scaling, info.acceleration_scaling,
                                  cartesian=constraint, jerk_limited=self.config.jerk_limited)
        samples = sample_at_period(timed.trajectory, self.config.output_period)
        trajectory = JointTrajectory(self.model.joint_names, samples.t - samples.t[0], samples.positions,
                                     samples.velocities, samples.accelerations)
        if tcp_poses is None:  # PTP: the TCP path of the sent trajectory
            tcp_poses = fk_batch(self.model, trajectory.positions)
        summary = summarize(self.model, trajectory, self._commanded_speed(request), info.velocity_scaling)
        return MotionPlan(self.motion_type, trajectory, tcp_poses, time.perf_counter() - t_begin,
                          float(trajectory.duration), detail, summary.warnings, summary.path_length,
                          summary.max_tcp_speed)

    def prepare(self, request: MotionRequest) -> PlanInfo:
        """The validation and goal parsing of :meth:`generate` without planning (used by motion sequences)."""
        scalings = self._validate(request)
        self._validate_command(request)
        return self._plan_info(request, scalings)

    # ------------------------------------------------------------------ shared steps
    def _validate(self, request):
        """Checks every motion type shares: sizes, finiteness, scalings, start within limits, one goal.

        Returns the (velocity, acceleration) scalings, 0 replaced by DEFAULT_SCALING.
        """
        model = self.model
        q0 = model.check_configuration(request.start_position, "start_state.position")
        check_joint_limits(model, "start_state.position", q0, StartOutOfLimits)
        if (request.goal_position is None) == (request.base_M_goal is None):
            raise InvalidMotionRequest("exactly one goal is needed: goal_joint_positions or goal_pose")
        if request.goal_position is not None:
            model.check_configuration(request.goal_position, "goal_joint_positions")
        if request.aux_point is not None and self.motion_type != MotionType.CIRC:
            raise InvalidMotionRequest(f"circ_aux_point is given for a {self.motion_type.name} motion: "
                                       f"only CIRC takes an auxiliary point")
        return (_scaling("velocity_scaling", request.velocity_scaling),
                _scaling("acceleration_scaling", request.acceleration_scaling))

    def _validate_command(self, request):
        """Command-specific checks (default: none)."""

    def _commanded_speed(self, request):
        """TCP speed asked for, m/s, or None when the motion type has none (PTP)."""
        return None

    def _plan_info(self, request, scalings):
        """Shared goal parsing: the start pose, the goal pose (FK of a joint goal); ``scalings`` from _validate."""
        q0 = np.asarray(request.start_position, dtype=float)
        goal_q = None if request.goal_position is None else np.asarray(request.goal_position, dtype=float)
        base_M_goal = fk(self.model, goal_q) if goal_q is not None else np.asarray(request.base_M_goal, float)
        return PlanInfo(q0, fk(self.model, q0), base_M_goal, goal_q, *scalings)

    @abc.abstractmethod
    def _plan(self, request, info):
        """Joint path of the command: (positions (K, n), CartesianConstraint or None, tcp poses or None, detail)."""


class PtpGenerator(TrajectoryGenerator):
    """Joint-space motion planned by OMPL in the collision scene."""

    motion_type = MotionType.PTP

    def _validate_command(self, request):
        if request.planning_time < 0 or not np.isfinite(request.planning_time):
            raise InvalidMotionRequest(f"planning_time = {request.planning_time} s must be >= 0 (0 = default)")

    def joint_waypoints(self, request, info):
        """The densified OMPL joint path (K, n) rad of the request, untimed (used by motion sequences)."""
        return self._plan(request, info)[0]

    def _plan(self, request, info):
        planner = OmplPlanner(self.scene)
        time_limit = request.planning_time or self.config.default_planning_time
        kwargs = dict(planner=request.planner_id or DEFAULT_PLANNER, time_limit=time_limit)
        if info.goal_position is not None:
            result = planner.plan(info.start_position, info.goal_position, **kwargs)
        else:
            result = planner.plan(info.start_position, base_M_goal=info.base_M_goal, **kwargs)
        positions = result.densify(self.config.ptp_max_joint_step)
        unused = (f" (the direct joint segment is collision-free: planner_id '{request.planner_id}' was not run)"
                  if request.planner_id and result.planner == "straight" else "")
        detail = (f"planner {result.planner}{unused}, {len(result.waypoints)} vertices, "
                  f"{result.planning_time * 1e3:.1f} ms sampling")
        return positions, None, None, detail


class _CartesianGenerator(TrajectoryGenerator):
    """Shared LIN/CIRC pipeline: Cartesian waypoints -> IK along the path -> Cartesian-limited timing."""

    def _validate_command(self, request):
        speed = float(request.tcp_speed)
        if not np.isfinite(speed):
            raise InvalidMotionRequest(f"tcp_speed = {speed} m/s is not finite (0 = default)")
        if speed < 0:
            raise InvalidMotionRequest(f"tcp_speed = {speed} m/s must be >= 0 (0 = default)")
        if request.base_M_goal is not None:
            _check_goal_reachable(self.model, request.base_M_goal, request.start_position)

    @abc.abstractmethod
    def _cartesian_path(self, request, info):
        """The CartesianPath of the command."""

    def cartesian_path(self, request, info):
        """The CartesianPath of the request, before IK (used by motion sequences)."""
        return self._cartesian_path(request, info)

    def _commanded_speed(self, request):
        return float(request.tcp_speed) or self.config.default_tcp_speed

    def _plan(self, request, info):
        speed = self._commanded_speed(request)
        cart = self._cartesian_path(request, info)
        jp = joint_path(self.model, cart, info.start_position, self.scene)
        constraint = CartesianConstraint.from_joint_path(jp, speed, self.model.cartesian_limits, self.model)
        detail = (f"{len(jp.positions)} waypoints ({jp.inserted} inserted), path {jp.length:.4f} m, "
                  f"max TCP deviation {jp.max_position_deviation * 1e3:.4f} mm")
        return jp.positions, constraint, jp.poses, detail


class LinGenerator(_CartesianGenerator):
    """Straight TCP line (paper Eq. 1-3)."""

    motion_type = MotionType.LIN

    def _cartesian_path(self, request, info):
        return line_waypoints(info.base_M_start, info.base_M_goal, self.config.max_step,
                              max_angle_step=self.config.max_angle_step)


class CircGenerator(_CartesianGenerator):
    """TCP arc through an interim point or about a centre point (paper Eq. 4-7)."""

    motion_type = MotionType.CIRC

    def _validate_command(self, request):
        super()._validate_command(request)
        if request.aux_point is None:
            raise InvalidMotionRequest("CIRC needs an auxiliary point and none was given: set circ_aux_mode to "
                                       "AUX_INTERIM or AUX_CENTER and circ_aux_point")
        aux = np.asarray(request.aux_point, dtype=float)
        if aux.shape != (3,) or not np.all(np.isfinite(aux)):
            raise InvalidMotionRequest(f"circ_aux_point {aux.tolist()} must be 3 finite values, m")
        if request.aux_mode not in (AuxMode.INTERIM, AuxMode.CENTER):
            raise InvalidMotionRequest(f"circ_aux_mode = {request.aux_mode} must be AUX_INTERIM 1 or AUX_CENTER 2")

    def _cartesian_path(self, request, info):
        aux = np.asarray(request.aux_point, dtype=float)
        key = "interim" if request.aux_mode == AuxMode.INTERIM else "centre"
        return arc_waypoints(info.base_M_start, info.base_M_goal, self.config.max_step,
                             max_angle_step=self.config.max_angle_step, **{key: aux})


GENERATORS = {MotionType.PTP: PtpGenerator, MotionType.LIN: LinGenerator, MotionType.CIRC: CircGenerator}


def make_generators(model, scene, config=PlannerConfig()):
    """One generator per motion type sharing the model, scene and config."""
    return {kind: cls(model, scene, config) for kind, cls in GENERATORS.items()}
