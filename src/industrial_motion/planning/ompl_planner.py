"""Joint-space (PTP) planning with OMPL around the obstacles of a :class:`~industrial_motion.planning.collision.CollisionScene`.

The state space is the real vector space of the planning group with the joint limits as bounds; a state
is valid when it is collision-free (ACM pairs excluded). Motions are checked by a batched motion validator
that samples the straight segment so no joint moves more than the scene's ``motion_resolution`` between
two checked states (the same rule as :meth:`CollisionScene.check_motion`), with FK vectorised over the
segment (KPIECE planners, which need the last valid state of a motion, use OMPL's discrete validator).
RRTConnect is the default planner (as in MoveIt's OMPL pipeline); any of :data:`PLANNERS` may be chosen by
name; optimizing ones (RRTstar, PRMstar, BITstar, FMT, BFMT) minimise joint-space path length for the whole
time limit. The vertices are returned as a piecewise-linear joint path; :meth:`PlanningResult.densify` adds
points so a spline through them stays close to the checked segments. The solution is simplified (OMPL's
``PathSimplifier``: vertex reduction, partial shortcutting, collapsing close vertices; B-spline smoothing on
request) and the simplified path is re-checked at a finer resolution (:data:`FINAL_CHECK_FACTOR`) before it is
returned; if that re-check fails, the unsimplified path is returned instead (it passed the same fine check), or
planning fails.

A PTP whose straight joint-space segment is free (checked at the fine resolution) is returned as that
segment without calling a sampling planner. Goals are joint values or a Cartesian TCP pose, the latter solved
by IK into every valid branch, of which the collision-free one nearest the start (joint-space Euclidean distance, joints unwrapped by 2π
where the limits allow) is planned to.
"""
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from ompl import base as ob, geometric as og, util as ou

from industrial_motion.errors import (InCollision, InvalidInput, JointLimitViolation, MoveItErrorCode,
                                      PlanningFailed, UnreachablePose)
from industrial_motion.model.kinematics import solve_ik
from industrial_motion.model.limits import LIMIT_TOLERANCE

DEFAULT_PLANNER = "RRTConnect"
DEFAULT_TIME_LIMIT = 1.0  # s: planning time budget (MoveIt's default allowed_planning_time is 5 s)
DEFAULT_SIMPLIFY_TIME = 0.1  # s: budget of the path simplifier
FINAL_CHECK_FACTOR = 0.25  # the simplified path is re-checked at motion_resolution * 0.25 rad
#: rad: two analytic IK solutions closer than this on every joint are one configuration (2π-equivalent slots).
ANALYTIC_DUPLICATE_TOLERANCE = 1e-9
#: rad: two numeric (KDL) IK solutions closer than this on every joint are one configuration.
NUMERIC_DUPLICATE_TOLERANCE = 1e-6
#: count: random seeds (besides the start) tried by numeric IK for a pose goal without an analytic solver.
NUMERIC_IK_RANDOM_SEEDS = 15
#: rad: the planner's first / last state must match the start / goal to this on every joint.
ENDPOINT_TOLERANCE = 1e-9
PLANNERS = {
    "RRT": og.RRT, "RRTConnect": og.RRTConnect, "RRTstar": og.RRTstar, "PRM": og.PRM, "PRMstar": og.PRMstar,
    "BITstar": og.BITstar, "FMT": og.FMT, "BFMT": og.BFMT, "KPIECE1": og.KPIECE1, "BKPIECE1": og.BKPIECE1,
    "LBKPIECE1": og.LBKPIECE1,
}
# Not offered: InformedRRTstar and SORRTstar do not return after their time limit with the ompl 2.0.1 wheel
# (measured: still running after 20 s with a 1 s limit), AORRTC returns a zero-length path.
# Planners that ask the motion validator for the last valid state of a motion (the overload a Python
# validator cannot fill): they run with OMPL's own discrete motion validator over the state checker.
_LAST_VALID_PLANNERS = {"KPIECE1", "BKPIECE1", "LBKPIECE1"}
_OPTIMIZING = {"RRTstar", "PRMstar", "BITstar", "FMT", "BFMT"}


