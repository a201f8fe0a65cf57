"""TrajectoryExecutor: control_msgs rejections, JTC timing semantics, replacement, stop, scaling, tolerances.

The played setpoint stream is reconstructed from the streamed rows with the bridge rule (a chunk
replaces everything at or after its first cycle) by an independent dict, not by SetpointBuffer.
"""
import numpy as np
import pytest

from industrial_motion.model.limits import JointLimits
from industrial_motion.execution.config import ControllerConfig
from industrial_motion.execution.executor import TrajectoryExecutor
from industrial_motion.execution.goal import GoalPoint, GoalStatus, JointToleranceSpec, TrajectoryGoal
from industrial_motion.hardware.buffer import SetpointBuffer
from industrial_motion.errors import FollowJointTrajectoryErrorCode as Code
from industrial_motion.errors import InvalidInput, TrajectoryRejected

NAMES = ("j1", "j2", "j3")
PERIOD = 0.001
LIMITS = JointLimits(np.array([2.0, 2.0, 3.0]), np.array([10.0, 10.0, 20.0]), np.full(3, -3.0), np.full(3, 3.0))
CONFIG = ControllerConfig(period=PERIOD)
TOL = 1 + CONFIG.acceleration_limit_tolerance


def quintic(t, T, delta):
    """Rest-to-rest quintic (paper Eq. 11, corrected, see docs/paper.md) and its derivatives, s -> rad."""
    s = np.clip(t / T, 0.0, 1.0)
    p = delta * (10 * s**3 - 15 * s**4 + 6 * s**5)
    v = delta * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    a = delta * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    return p, v, a


def quintic_goal(delta, T=1.0, k=11, names=NAMES, start_time=None, q0=np.zeros(3), with_derivatives=True):
    delta = np.asarray(delta, float)
    pts = []
    for t in np.linspace(0.0, T, k):
        p, v, a = (np.multiply.outer(x, [1.0]).ravel() for x in quintic(t, T, 1.0))
        pos = q0[:len(delta)] + delta * p
        vel = delta * v if with_derivatives else ()
        acc = delta * a if with_derivatives else ()
        pts.append(GoalPoint(float(t), tuple(pos), tuple(vel), tuple(acc)))
    return TrajectoryGoal(tuple(names), tuple(pts), start_time)


class Runner:
    """Steps an executor cycle by cycle, tracking the actual = desired (ideal drive) and the played stream."""

    def __init__(self, q0=np.zeros(3), cycle=0, config=CONFIG, limits=LIMITS):
        self.ex = TrajectoryExecutor(NAMES, limits, config, cycle, q0)
        self.cycle = cycle
        self.stream = {}
        self.chunks = []
        self.outcomes = []
        self.actual_offset = np.zeros(3)
        self.requested = {}  # trajectory id -> first cycle of its first chunk (the hardware's report)
        self.flush()  # the node sends the initial hold chunk at start-up

    def step(self, m=1):
        for _ in range(m):
            self.flush()
            self.report_starts()
            p, v, _ = self.ex.desired(self.cycle)
            self.ex.update(self.cycle, p + self.actual_offset, v)
            self.outcomes += self.ex.take_outcomes()
            self.cycle += 1

    def report_starts(self):
        """An on-time hardware: row 0 of each trajectory plays at the cycle asked for."""
        for tid, first in list(self.requested.items()):
            if first <= self.cycle:
                self.ex.note_start(tid, first, first)
                del self.requested[tid]

    def flush(self):
        rows = self.ex.setpoint_rows(self.cycle)
        if rows is not None:
            self.requested.setdefault(rows.trajectory_id, rows.first_cycle)
            self.chunks.append(rows)
            for c in [c for c in self.stream if c >= rows.first_cycle]:
                del self.stream[c]
            for i in range(rows.positions.shape[0]):
                self.stream[rows.first_cycle + i] = (rows.positions[i], rows.velocities[i], rows.accelerations[i])

    def played(self, c0, c1):
        rows = [self.stream[c] for c in range(c0, c1)]
        return tuple(np.array([r[i] for r in rows]) for i in range(3))


