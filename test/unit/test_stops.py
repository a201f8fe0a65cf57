"""Stops and speed-override changes of the executor: within the acceleration and jerk limits, on the path.

Independent oracles: accelerations and jerks are finite differences of the streamed rows (not the
executor's own formula); "on the path" compares every row with a dense sampling of the goal's
quintic, parameterised by the first joint's position (monotone on these paths).
"""
import numpy as np
import pytest

from industrial_motion.errors import FollowJointTrajectoryErrorCode as Code
from industrial_motion.execution.config import ControllerConfig
from industrial_motion.execution.executor import TrajectoryExecutor
from industrial_motion.execution.goal import GoalPoint, TrajectoryGoal
from industrial_motion.execution.stop import ScalingProfile
from industrial_motion.model.limits import JointLimits

from fixtures import played_stream

NAMES = ("j1", "j2", "j3")
PERIOD = 0.001
LIMITS = JointLimits(np.array([2.0, 2.0, 3.0]), np.array([10.0, 10.0, 20.0]), np.full(3, -3.0), np.full(3, 3.0),
                     max_jerk=np.array([300.0, 300.0, 500.0]))
#: The whole motion in one chunk: the stream is what setpoint_rows returned, no stepping needed.
CONFIG = ControllerConfig(period=PERIOD, lookahead=4.0, chunk_duration=0.1)
RTOL = 1e-6
CASES = 1000


def quintic_points(delta, duration, k=11):
    """Rest-to-rest quintic per joint (sparse points with exact velocities and accelerations)."""
    pts = []
    for t in np.linspace(0.0, duration, k):
        s = t / duration
        p = delta * (10 * s**3 - 15 * s**4 + 6 * s**5)
        v = delta * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
        a = delta * (60 * s - 180 * s**2 + 120 * s**3) / duration**2
        pts.append(GoalPoint(float(t), tuple(p), tuple(v), tuple(a)))
    return pts


def random_motion(rng):
    """A goal within the velocity, acceleration and jerk limits (peaks 15/8, 10/sqrt(3), 60 x delta/T^k)."""
    duration = rng.uniform(0.6, 1.5)
    room = np.minimum.reduce([LIMITS.max_velocity * duration / 1.875,
                              LIMITS.max_acceleration * duration**2 / 5.7735,
                              LIMITS.max_jerk * duration**3 / 60.0, np.full(3, 2.5)])
    delta = room * rng.uniform(0.3, 0.98, 3) * np.where(rng.random(3) < 0.5, -1.0, 1.0)
    delta[0] = abs(delta[0])  # joint 1 monotone increasing: it parameterises the path in the oracle
    return delta, duration


def path_distance(positions, delta, duration):
    """Largest distance (rad) of rows from the goal's path, matched by joint 1's position."""
    s = np.linspace(0.0, 1.0, 20001)
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    along = np.interp(positions[:, 0], delta[0] * shape, shape)
    return float(np.max(np.abs(positions - np.outer(along, delta))))


def stop_case(seed):
    """One random motion stopped at a random cycle by cancel, empty trajectory or abort."""
    rng = np.random.default_rng(seed)
    delta, duration = random_motion(rng)
    ex = TrajectoryExecutor(NAMES, LIMITS, CONFIG, 0, np.zeros(3))
    chunks = [ex.setpoint_rows(0)]
    gid = ex.submit(TrajectoryGoal(NAMES, tuple(quintic_points(delta, duration))), 0)
    chunks.append(ex.setpoint_rows(0))
    cycle = int(rng.integers(5, int(duration * 1000)))
    how = ("cancel", "empty", "abort")[seed % 3]
    if rng.random() < 0.3:  # a speed-override change first, the stop during its S-curve
        ex.set_speed_scaling(rng.uniform(0.1, 1.0), cycle // 2)
        chunks.append(ex.setpoint_rows(cycle // 2))
    if how == "cancel":
        ex.cancel(gid, cycle)
    elif how == "empty":
        ex.submit(TrajectoryGoal(NAMES, ()), cycle)
    else:
        ex.abort(cycle, Code.PATH_TOLERANCE_VIOLATED, "test")
    chunks.append(ex.setpoint_rows(cycle))
    p, v, a = played_stream(chunks)
    return dict(seed=seed, how=how, cycle=cycle, delta=delta, duration=duration, p=p, v=v, a=a)


def test_random_stops_stay_within_acceleration_and_jerk_limits_on_the_path():
    worst_acc = worst_jerk = worst_path = 0.0
    failures = []
    for seed in range(CASES):
        case = stop_case(seed)
        p, v, a = case["p"], case["v"], case["a"]
        acc = np.max(np.abs(np.diff(v, axis=0)) / PERIOD / LIMITS.max_acceleration)  # oracle: from velocities
        acc_rows = np.max(np.abs(a) / LIMITS.max_acceleration)
        jerk = np.max(np.abs(np.diff(a, axis=0)) / PERIOD / LIMITS.max_jerk)
        off = path_distance(p, case["delta"], case["duration"])
        at_rest = np.all(np.abs(v[-1]) <= 1e-9)
        worst_acc, worst_jerk, worst_path = max(worst_acc, acc_rows), max(worst_jerk, jerk), max(worst_path, off)
        if acc_rows > 1 + RTOL or acc > 1 + RTOL or jerk > 1 + RTOL or off > 1e-5 or not at_rest:
            failures.append((case["seed"], case["how"], case["cycle"], acc_rows, acc, jerk, off, at_rest))
    print(f"{CASES} stops: peak |a|/a_max {worst_acc:.6f}, peak |jerk|/j_max {worst_jerk:.6f}, "
          f"off the path {worst_path:.2e} rad")
    assert not failures, f"{len(failures)} of {CASES} stops failed (seed, kind, cycle, a/a_max rows, a/a_max " \
                         f"from v, jerk/j_max, rad off the path, at rest): {failures[:10]}"


@pytest.mark.parametrize("s0, ds0, target", [(1.0, 0.0, 0.0), (0.4, 0.0, 1.0), (0.5, 1.5, 0.0), (0.2, -1.0, 0.9),
                                             (1.0, 0.0, 1.0), (0.3, 3.0, 0.35)])
def test_scaling_profile_reaches_the_target_at_rest_within_its_bounds(s0, ds0, target):
    rate, accel = 2.0, 20.0
    profile = ScalingProfile.time_optimal(s0, ds0, target, rate, accel)
    t = np.linspace(0.0, profile.duration + 0.5, 20001)
    s, ds, dds, integral = profile.sample(t)
    assert np.all(np.abs(dds) <= accel + 1e-12)
    assert np.all(np.abs(ds[t > (abs(ds0) - rate) / accel]) <= rate + 1e-9)
    np.testing.assert_allclose(s[-1], target, atol=1e-12)
    assert ds[-1] == 0.0
    np.testing.assert_allclose(np.gradient(s, t), ds, atol=accel * (t[1] - t[0]) * 2)
    # integral of s by the trapezoid rule (independent of the closed form)
    trapezoid = np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(t))])
    np.testing.assert_allclose(integral, trapezoid, atol=1e-6)