class StartInCollision(InCollision):
    """The start configuration collides."""

    code = MoveItErrorCode.START_STATE_IN_COLLISION


class GoalInCollision(InCollision):
    """The goal configuration (or every IK solution of the goal pose) collides."""

    code = MoveItErrorCode.GOAL_IN_COLLISION


class StartOutOfLimits(JointLimitViolation):
    """A start joint is outside its position limits."""

    code = MoveItErrorCode.INVALID_ROBOT_STATE


class GoalOutOfLimits(JointLimitViolation):
    """A goal joint is outside its position limits."""

    code = MoveItErrorCode.GOAL_CONSTRAINTS_VIOLATED


class PlanningTimeout(PlanningFailed):
    """No solution within the time limit."""

    code = MoveItErrorCode.TIMED_OUT


class SimplifiedPathInCollision(PlanningFailed):
    """Neither the simplified nor the raw planner path passed the final fine collision check."""

    code = MoveItErrorCode.INVALID_MOTION_PLAN


@dataclass(frozen=True)
class PlanningResult:
    """A collision-free joint path from the start to the goal.

    Attributes
    ----------
    waypoints : (K, n) array, rad
        Vertices of the piecewise-linear joint path, start and goal included.
    planner : str
        Planner name, or "straight" when the direct segment was free.
    planning_time : float, s
        Wall time of the sampling planner (0 for "straight").
    simplification_time : float, s
    total_time : float, s
        Wall time of :meth:`OmplPlanner.plan`, IK and checks included.
    raw_waypoints : (K0, n) array, rad
        The planner's path before simplification.
    simplified : bool
        True if ``waypoints`` is the simplified path (False when the fine re-check rejected it).
    final_check_resolution : float, rad
        Max joint step at which ``waypoints`` was re-checked collision-free.
    goal_branch : int or None
        IK branch of the goal when it was given as a pose (analytic IK), else None.
    """

    waypoints: np.ndarray
    planner: str
    planning_time: float
    simplification_time: float
    total_time: float
    raw_waypoints: np.ndarray = field(repr=False)
    simplified: bool
    final_check_resolution: float
    goal_branch: Optional[int] = None

    def densify(self, max_step):
        """Waypoints with extra points on each segment so no joint moves more than ``max_step`` rad (M, n)."""
        out = [self.waypoints[:1]]
        for a, b in zip(self.waypoints[:-1], self.waypoints[1:]):
            m = max(1, int(np.ceil(np.max(np.abs(b - a)) / max_step)))
            out.append(a + np.outer(np.arange(1, m) / m, b - a))
            out.append(b[None])
        return np.concatenate(out)


def check_joint_limits(model, name, q, error):
    """Validate one configuration against the position limits; the clipped configuration (n,) rad.

    Values beyond a limit by at most limits.LIMIT_TOLERANCE are accepted and clipped onto it
    (:meth:`RobotModel.clip_to_limits`). Shared by the planner's start/goal checks and the
    trajectory generators' start-state check.

    Parameters
    ----------
    model : RobotModel
    name : str
        Field named in the messages (e.g. "start joint", "start_state.position").
    q : (n,) array, rad
    error : type
        The exception raised for a joint beyond its limits (a JointLimitViolation carrying the
        MoveIt code of the caller's context).

    Raises
    ------
    InvalidInput
        Wrong shape, NaN or inf.
    error
        A joint beyond a limit: names the joint, its value and the limit.
    """
    q = np.asarray(q, dtype=float)
    n = len(model.joint_names)
    if q.shape != (n,):
        raise InvalidInput(f"{name} has shape {q.shape}, expected ({n},)")
    if not np.all(np.isfinite(q)):
        raise InvalidInput(f"{name} contains NaN or inf: {q.tolist()}")
    return model.clip_to_limits(q[None], error, lambda k: name)[0]