class BufferedRunner:
    """The executor on the real SetpointBuffer: chunks reach the buffer ``transport(k)`` cycles after
    the k-th was made, in order (the ROS transport), the buffer plays one row per cycle, the drive follows the
    played setpoint exactly, and the hardware's report (HardwareStatus.started_*, delivery margin)
    reaches the executor ``report_delay`` cycles late."""

    def __init__(self, transport, report_delay=10, q0=np.zeros(3), config=CONFIG):
        self.ex = TrajectoryExecutor(NAMES, LIMITS, config, 0, q0)
        self.buffer = SetpointBuffer(NAMES, PERIOD, LIMITS.max_acceleration)
        self.transport, self.report_delay = transport, report_delay
        self.cycle, self.sent, self.in_transit, self.reports = 0, 0, [], []
        self.played, self.outcomes = [], []
        self.q, self.qd = q0.copy(), np.zeros(3)
        self.goal_chunks = {}   # trajectory id -> (first_cycle, first row) of its first chunk

    def send(self):
        rows = self.ex.setpoint_rows(self.cycle)
        if rows is not None:
            self.goal_chunks.setdefault(rows.trajectory_id, (rows.first_cycle, rows.positions[0]))
            # One TCP connection: a chunk never overtakes the one before it.
            due = max([self.cycle + self.transport(self.sent)] + [d for d, _ in self.in_transit])
            self.in_transit.append((due, rows))
            self.sent += 1

    def step(self, m=1):
        for _ in range(m):
            self.send()
            self._hardware_cycle()
            self.reports.append((self.cycle, self.buffer.status_fields()))
            while self.reports and self.reports[0][0] + self.report_delay <= self.cycle:
                status_cycle, status = self.reports.pop(0)
                for start in zip(status["started_trajectory_ids"], status["started_first_cycles"],
                                 status["started_cycles"]):
                    self.ex.note_start(*start)
                self.ex.note_cycle_offset(status_cycle, status["cycle_offset"])
            self.ex.update(self.cycle, self.q, self.qd)
            self.outcomes += self.ex.take_outcomes()
            self.cycle += 1

    def _hardware_cycle(self):
        """The hardware's part of a cycle: chunks due arrive in the buffer, one setpoint is played."""
        for due, rows in [x for x in self.in_transit if x[0] <= self.cycle]:
            self.buffer.write_chunk(rows.first_cycle, rows.positions, rows.velocities, rows.trajectory_id)
            self.in_transit.remove((due, rows))
        sp = self.buffer.next_setpoint(self.cycle, self.q, self.qd)
        self.q, self.qd = sp.position, sp.velocity
        self.played.append(sp)

    def step_without_the_node(self):
        """One cycle of the hardware while the node is descheduled: nothing sent, no supervision."""
        self._hardware_cycle()
        self.cycle += 1

    def first_rows_of_goals(self):
        """(first_cycle, first row) of the first chunk of every goal (trajectory id != 0), in id order."""
        return [self.goal_chunks[tid] for tid in sorted(self.goal_chunks) if tid != 0]

    def played_arrays(self):
        return np.array([sp.position for sp in self.played]), np.array([sp.velocity for sp in self.played])


def assert_continuous_within_limits(p, v, a):
    """No velocity step beyond amax*T, no position step beyond the velocities, |a| within limits."""
    assert np.all(np.abs(np.diff(v, axis=0)) <= LIMITS.max_acceleration * TOL * PERIOD + 1e-12)
    assert np.all(np.abs(a) <= LIMITS.max_acceleration * TOL + 1e-9)
    dp = np.diff(p, axis=0) / PERIOD
    np.testing.assert_allclose(dp, 0.5 * (v[1:] + v[:-1]), atol=LIMITS.max_acceleration.max() * PERIOD)


# ---------------------------------------------------------------------------- rejections
@pytest.mark.parametrize("goal, code, words", [
    (TrajectoryGoal(("j1", "x"), (GoalPoint(1.0, (0.1, 0.1)),)), Code.INVALID_JOINTS, ["joint_names[1]", "'x'"]),
    (TrajectoryGoal(("j1", "j1"), (GoalPoint(1.0, (0.1, 0.1)),)), Code.INVALID_JOINTS, ["joint_names[1]", "duplicates"]),
    (TrajectoryGoal((), (GoalPoint(1.0, ()),)), Code.INVALID_JOINTS, ["joint_names", "empty"]),
    (TrajectoryGoal(("j1",), (GoalPoint(1.0, (0.1,)), GoalPoint(1.0, (0.2,)))), Code.INVALID_GOAL,
     ["points[1].time_from_start", "not greater"]),
    (TrajectoryGoal(("j1",), (GoalPoint(1.0, (float("nan"),)),)), Code.INVALID_GOAL, ["points[0].positions[0]", "j1"]),
    (TrajectoryGoal(("j1", "j2"), (GoalPoint(1.0, (0.1,)),)), Code.INVALID_GOAL, ["points[0].positions", "1 values"]),
    (TrajectoryGoal(("j1",), (GoalPoint(1.0, (0.1,), (0.0, 0.0)),)), Code.INVALID_GOAL, ["points[0].velocities"]),
    (TrajectoryGoal(("j1",), (GoalPoint(1.0, (0.1,), (0.0,)), GoalPoint(2.0, (0.2,)))), Code.INVALID_GOAL,
     ["points[1].velocities", "empty"]),
    (TrajectoryGoal(("j1",), (GoalPoint(-1.0, (0.1,)),)), Code.INVALID_GOAL, ["time_from_start", ">= 0"]),
    (TrajectoryGoal(("j1",), (GoalPoint(1.0, (3.5,)),)), Code.INVALID_GOAL, ["j1 position", "upper limit 3"]),
    (TrajectoryGoal(("j2",), (GoalPoint(0.5, (2.0,)),)), Code.INVALID_GOAL, ["j2 velocity", "limit 2 rad/s"]),
    (TrajectoryGoal(("j1",), (GoalPoint(1.0, (0.1,)),), path_tolerance=(JointToleranceSpec("zz", 0.1),)),
     Code.INVALID_JOINTS, ["path_tolerance[0].name", "'zz'"]),
    (TrajectoryGoal(("j1",), (GoalPoint(1.0, (0.1,)),), start_time=-5.0), Code.OLD_HEADER_TIMESTAMP,
     ["header.stamp", "past"]),
    (TrajectoryGoal(("j1",), (GoalPoint(0.0, (0.0,)),)), Code.INVALID_GOAL, ["points", "future"]),
])
def test_rejects_invalid_goal_with_control_msgs_code_and_field_name(goal, code, words):
    run = Runner(cycle=1000)
    run.step(5)
    before = run.ex.desired(run.cycle + 50)
    with pytest.raises(TrajectoryRejected) as info:
        run.ex.submit(goal, run.cycle)
    assert info.value.result_code == code
    for word in words:
        assert word in str(info.value)
    after = run.ex.desired(run.cycle + 50)
    assert all(np.array_equal(x, y) for x, y in zip(before, after))


