"""Shared fixture of the stack rostests: recorders of joint_states, setpoint chunks and action results,
and the PlanMotion / FollowJointTrajectory clients (imported by the test nodes in this directory)."""
import threading

import actionlib
import numpy as np
import rospy
from sensor_msgs.msg import JointState

from industrial_motion.ros.names import DEFAULT_ACTION_NS
from industrial_motion.model.kinematics import fk
from industrial_motion.msg import (FollowJointTrajectoryAction, FollowJointTrajectoryActionResult, HardwareStatus,
                                   SetpointChunk)
from industrial_motion.ros.conversions import ordered_positions, pose_from_matrix
from industrial_motion.ros.params import robot_from_params
from industrial_motion.srv import PlanMotion, PlanMotionRequest

ACTION = DEFAULT_ACTION_NS


class JointStateRecorder:
    """Every joint_states message: stamp (s), q (n,), qd (n,)."""

    def __init__(self, joint_names):
        self.joint_names = joint_names
        self._lock = threading.Lock()
        self.samples = []
        self._sub = rospy.Subscriber("joint_states", JointState, self._cb, queue_size=1000, tcp_nodelay=True)

    def _cb(self, msg):
        q, qd = ordered_positions(msg, self.joint_names)
        with self._lock:
            self.samples.append((msg.header.stamp.to_sec(), q, qd))

    def since(self, t0, t1=np.inf):
        """(t (M,), q (M, n), qd (M, n)) recorded with stamps in [t0, t1]."""
        with self._lock:
            rows = [s for s in self.samples if t0 <= s[0] <= t1]
        if not rows:
            return np.zeros(0), np.zeros((0, len(self.joint_names))), np.zeros((0, len(self.joint_names)))
        return np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows])

    def latest(self):
        with self._lock:
            return self.samples[-1] if self.samples else None


class SetpointStream:
    """Played setpoint stream rebuilt from hardware/setpoints with the bridge rule (a chunk replaces
    every row at or after its first cycle) — an oracle independent of SetpointBuffer."""

    def __init__(self, joint_names):
        self.joint_names = list(joint_names)
        self._lock = threading.Lock()
        self.rows = {}
        self.period = None
        self.chunks = 0
        self._sub = rospy.Subscriber("hardware/setpoints", SetpointChunk, self._cb, queue_size=100, tcp_nodelay=True)

    def _cb(self, msg):
        n = len(msg.joint_names)
        idx = [list(msg.joint_names).index(name) for name in self.joint_names]
        p = np.asarray(msg.positions).reshape(msg.num_cycles, n)[:, idx]
        v = np.asarray(msg.velocities).reshape(msg.num_cycles, n)[:, idx]
        with self._lock:
            self.period = msg.period
            self.chunks += 1
            for c in [c for c in self.rows if c >= msg.first_cycle]:
                del self.rows[c]
            for i in range(msg.num_cycles):
                self.rows[msg.first_cycle + i] = (p[i], v[i], msg.trajectory_id)

    def played(self, c0, c1):
        """(cycles, p (M, n), v (M, n), ids) for cycles in [c0, c1) present in the stream."""
        with self._lock:
            cs = [c for c in range(c0, c1) if c in self.rows]
            return (np.array(cs), np.array([self.rows[c][0] for c in cs]), np.array([self.rows[c][1] for c in cs]),
                    np.array([self.rows[c][2] for c in cs]))


class ActionResults:
    """Results published on the action's result topic (also for goals sent by the planner)."""

    def __init__(self):
        self._lock = threading.Lock()
        self.results = []
        self._sub = rospy.Subscriber(ACTION + "/result", FollowJointTrajectoryActionResult, self._cb, queue_size=20)

    def _cb(self, msg):
        with self._lock:
            self.results.append((rospy.get_time(), msg.status.status, msg.result.error_code, msg.result.error_string))

    def wait_new(self, count_before, timeout):
        deadline = rospy.get_time() + timeout
        while rospy.get_time() < deadline and not rospy.is_shutdown():
            with self._lock:
                if len(self.results) > count_before:
                    return self.results[count_before]
            rospy.sleep(0.01)
        return None

    def __len__(self):
        with self._lock:
            return len(self.results)


class StackFixture:
    """Everything a stack test needs, created once per test node."""

    def __init__(self, name):
        rospy.init_node(name)
        self.model = robot_from_params()
        self.joints = JointStateRecorder(self.model.joint_names)
        self.stream = SetpointStream(self.model.joint_names)
        self.results = ActionResults()
        self.status = None
        rospy.Subscriber("hardware/status", HardwareStatus, self._on_status, queue_size=5)
        self.client = actionlib.SimpleActionClient(ACTION, FollowJointTrajectoryAction)
        if not self.client.wait_for_server(rospy.Duration(60.0)):
            raise RuntimeError(f"{ACTION} not available")
        deadline = rospy.get_time() + 30.0
        while self.joints.latest() is None or self.status is None:
            if rospy.get_time() > deadline:
                raise RuntimeError("no joint_states / hardware/status")
            rospy.sleep(0.05)

    def _on_status(self, msg):
        self.status = msg

    def wait_planner(self):
        rospy.wait_for_service("motion_planner/plan_motion", timeout=60.0)
        return rospy.ServiceProxy("motion_planner/plan_motion", PlanMotion)

    def q(self):
        return self.joints.latest()[1]

    def tcp(self):
        return fk(self.model, self.q())

    def cycle_now(self):
        st = self.status
        return int(st.cycle + (rospy.get_time() - st.header.stamp.to_sec()) / st.period)

    def wait_at_rest(self, timeout=10.0, velocity=1e-3, hold=0.1):
        """Wait until every measured joint velocity stays below ``velocity`` rad/s for ``hold`` s."""
        deadline = rospy.get_time() + timeout
        since = None
        while rospy.get_time() < deadline:
            _, _, qd = self.joints.latest()
            if np.max(np.abs(qd)) < velocity:
                since = since or rospy.get_time()
                if rospy.get_time() - since >= hold:
                    return True
            else:
                since = None
            rospy.sleep(0.01)
        return False

    def lin_request(self, base_M_goal, speed, execute=True):
        req = PlanMotionRequest()
        req.motion_type = req.LIN
        req.goal_pose.header.frame_id = self.model.base_link
        req.goal_pose.pose = pose_from_matrix(base_M_goal)
        req.tcp_speed = speed
        req.execute = execute
        return req


def wait_for(predicate, timeout):
    """Poll ``predicate`` every 5 ms until it holds; False after ``timeout`` s (or at shutdown)."""
    deadline = rospy.get_time() + timeout
    while not predicate():
        if rospy.is_shutdown() or rospy.get_time() > deadline:
            return False
        rospy.sleep(0.005)
    return True