def unwrap_into_limits(q, q_reference, lower, upper, tolerance=LIMIT_TOLERANCE):
    """Per joint, the value q_j + 2πk (|k| <= 3) within [lower, upper] nearest q_reference_j; None if none is.

    Parameters
    ----------
    q, q_reference, lower, upper : (n,) arrays, rad
    """
    cand = np.asarray(q, float)[:, None] + 2.0 * np.pi * np.arange(-3, 4)[None, :]
    inside = (cand >= np.asarray(lower)[:, None] - tolerance) & (cand <= np.asarray(upper)[:, None] + tolerance)
    if not np.all(inside.any(axis=1)):
        return None
    dist = np.where(inside, np.abs(cand - np.asarray(q_reference, float)[:, None]), np.inf)
    return np.clip(cand[np.arange(len(cand)), np.argmin(dist, axis=1)], lower, upper)


def _check_planner_request(planner, time_limit, q_goal, base_M_goal):
    """The time limit (s) as a float; InvalidInput for an unknown planner, a limit <= 0 or not finite,
    or not exactly one of a joint goal and a pose goal."""
    if planner not in PLANNERS:
        raise InvalidInput(f"planner '{planner}' is not one of {sorted(PLANNERS)}")
    time_limit = float(time_limit)
    if not np.isfinite(time_limit) or time_limit <= 0:
        raise InvalidInput(f"time_limit must be a finite value > 0 s, got {time_limit}")
    if (q_goal is None) == (base_M_goal is None):
        raise InvalidInput("plan needs exactly one goal: joint values q_goal or a pose base_M_goal")
    return time_limit


class _BatchedMotionValidator(ob.MotionValidator):
    """OMPL motion validator that checks a whole segment with one batched collision query."""

    def __init__(self, si, scene, n):
        super().__init__(si)
        self._scene, self._n = scene, n

    def checkMotion(self, s1, s2, *last_valid):
        a = np.array([s1[i] for i in range(self._n)])
        b = np.array([s2[i] for i in range(self._n)])
        return self._scene.check_motion(a, b).valid