def test_limit_rejection_reports_the_time_of_the_first_bad_sample():
    run = Runner()
    # A quintic 0 -> 1 rad in 0.5 s peaks at 1.875 * 2 = 3.75 rad/s at t = 0.25 s; j1's limit 2 rad/s
    # (+ velocity_limit_tolerance) is first exceeded where 60 s^2 (1 - s)^2 = 2.04: s (1 - s) = 0.18439,
    # s = 0.24453, t = 0.1223 s (sampled on the 1 ms grid: 0.1220 or 0.1230 s).
    with pytest.raises(TrajectoryRejected, match=r"t = 0\.12[23]0 s from the trajectory start: j1 velocity"):
        run.ex.submit(quintic_goal([1.0], T=0.5, names=("j1",), start_time=0.1), 0)


# ---------------------------------------------------------------------------- following
def test_future_start_time_delays_and_desired_equals_the_quintic():
    run = Runner()
    t_goal = 0.3
    run.ex.submit(quintic_goal([0.4, -0.3, 0.2], T=1.0, start_time=t_goal), run.cycle)
    run.step(1500)
    p, v, a = run.played(1, 1500)
    t = np.arange(1, 1500) * PERIOD
    qp, qv, qa = quintic(t - t_goal, 1.0, 1.0)
    delta = np.array([0.4, -0.3, 0.2])
    np.testing.assert_allclose(p, np.outer(qp, delta), atol=1e-9)
    np.testing.assert_allclose(v, np.outer(qv, delta), atol=1e-7)
    np.testing.assert_allclose(a, np.outer(qa, delta), atol=1e-5)
    assert np.all(p[t < t_goal] == 0.0)
    assert [o.status for o in run.outcomes] == [GoalStatus.SUCCEEDED]


def test_start_time_now_plays_from_the_replacement_cycle_without_a_jump():
    run = Runner()
    run.step(10)
    run.ex.submit(quintic_goal([0.3, 0.3, 0.3]), run.cycle)
    run.step(1200)
    p, v, a = run.played(1, 1200)
    first_move = np.argmax(np.any(v != 0, axis=1)) + 1
    assert first_move == 10 + CONFIG.start_delay_cycles + 1
    assert_continuous_within_limits(p, v, a)
    np.testing.assert_allclose(p[-1], 0.3, atol=1e-12)


def test_points_in_the_past_are_dropped():
    run = Runner(cycle=1000)  # now = 1.0 s
    # Started at 0 s: the points at 0, 0.5 and 1.0 s are in the past and dropped (they are beyond
    # the joint limits, so using any of them would be rejected); the motion bridges to 1.5 s.
    far = (5.0, 5.0, 5.0)
    goal = TrajectoryGoal(NAMES, (GoalPoint(0.0, far), GoalPoint(0.5, far), GoalPoint(1.0, far),
                                  GoalPoint(1.5, (0.1, 0, 0)), GoalPoint(2.0, (0.2, 0, 0))), start_time=0.0)
    run.ex.submit(goal, run.cycle)
    run.step(1200)
    p, v, a = run.played(1001, 2200)
    t = np.arange(1001, 2200) * PERIOD
    assert_continuous_within_limits(p, v, a)
    np.testing.assert_allclose(p[np.argmin(np.abs(t - 1.5))], [0.1, 0, 0], atol=1e-12)
    assert np.all(np.abs(v[t >= 2.0]) < 1e-12) and np.allclose(p[t >= 2.0], [0.2, 0, 0], atol=1e-12)
    assert np.all(v[(t > 1.02) & (t < 1.99), 0] > 0)


def test_subset_of_joints_holds_the_others_and_any_order_is_accepted():
    run = Runner(q0=np.array([0.1, 0.2, 0.3]))
    goal = quintic_goal([0.5, -0.5], names=("j3", "j1"), start_time=0.05, q0=np.array([0.3, 0.1]))
    run.ex.submit(goal, run.cycle)
    run.step(1300)
    p, _, _ = run.played(1, 1300)
    assert np.all(p[:, 1] == 0.2)
    np.testing.assert_allclose(p[-1], [0.1 - 0.5, 0.2, 0.3 + 0.5], atol=1e-12)


def test_positions_only_goal_is_interpolated_with_continuous_velocity():
    run = Runner()
    goal = quintic_goal([0.5, 0.2, -0.2], T=1.5, k=6, with_derivatives=False)
    run.ex.submit(goal, run.cycle)
    run.step(1700)
    p, v, a = run.played(1, 1700)
    assert_continuous_within_limits(p, v, a)
    np.testing.assert_allclose(p[-1], [0.5, 0.2, -0.2], atol=1e-12)


# ---------------------------------------------------------------------------- replacement
def test_replacement_mid_motion_is_continuous_in_position_velocity_and_acceleration():
    run = Runner()
    run.ex.submit(quintic_goal([1.0, 1.0, 1.0], T=1.2), run.cycle)
    run.step(500)
    c_switch = run.cycle + CONFIG.start_delay_cycles
    old_p, old_v, old_a = run.ex.desired(c_switch)
    new = TrajectoryGoal(NAMES, (GoalPoint(0.5, (0.8, 0.7, 0.6)), GoalPoint(1.5, (0.5, 0.9, 0.2))))
    run.ex.submit(new, run.cycle)
    run.step(1800)
    p, v, a = run.played(1, 2300)
    assert_continuous_within_limits(p, v, a)
    k = c_switch - 1
    np.testing.assert_allclose(p[k], old_p, atol=1e-12)
    # Acceleration continuous across the switch: the step is what one cycle of jerk gives elsewhere.
    jumps = np.abs(np.diff(a, axis=0))
    assert np.max(jumps[k - 1:k + 2]) <= 1.5 * np.max(np.delete(jumps, range(k - 1, k + 2), axis=0)) + 1e-9
    np.testing.assert_allclose(p[-1], [0.5, 0.9, 0.2], atol=1e-12)
    statuses = [(o.goal_id, o.status) for o in run.outcomes]
    assert statuses == [(1, GoalStatus.PREEMPTED), (2, GoalStatus.SUCCEEDED)]


# ---------------------------------------------------------------------------- stops
def test_cancel_stops_along_the_path_within_limits_then_holds():
    run = Runner()
    direction = np.array([1.0, -0.6, 0.4])
    gid = run.ex.submit(quintic_goal(direction, T=1.0), run.cycle)
    run.step(400)
    run.ex.cancel(gid, run.cycle)
    run.step(1000)
    p, v, a = run.played(1, 1400)
    assert_continuous_within_limits(p, v, a)
    # Stopped on the straight joint-space path of the goal, before its end, and at rest.
    u = p @ direction / (direction @ direction)
    assert np.max(np.abs(p - np.outer(u, direction))) < 1e-9
    assert 0.3 < u[-1] < 0.99 and np.all(v[-200:] == 0.0)
    assert np.all(np.diff(u) >= -1e-12)  # no reversal
    assert run.outcomes[0].status is GoalStatus.PREEMPTED


def test_empty_trajectory_stops_the_running_goal_and_succeeds_at_rest():
    run = Runner()
    run.ex.submit(quintic_goal([1.0, 0, 0], T=1.0), run.cycle)
    run.step(300)
    gid = run.ex.submit(TrajectoryGoal((), ()), run.cycle)
    run.step(800)
    p, v, a = run.played(1, 1100)
    assert_continuous_within_limits(p, v, a)
    assert p[-1, 0] < 0.95 and np.all(v[-100:] == 0)
    assert [(o.goal_id, o.status) for o in run.outcomes] == [(1, GoalStatus.PREEMPTED), (gid, GoalStatus.SUCCEEDED)]


def test_path_tolerance_violation_aborts_and_stops():
    run = Runner()
    tol = (JointToleranceSpec("j2", position=0.05),)
    goal = quintic_goal([0.5, 0.5, 0.5], T=1.0)
    goal = TrajectoryGoal(goal.joint_names, goal.points, None, path_tolerance=tol)
    run.ex.submit(goal, run.cycle)
    run.step(300)
    run.actual_offset = np.array([0.0, 0.06, 0.0])
    run.step(800)
    out = run.outcomes[0]
    assert out.status is GoalStatus.ABORTED and out.error_code == Code.PATH_TOLERANCE_VIOLATED
    assert "j2 position error 0.06" in out.error_string and "0.05 rad" in out.error_string
    p, v, a = run.played(1, 1100)
    assert_continuous_within_limits(p, v, a)
    assert np.all(v[-100:] == 0) and p[-1, 0] < 0.49


def test_goal_tolerance_violated_after_goal_time_tolerance():
    run = Runner()
    goal = quintic_goal([0.5, 0, 0], T=0.6)
    goal = TrajectoryGoal(goal.joint_names, goal.points, None, goal_tolerance=(JointToleranceSpec("j1", 0.001),),
                          goal_time_tolerance=0.2)
    run.ex.submit(goal, run.cycle)
    run.step(400)
    run.actual_offset = np.array([0.002, 0.0, 0.0])
    run.step(400)
    assert not run.outcomes  # not yet: within goal_time_tolerance after the end (0.61 s)
    run.step(400)
    out = run.outcomes[0]
    assert out.status is GoalStatus.ABORTED and out.error_code == Code.GOAL_TOLERANCE_VIOLATED
    assert "j1 position error 0.002" in out.error_string
    end_cycle = (0.6 + CONFIG.start_delay) / PERIOD
    assert run.cycle > end_cycle + 200


def test_path_tolerance_minus_one_disables_the_check():
    run = Runner()
    goal = quintic_goal([0.5, 0, 0], T=0.6)
    goal = TrajectoryGoal(goal.joint_names, goal.points, None,
                          path_tolerance=tuple(JointToleranceSpec(n, -1.0) for n in NAMES),
                          goal_tolerance=tuple(JointToleranceSpec(n, -1.0, -1.0) for n in NAMES))
    run.ex.submit(goal, run.cycle)
    run.actual_offset = np.array([1.0, 1.0, 1.0])
    run.step(700)
    assert [o.status for o in run.outcomes] == [GoalStatus.SUCCEEDED]