class OmplPlanner:
    """Joint-space planner for one scene.

    Parameters
    ----------
    scene : CollisionScene
        Robot model, obstacles and ACM; ``scene.motion_resolution`` is the motion-check resolution (rad).
    log_level : int, optional
        OMPL console log level (default ``ompl.util.LOG_WARN``; OMPL's log level is process-wide).
    """

    def __init__(self, scene, log_level=ou.LOG_WARN):
        self.scene = scene
        self.model = scene.model
        ou.setLogLevel(log_level)

    # ------------------------------------------------------------------ checks

    def _check_limits(self, name, q, error):
        return check_joint_limits(self.model, name, q, error)

    def _check_free(self, name, q, error):
        contacts = self.scene.contacts(q)
        if contacts:
            pairs = ", ".join(f"{c.body1}-{c.body2}" for c in contacts)
            raise error(f"{name} {np.round(q, 6).tolist()} is in collision: {pairs}")

    # ------------------------------------------------------------------ goals

    def goal_from_pose(self, base_M_tip, q_start):
        """Collision-free IK solution of ``base_M_tip`` (4, 4) nearest ``q_start`` (n,): (q (n,), branch or None).

        Every valid analytic branch is considered (numeric IK from the start and from seeded random
        configurations for robots without an analytic solver); each solution is shifted by multiples of 2π
        per joint to the value nearest the start that is within the limits.

        Raises
        ------
        UnreachablePose
            No IK solution within the joint limits.
        GoalInCollision
            Every solution within the limits collides.
        """
        candidates = self._ik_candidates(np.asarray(base_M_tip, dtype=float), q_start)
        if not candidates:
            why, distance = self._why_unreachable(base_M_tip, q_start)
            err = UnreachablePose(f"goal pose position {np.round(base_M_tip[:3, 3], 6).tolist()} m has no IK "
                                  f"solution within the joint limits{why}")
            err.distance = distance
            raise err
        candidates.sort(key=lambda c: float(np.linalg.norm(c[0] - q_start)))
        Q = np.stack([c[0] for c in candidates])
        hits = self.scene.in_collision_batch(Q)
        for (q, branch), hit in zip(candidates, hits):
            if not hit:
                return q, branch
        raise GoalInCollision(f"goal pose position {np.round(base_M_tip[:3, 3], 6).tolist()} m: all "
                              f"{len(candidates)} IK solutions within the limits are in collision")

    def _unwrap_into_limits(self, q, q_start):
        """q shifted by 2πk per joint to the value nearest q_start within the limits, or None if a joint has none."""
        return unwrap_into_limits(q, q_start, self.model.lower, self.model.upper)

    def _why_unreachable(self, base_M_tip, q_start):
        """(": <reason>", distance m) from the analytic solver: how far the wrist centre is out of
        reach (distance > 0), or that only branches outside the joint limits exist (0); ("", None)
        for a robot without one."""
        analytic = self.model.derived.analytic_ik
        if analytic is None:
            return "", None
        try:
            analytic.nearest(base_M_tip, q_start)
        except UnreachablePose as exc:
            return f": {exc}", getattr(exc, "distance", None)
        return "", None

    def _ik_candidates(self, base_M_tip, q_start):
        """IK solutions of ``base_M_tip`` unwrapped towards ``q_start``: list of (q (n,) rad, branch or None)."""
        out = []
        analytic = self.model.derived.analytic_ik
        if analytic is not None:
            sol = analytic.solve(base_M_tip)
            for q, valid, branch in zip(sol.q, sol.valid, sol.branch):
                if valid:
                    q = self._unwrap_into_limits(np.asarray(q, float), q_start)
                    # the 2π-equivalent slots of a branch unwrap to the same configuration: keep it once
                    if q is not None and not any(np.allclose(q, c[0], atol=ANALYTIC_DUPLICATE_TOLERANCE)
                                                 for c in out):
                        out.append((q, int(branch)))
            return out
        rng = np.random.default_rng(0)
        seeds = [q_start] + list(rng.uniform(self.model.lower, self.model.upper,
                                             size=(NUMERIC_IK_RANDOM_SEEDS, len(q_start))))
        for seed in seeds:
            try:
                q = solve_ik(self.model, base_M_tip, seed)
            except UnreachablePose:
                continue
            q = self._unwrap_into_limits(np.asarray(q, float), q_start)
            if q is not None and not any(np.allclose(q, c[0], atol=NUMERIC_DUPLICATE_TOLERANCE) for c in out):
                out.append((q, None))
        return out

    # ------------------------------------------------------------------ planning

    def plan(self, q_start, q_goal=None, *, base_M_goal=None, planner=DEFAULT_PLANNER, time_limit=DEFAULT_TIME_LIMIT,
             simplify=True, simplify_time=DEFAULT_SIMPLIFY_TIME, allow_straight=True):
        """Plan a collision-free joint path from ``q_start`` to a joint goal or a TCP pose goal.

        Parameters
        ----------
        q_start : (n,) array, rad
        q_goal : (n,) array, rad, optional
            Joint goal (exactly one of ``q_goal`` / ``base_M_goal``).
        base_M_goal : (4, 4) array, optional
            TCP goal pose in the base frame; see :meth:`goal_from_pose`.
        planner : str
            One of :data:`PLANNERS` (default "RRTConnect").
        time_limit : float, s
            Planning time budget; optimizing planners (RRTstar, BITstar, ...) use all of it.
        simplify : bool or str
            True / "shortcut" (default): OMPL's vertex reduction, partial shortcutting and collapsing of
            close vertices; "full": ``PathSimplifier.simplify`` (adds B-spline smoothing) within
            ``simplify_time``; False: none. The result is then re-checked at the fine resolution.
        simplify_time : float, s
        allow_straight : bool
            Return the straight segment without a sampling planner when it is free (default True).

        Returns
        -------
        PlanningResult

        Raises
        ------
        StartOutOfLimits, GoalOutOfLimits, StartInCollision, GoalInCollision, UnreachablePose
            Before any planning.
        PlanningTimeout
            No exact solution within ``time_limit``.
        SimplifiedPathInCollision
            The final fine collision re-check rejected both the simplified and the raw path.
        InvalidInput
            Unknown planner name, non-positive time limit, both or neither goal.
        """
        t_begin = time.perf_counter()
        time_limit = _check_planner_request(planner, time_limit, q_goal, base_M_goal)
        q_start, q_goal, branch = self._checked_start_and_goal(q_start, q_goal, base_M_goal)
        fine = self.scene.motion_resolution * FINAL_CHECK_FACTOR
        if allow_straight and self.scene.check_motion(q_start, q_goal, fine).valid:
            path = np.stack([q_start, q_goal])
            return PlanningResult(path, "straight", 0.0, 0.0, time.perf_counter() - t_begin, path, False, fine,
                                  branch)
        raw, simplified, t_plan, t_simp = self._solve(q_start, q_goal, planner, time_limit, simplify, simplify_time)
        for path, is_simplified in ((simplified, True), (raw, False)):
            if path is None:
                continue
            if self.scene.check_path(path, fine) is None:
                return PlanningResult(path, planner, t_plan, t_simp, time.perf_counter() - t_begin, raw,
                                      is_simplified, fine, branch)
        raise SimplifiedPathInCollision(
            f"{planner} path failed the final collision re-check at {fine:g} rad (simplified and raw)")

    def _checked_start_and_goal(self, q_start, q_goal, base_M_goal):
        """Start and goal (n,) rad within the limits and free, and the goal's analytic branch (None for a joint goal).

        Raises StartOutOfLimits, StartInCollision, GoalOutOfLimits, GoalInCollision, UnreachablePose.
        """
        q_start = self._check_limits("start joint", q_start, StartOutOfLimits)
        self._check_free("start configuration", q_start, StartInCollision)
        if q_goal is None:
            q_goal, branch = self.goal_from_pose(base_M_goal, q_start)
            return q_start, q_goal, branch
        q_goal = self._check_limits("goal joint", q_goal, GoalOutOfLimits)
        self._check_free("goal configuration", q_goal, GoalInCollision)
        return q_start, q_goal, None

    def _solve(self, q_start, q_goal, planner_name, time_limit, simplify, simplify_time):
        n = len(q_start)
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for j in range(n):
            bounds.setLow(j, float(self.model.lower[j]))
            bounds.setHigh(j, float(self.model.upper[j]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        si = setup.getSpaceInformation()
        scene = self.scene

        def is_valid(state):
            return not scene.in_collision(np.array([state[j] for j in range(n)]))

        setup.setStateValidityChecker(is_valid)
        # resolution as a fraction of the space extent: an L2 step of motion_resolution bounds every joint step.
        si.setStateValidityCheckingResolution(self.scene.motion_resolution / space.getMaximumExtent())
        if planner_name not in _LAST_VALID_PLANNERS:
            validator = _BatchedMotionValidator(si, scene, n)
            si.setMotionValidator(validator)
        start, goal = space.allocState(), space.allocState()
        for j in range(n):
            start[j], goal[j] = float(q_start[j]), float(q_goal[j])
        setup.setStartAndGoalStates(start, goal)
        if planner_name in _OPTIMIZING:
            setup.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        setup.setPlanner(PLANNERS[planner_name](si))
        setup.setup()
        t0 = time.perf_counter()
        status = setup.solve(time_limit)
        t_plan = time.perf_counter() - t0
        if not setup.haveExactSolutionPath():
            raise PlanningTimeout(f"{planner_name} found no solution within the time limit of {time_limit:g} s "
                                  f"(status: {status})")
        path = setup.getSolutionPath()
        raw = self._to_array(path, n)
        if len(raw) < 2 or not (np.allclose(raw[0], q_start, atol=ENDPOINT_TOLERANCE)
                                and np.allclose(raw[-1], q_goal, atol=ENDPOINT_TOLERANCE)):
            raise PlanningFailed(f"{planner_name} returned a path that does not join the start and the goal "
                                 f"({len(raw)} states)")
        simplified, t_simp = None, 0.0
        if simplify:
            t0 = time.perf_counter()
            simplifier = og.PathSimplifier(si)
            if simplify == "full":
                simplifier.simplify(path, float(simplify_time))
            else:
                # shortcutting only: vertex reduction, partial shortcuts, collapsing close vertices
                simplifier.reduceVertices(path)
                simplifier.partialShortcutPath(path)
                simplifier.reduceVertices(path)
                simplifier.collapseCloseVertices(path)
            t_simp = time.perf_counter() - t0
            simplified = self._to_array(path, n)
        return raw, simplified, t_plan, t_simp

    @staticmethod
    def _to_array(path, n):
        return np.array([[path.getState(i)[j] for j in range(n)] for i in range(path.getStateCount())])