# ---------------------------------------------------------------------------- speed scaling
def test_speed_scaling_slows_the_motion_without_a_velocity_jump_and_keeps_the_path():
    ref = Runner()
    ref.ex.submit(quintic_goal([1.0, 0.5, -0.5], T=1.0), ref.cycle)
    ref.step(1200)
    run = Runner()
    run.ex.submit(quintic_goal([1.0, 0.5, -0.5], T=1.0), run.cycle)
    run.step(300)
    run.ex.set_speed_scaling(0.5, run.cycle)
    run.step(2000)
    p, v, a = run.played(1, 2300)
    assert_continuous_within_limits(p, v, a)
    rp, rv, _ = ref.played(1, 1200)
    end = np.argmax(np.all(np.abs(v) < 1e-12, axis=1) & (np.arange(len(v)) > 50))
    ref_end = np.argmax(np.all(np.abs(rv) < 1e-12, axis=1) & (np.arange(len(rv)) > 50))
    assert ref_end > 0
    assert end > ref_end + 300
    # Same joint path: every scaled position lies on the reference path (straight line here).
    d = np.array([1.0, 0.5, -0.5])
    u = p @ d / (d @ d)
    assert np.max(np.abs(p - np.outer(u, d))) < 1e-9
    np.testing.assert_allclose(p[-1], d, atol=1e-12)
    # After the ramp, velocity is half the reference velocity at the same path point.
    i = 700
    j = np.argmin(np.abs(rp @ d / (d @ d) - u[i]))
    np.testing.assert_allclose(v[i], 0.5 * rv[j], rtol=0.02)


def test_speed_scaling_zero_pauses_and_one_resumes():
    run = Runner()
    run.ex.submit(quintic_goal([1.0, 0, 0], T=1.0), run.cycle)
    run.step(300)
    run.ex.set_speed_scaling(0.0, run.cycle)
    run.step(800)
    p1, v1, _ = run.played(run.cycle - 100, run.cycle)
    assert np.all(v1 == 0) and np.all(p1 == p1[0])
    run.ex.set_speed_scaling(1.0, run.cycle)
    run.step(1500)
    p, v, a = run.played(1, run.cycle)
    assert_continuous_within_limits(p, v, a)
    np.testing.assert_allclose(p[-1], [1.0, 0, 0], atol=1e-12)
    assert [o.status for o in run.outcomes] == [GoalStatus.SUCCEEDED]


def test_speed_scaling_outside_zero_one_is_rejected():
    with pytest.raises(InvalidInput, match="speed_scaling"):
        Runner().ex.set_speed_scaling(1.5, 0)


# ---------------------------------------------------------------------------- streaming
def test_setpoints_are_streamed_in_chunks_with_a_lookahead():
    run = Runner()
    run.ex.submit(quintic_goal([1.0, 0, 0], T=2.0), run.cycle)
    queued = []
    for _ in range(2000):
        run.step()
        queued.append(max(run.stream) - run.cycle)  # rows queued from the next cycle to play on
    sizes = [c.positions.shape[0] for c in run.chunks]
    assert len(run.chunks) <= 2000 / CONFIG.chunk_cycles + 3
    assert min(sizes[1:]) >= CONFIG.chunk_cycles
    # Queued ahead at every cycle: a refill comes once less than lookahead - chunk_duration is queued.
    assert min(queued) >= CONFIG.lookahead_cycles - CONFIG.chunk_cycles - 1


def test_reset_holds_the_given_position():
    run = Runner()
    run.ex.submit(quintic_goal([1.0, 0, 0], T=1.0), run.cycle)
    run.step(300)
    run.ex.abort(run.cycle, Code.PATH_TOLERANCE_VIOLATED, "hardware underrun")
    run.ex.reset(run.cycle, np.array([0.2, 0.0, 0.0]))
    run.step(50)
    p, v, _ = run.played(run.cycle - 40, run.cycle)
    assert np.all(p == [0.2, 0.0, 0.0]) and np.all(v == 0)
    assert run.outcomes[0].error_string == "hardware underrun"


def test_planned_start_point_at_the_replacement_time_keeps_its_acceleration():
    # A time-optimal trajectory starts at rest with full acceleration: the point at t = 0 that matches
    # the desired state is used as is instead of being bridged from zero acceleration.
    run = Runner()
    amax, th = 8.0, 0.2   # bang-bang rest to rest: +amax for th, then -amax for th

    def state(ti):
        if ti <= th:
            return 0.5 * amax * ti * ti, amax * ti, amax
        tr = ti - th
        return 0.5 * amax * th * th + amax * th * tr - 0.5 * amax * tr * tr, amax * (th - tr), -amax

    t = np.concatenate([np.linspace(0.0, th - 0.005, 40), np.linspace(th + 0.005, 2 * th, 40)])
    goal = TrajectoryGoal(("j1",), tuple(GoalPoint(ti, *((x,) for x in state(ti))) for ti in t))
    run.ex.submit(goal, run.cycle)
    run.step(700)
    p, v, a = run.played(1, 700)
    start = np.argmax(v[:, 0] > 0)
    np.testing.assert_allclose(a[start:start + 150, 0], amax, rtol=1e-9)
    np.testing.assert_allclose(p[-1, 0], amax * th * th, atol=1e-12)


def test_positions_only_goal_with_future_start_does_not_move_before_the_start():
    run = Runner()
    goal = TrajectoryGoal(NAMES, (GoalPoint(0.0, (0.0, 0.0, 0.0)), GoalPoint(1.0, (0.3, 0.3, 0.3))), start_time=0.5)
    run.ex.submit(goal, run.cycle)
    run.step(1700)
    p, v, a = run.played(1, 1700)
    t = np.arange(1, 1700) * PERIOD
    assert np.all(np.abs(v[t <= 0.5]) < 1e-12) and np.all(np.abs(p[t <= 0.5]) < 1e-12)
    assert np.all(v[(t > 0.51) & (t < 1.49)] > 0)
    assert_continuous_within_limits(p, v, a)


def test_rows_sent_late_after_a_goal_still_start_at_the_replacement_cycle():
    run = Runner()
    run.step(5)
    run.ex.submit(quintic_goal([0.3, 0.0, 0.0], T=0.8), run.cycle)
    c_r = run.cycle + CONFIG.start_delay_cycles
    for _ in range(CONFIG.start_delay_cycles + 8):  # the node was descheduled: no flush meanwhile
        p, v, _ = run.ex.desired(run.cycle)
        run.ex.update(run.cycle, p, v)
        run.cycle += 1
    run.flush()
    assert run.chunks[-1].first_cycle == c_r + 1
    run.step(1000)
    p, v, a = run.played(1, 1000)
    assert_continuous_within_limits(p, v, a)


@pytest.mark.parametrize("late_cycles", [8, CONFIG.lookahead_cycles + 50, 3 * CONFIG.lookahead_cycles])
def test_a_goal_from_rest_whose_rows_are_sent_late_starts_at_rest_and_the_hardware_delays_it(late_cycles):
    # the node was descheduled for late_cycles after the goal was built (on a loaded host 350 ms, beyond
    # the 0.3 s lookahead): its first chunk still starts at the replacement cycle, at rest, so the buffer
    # delays the start; cut at the lookahead it began 300 rows into the motion, moving (a step)
    run = BufferedRunner(transport=lambda k: 3)
    run.step(20)
    run.ex.submit(quintic_goal([0.64, 0.2, -0.1], T=1.0), run.cycle)
    for _ in range(late_cycles):
        run.step_without_the_node()
    run.step(1000 + late_cycles + 700)
    (_, row0), = run.first_rows_of_goals()
    assert np.all(np.abs(row0) <= LIMITS.max_acceleration * PERIOD**2), row0   # the motion's start, at rest
    assert [(o.status, o.error_code) for o in run.outcomes] == [(GoalStatus.SUCCEEDED, Code.SUCCESSFUL)]
    p, v = run.played_arrays()
    assert np.all(np.abs(np.diff(v, axis=0)) <= LIMITS.max_acceleration * TOL * PERIOD + 1e-12)
    assert run.buffer.joined_late_chunks == 0
    np.testing.assert_allclose(p[-1], [0.64, 0.2, -0.1], atol=1e-12)


@pytest.mark.parametrize("field, value, bound", [("period", 0.0, "> 0"), ("lookahead", -0.1, "> 0"),
                                                 ("path_tolerance", -1.0, ">= 0"),
                                                 ("goal_time_tolerance", float("nan"), "not finite")])
def test_controller_config_rejects_a_field_outside_its_range_naming_it(field, value, bound):
    with pytest.raises(InvalidInput) as err:
        ControllerConfig(**{field: value})
    assert field in str(err.value) and str(value) in str(err.value) and bound in str(err.value)


# ---------------------------------------------------------------------------- one time base
@pytest.mark.parametrize("late_cycles", [60, 94, 150, 400])
def test_a_late_first_chunk_delays_the_start_and_the_goal_succeeds(late_cycles):
    # j1 peaks at 1.875 * 0.64 = 1.2 rad/s. The first chunk of the goal arrives late_cycles after it
    # was made: the buffer delays the start from rest; the executor learns the start from the
    # hardware's report and checks the path tolerance against what was played, not its own timeline.
    run = BufferedRunner(transport=lambda k: late_cycles if k == 1 else 3)
    run.step(20)
    run.ex.submit(quintic_goal([0.64, 0.2, -0.1], T=1.0), run.cycle)
    run.step(1000 + late_cycles + 700)
    assert [(o.status, o.error_code) for o in run.outcomes] == [(GoalStatus.SUCCEEDED, Code.SUCCESSFUL)]
    assert run.buffer.late_chunks >= 1
    p, v = run.played_arrays()
    # No skipped row, no step: every played velocity step within the acceleration limit.
    assert np.all(np.abs(np.diff(v, axis=0)) <= LIMITS.max_acceleration * TOL * PERIOD + 1e-12)
    np.testing.assert_allclose(p[-1], [0.64, 0.2, -0.1], atol=1e-12)


def test_a_late_replacement_from_rest_after_a_delayed_goal_keeps_the_time_base():
    # Two goals in a row, each first chunk late: offsets add up, both succeed.
    late = {1: 120, 3: 80}
    run = BufferedRunner(transport=lambda k: late.get(k, 3))
    run.step(10)
    run.ex.submit(quintic_goal([0.64, 0.0, 0.0], T=1.0), run.cycle)
    run.step(1500)
    run.ex.submit(quintic_goal([-0.64, 0.0, 0.0], T=1.0, q0=np.array([0.64, 0.0, 0.0])), run.cycle)
    run.step(1500)
    assert [o.status for o in run.outcomes] == [GoalStatus.SUCCEEDED, GoalStatus.SUCCEEDED]
    np.testing.assert_allclose(run.played[-1].position, 0.0, atol=1e-12)


def large_goal(k=20000, duration=20.0, q0=np.zeros(3), first=0.5):
    """k points of a smooth 1-cosine motion over ``duration`` s from ``first`` s on (positions,
    velocities, accelerations); the bridge to the first point takes ``first`` s."""
    t = np.linspace(0.0, duration, k)
    w = 2 * np.pi / duration
    amp = np.array([0.5, 0.25, 0.1])
    p = q0 + np.outer(0.5 * (1 - np.cos(w * t)), amp)
    v = np.outer(0.5 * w * np.sin(w * t), amp)
    a = np.outer(0.5 * w * w * np.cos(w * t), amp)
    return TrajectoryGoal(NAMES, tuple(GoalPoint(float(ti + first), tuple(pi), tuple(vi), tuple(ai))
                                       for ti, pi, vi, ai in zip(t, p, v, a)))


class SlowClock:
    """A bus clock that advances ``step`` cycles each time it is read (a build that takes long),
    the node's supervision refilling and checking meanwhile."""

    def __init__(self, run, step):
        self.run, self.step = run, step

    def __call__(self):
        self.run.step(self.step)
        return self.run.cycle


@pytest.mark.parametrize("moving", [False, True])
def test_a_large_goal_starts_where_the_robot_is_even_when_building_it_takes_long(moving):
    # The clock is read after validation; a build that outlasts the lead while moving is redone from
    # a later cycle, so the first row is still ahead of the clock and continues the old motion.
    run = Runner()
    goal = large_goal()
    validated = run.ex.validate(goal)  # no clock involved
    if moving:
        run.ex.submit(quintic_goal([0.3, 0.1, 0.0], T=2.0), run.cycle)
        run.step(500)
    held = run.ex.desired(run.cycle)[0]
    before = len(run.chunks)
    gid = run.ex.start(validated, SlowClock(run, 3 * CONFIG.start_delay_cycles))
    run.flush()
    chunk = run.chunks[-1]
    assert chunk.trajectory_id == gid
    if moving:  # in time; from rest a late start is delayed by the hardware instead
        assert chunk.first_cycle > run.cycle
    run.step(3000)
    assert len(run.chunks) > before
    p, v, a = run.played(1, run.cycle)
    assert_continuous_within_limits(p, v, a)
    if not moving:  # the motion starts at the held position (moving: continuity above)
        np.testing.assert_allclose(run.stream[chunk.first_cycle][0], held, atol=1e-9)
    assert all(o.status is not GoalStatus.ABORTED for o in run.outcomes)
    assert run.ex.active_goal_id == gid


class RecordingLock:
    """A lock that records whether it is held (the node's lock around the executor)."""

    def __init__(self):
        self.held = False

    def __enter__(self):
        assert not self.held
        self.held = True

    def __exit__(self, *exc):
        self.held = False


@pytest.mark.parametrize("empty", [False, True])
def test_on_commit_gets_the_goal_id_while_the_lock_is_still_held(empty):
    # The node registers the goal (its actionlib handle) in on_commit: it must happen before any other
    # holder of the lock can take the goal's outcome, however soon the goal ends.
    run = Runner()
    lock = RecordingLock()
    seen = []
    goal = TrajectoryGoal((), ()) if empty else quintic_goal([0.2, 0.0, 0.0], T=0.5)
    validated = run.ex.validate(goal)
    gid = run.ex.start(validated, lambda: run.cycle, lock, on_commit=lambda g: seen.append((g, lock.held)))
    assert seen == [(gid, True)]
    assert not lock.held


def test_a_velocity_peak_between_bus_cycles_is_rejected_naming_joint_time_and_value():
    # A quintic whose velocity peak (15/8 delta/T at T/2) is 2.5e-6 above j1's limit (the check allows
    # 1e-6) and falls half a cycle between two bus samples, which are 4.1e-6 below the peak
    # (v'' = -30 delta/T^3 there): only the peak search sees it.
    config = ControllerConfig(period=PERIOD, velocity_limit_tolerance=0.0)
    run = Runner(config=config)
    duration = 0.7
    delta = LIMITS.max_velocity[0] * (1 + 2.5e-6) * duration / 1.875
    goal = quintic_goal([delta], T=duration, names=("j1",), start_time=0.0105)
    with pytest.raises(TrajectoryRejected) as info:
        run.ex.submit(goal, run.cycle)
    assert info.value.result_code == Code.INVALID_GOAL
    message = str(info.value)
    assert "t = 0.3500 s from the trajectory start: j1 velocity 2.000005 rad/s" in message
    assert "rad/s beyond its limit 2 rad/s" in message
    # The same motion 3e-6 smaller is accepted: its peak is below the limit.
    slower = quintic_goal([delta * (1 - 3e-6)], T=duration, names=("j1",), start_time=0.0105)
    run.ex.submit(slower, run.cycle)


@pytest.mark.parametrize("ratio,rejected", [(1.2, True), (0.9, False)])
def test_a_goal_whose_jerk_per_bus_cycle_exceeds_the_limit_is_rejected_naming_joint_time_and_value(ratio, rejected):
    # A rest-to-rest quintic (Eq. 11) starts with jerk 60 delta / T^3: from rest, its acceleration
    # rises by about that times the period in the first bus cycle. With j1's max_jerk set to that
    # jerk / ratio, 1.2 is beyond the limit and its 5 % tolerance, 0.9 within; nothing else binds.
    duration, delta = 0.5, 0.1
    start_jerk = 60 * delta / duration ** 3  # 48 rad/s^3
    limits = JointLimits(LIMITS.max_velocity, LIMITS.max_acceleration, LIMITS.lower, LIMITS.upper,
                         max_jerk=np.array([start_jerk / ratio, np.inf, np.inf]))
    run = Runner(limits=limits)
    goal = quintic_goal([delta], T=duration, k=51, names=("j1",), start_time=0.0105)
    if not rejected:
        run.ex.submit(goal, run.cycle)
        return
    with pytest.raises(TrajectoryRejected) as info:
        run.ex.submit(goal, run.cycle)
    assert info.value.result_code == Code.INVALID_GOAL
    message = str(info.value)
    assert "j1 jerk (acceleration change per bus cycle)" in message, message
    assert f"beyond its limit {start_jerk / ratio:.6g} rad/s^3" in message, message
    run.step(50)
    assert all(np.allclose(row[0], 0.0) for row in run.stream.values())


def test_a_goal_after_the_stream_clock_stepped_back_past_the_kept_history_starts_from_the_oldest_row():
    # Late starts from rest can add up to a cycle offset larger than the history kept behind the
    # played cycle: "now" on the stream then lies before the oldest kept row. The new goal is
    # bridged from that row (a later start), instead of indexing a row that was dropped.
    run = BufferedRunner(transport=lambda k: 3)
    run.step(3000)
    oldest = run.ex._hist.first
    run.ex.note_cycle_offset(run.cycle - 5, 2500)  # the hardware reports a 2.5 s offset
    assert run.ex.clock.stream_now(run.cycle) + run.ex.config.start_delay_cycles < oldest
    bridge = run.ex._replacement_bridge(run.ex.clock.stream_now(run.cycle), 0)
    assert bridge.cycle == oldest and bridge.at_rest
    np.testing.assert_allclose(bridge.position, run.q)


class RefusingHardware(Runner):
    """A hardware stopped on a fault: it refuses every chunk and never reports a start."""

    def report_starts(self):
        self.requested.clear()


@pytest.mark.parametrize("empty", [False, True])
def test_a_goal_the_hardware_never_starts_is_aborted_after_start_timeout(empty):
    config = ControllerConfig(period=PERIOD, start_timeout=0.2)
    run = RefusingHardware(config=config)
    goal = TrajectoryGoal((), ()) if empty else quintic_goal([0.3, 0.0, 0.0], T=1.0)
    gid = run.ex.submit(goal, run.cycle)
    run.step(150)  # within start_timeout (the start may only be late): nothing reported
    assert run.outcomes == []
    run.step(100)
    assert [(o.goal_id, o.status, o.error_code) for o in run.outcomes] == \
        [(gid, GoalStatus.ABORTED, Code.PATH_TOLERANCE_VIOLATED)]
    assert "start_timeout 0.2 s" in run.outcomes[0].error_string
    assert run.ex.active_goal_id == 0


class LateStartHardware(Runner):
    """A hardware whose goal starts are played ``delay`` cycles late (a late first chunk from rest)."""

    delay = 150

    def report_starts(self):
        for tid, first in list(self.requested.items()):
            late = self.delay if tid else 0
            if first + late <= self.cycle:
                self.ex.note_start(tid, first, first + late)
                self.ex.note_cycle_offset(self.cycle, late)
                del self.requested[tid]


def test_a_goal_started_late_within_start_timeout_succeeds():
    run = LateStartHardware(config=ControllerConfig(period=PERIOD, start_timeout=0.2))
    gid = run.ex.submit(quintic_goal([0.3, 0.0, 0.0], T=0.5), run.cycle)
    run.step(1500)
    assert [(o.goal_id, o.status) for o in run.outcomes] == [(gid, GoalStatus.SUCCEEDED)]


def test_the_peak_search_of_a_joint_that_barely_moves_finds_roots_without_a_floating_point_warning():
    # a cubic whose coefficients are all tiny (round-off of a joint at rest) underflowed a² and a³ to 0:
    # "invalid value encountered in divide" in the trajectory server's log, NaN roots in its limit check
    import warnings
    from industrial_motion.execution.validation import _real_roots
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tiny = _real_roots(np.array([[0.0, 0.0, 0.0, 1e-120], [0.0, 0.0, 1e-200, 1e-170]]))
        cubic = _real_roots(np.array([[-6.0, 11.0, -6.0, 1.0]]) * 1e-150)
    assert tiny[0, 0] == 0.0 and np.isclose(tiny[1, 0], -1e-30, rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(np.sort(cubic[0]), [1.0, 2.0, 3.0], rtol=1e-12)
