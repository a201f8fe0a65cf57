#!/usr/bin/env python3
"""Latency bench of the ROS stack on sim_hardware (prints a table; no asserts).

1. goal -> first moving setpoint: a FollowJointTrajectory goal is sent (header.stamp 0); the first
   setpoint with a non-zero velocity in the streamed chunks is located by its bus cycle, whose time
   is known from hardware/status (stamp of a cycle = nominal cycle time). Resolution: one bus
   period (1 ms). Target <= 20 ms.
2. plan_motion round trip (execute: false) for LIN, CIRC and PTP, measured around the service
   call (a default rospy.ServiceProxy: service lookup and a new connection per call), and LIN again
   over one persistent connection. Resolution: time.perf_counter (< 1 us). Target LIN <= 50 ms.
3. CPU of each node while the robot moves continuously: utime + stime from /proc/<pid>/stat over
   the window, in % of one core. Resolution: one clock tick (10 ms) over a 5 s window (0.2 %).

Usage: test/bench/latency_bench.py [--repeat N]   (starts its own roscore on port 11391)
"""
import argparse
import os
import signal
import subprocess
import sys
import time
import xmlrpc.client

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PORT = 11391
#: rad/s, a measured joint velocity above this counts as moving (the drive's first cycles at 21.8 rad/s^2).
MEASURED_MOTION_VELOCITY = 1e-3
sys.path.insert(0, os.path.join(REPO, "test", "nodes"))


def start_stack():
    env = dict(os.environ, ROS_MASTER_URI=f"http://localhost:{PORT}")
    log = open("/tmp/industrial_motion_latency_bench.log", "w")
    proc = subprocess.Popen(["roslaunch", "-p", str(PORT), os.path.join(REPO, "launch", "bringup.launch")],
                            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    os.environ["ROS_MASTER_URI"] = env["ROS_MASTER_URI"]
    return proc


def stats(values_ms):
    v = np.asarray(values_ms)
    return f"{np.median(v):8.2f} {np.percentile(v, 95):8.2f} {np.max(v):8.2f} {len(v):4d}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    proc = start_stack()
    try:
        import rosgraph
        import rospy
        from trajectory_msgs.msg import JointTrajectoryPoint

        from industrial_motion.model.kinematics import fk
        from industrial_motion.msg import FollowJointTrajectoryGoal
        from industrial_motion.srv import PlanMotion, PlanMotionRequest
        from stack_fixture import StackFixture

        master = rosgraph.Master("/latency_bench")
        deadline = time.monotonic() + 60.0
        while True:
            try:
                if master.hasParam("/robot_description") and master.hasParam("/robot_config"):
                    break
            except OSError:  # master not up yet
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("the stack did not start (see /tmp/industrial_motion_latency_bench.log)")
            time.sleep(0.2)
        fx = StackFixture("latency_bench")
        plan = fx.wait_planner()
        names = fx.model.joint_names
        home = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])

        def joint_goal(q, duration):
            g = FollowJointTrajectoryGoal()
            g.trajectory.joint_names = list(names)
            g.trajectory.points = [JointTrajectoryPoint(positions=list(q), velocities=[0.0] * 6,
                                                        time_from_start=rospy.Duration.from_sec(duration))]
            return g

        # 1. goal -> first moving setpoint
        fx.client.send_goal(joint_goal(home, 1.5))
        fx.client.wait_for_result()
        fx.wait_at_rest()
        first_motion, first_measured = [], []
        for i in range(args.repeat):
            target = home + (0.2 if i % 2 == 0 else 0.0)
            # Chunks address stream cycles; the hardware plays row c at c + its cycle offset and
            # reports, per trajectory, the cycle asked for and the cycle played (started_*).
            c0 = fx.cycle_now() - fx.status.cycle_offset
            t_send = rospy.get_time()
            fx.client.send_goal(joint_goal(target, 0.4))
            fx.client.wait_for_result(rospy.Duration(5))
            cycles, _, v, ids = fx.stream.played(c0, fx.cycle_now())
            k = int(np.argmax(np.any(np.abs(v) > 1e-9, axis=1)))
            st = fx.status
            i_start = list(st.started_trajectory_ids).index(ids[k])
            played = cycles[k] + st.started_cycles[i_start] - st.started_first_cycles[i_start]
            t_move = st.header.stamp.to_sec() + (played - st.cycle) * st.period
            first_motion.append((t_move - t_send) * 1e3)
            t, _, qd = fx.joints.since(t_send)
            first_measured.append((t[np.argmax(np.any(np.abs(qd) > MEASURED_MOTION_VELOCITY, axis=1))] - t_send) * 1e3)
            fx.wait_at_rest()

        # 2. plan_motion round trips
        fx.client.send_goal(joint_goal(home, 1.0))
        fx.client.wait_for_result()
        fx.wait_at_rest()
        start = fk(fx.model, fx.q())
        goal = start.copy()
        goal[:3, 3] += [0.0, 0.15, -0.1]
        lin = fx.lin_request(goal, 0.3, execute=False)
        circ = PlanMotionRequest(motion_type=PlanMotionRequest.CIRC, goal_pose=lin.goal_pose, tcp_speed=0.3,
                                 circ_aux_mode=PlanMotionRequest.AUX_INTERIM)
        circ.circ_aux_point.x, circ.circ_aux_point.y, circ.circ_aux_point.z = start[:3, 3] + [0.0, 0.1, 0.05]
        ptp = PlanMotionRequest(motion_type=PlanMotionRequest.PTP,
                                goal_joint_positions=[0.5, 0.3, -0.2, 0.3, 0.8, 0.2])
        round_trip = {}
        inside = {}
        # LIN is also timed over one persistent connection, interleaved call by call with the default
        # proxy (the machine's load changes between loops): the difference is rospy's per-call service
        # lookup and TCP connection set-up.
        persistent = rospy.ServiceProxy("motion_planner/plan_motion", PlanMotion, persistent=True)
        persistent_rt = []
        for label, req in (("LIN", lin), ("CIRC", circ), ("PTP", ptp)):
            plan(req)  # warm-up
            if label == "LIN":
                persistent(req)  # opens the connection
            rt, pt = [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                res = plan(req)
                rt.append((time.perf_counter() - t0) * 1e3)
                pt.append(res.planning_time * 1e3)
                if res.error_code != 1:
                    raise RuntimeError(f"{label} plan failed: {res.error_message}")
                if label == "LIN":
                    t0 = time.perf_counter()
                    res = persistent(req)
                    persistent_rt.append((time.perf_counter() - t0) * 1e3)
                    if res.error_code != 1:
                        raise RuntimeError(f"LIN plan (persistent connection) failed: {res.error_message}")
            round_trip[label], inside[label] = rt, pt
        persistent.close()

        # 3. CPU per node while moving back and forth
        pids = {}
        for node in ("/sim_hardware", "/trajectory_server", "/motion_planner", "/robot_state_publisher"):
            _, _, pid = xmlrpc.client.ServerProxy(master.lookupNode(node)).getPid("/latency_bench")
            pids[node] = pid
        tick = os.sysconf("SC_CLK_TCK")

        def cpu_seconds(pid):
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / tick

        window = 5.0
        before = {n: cpu_seconds(p) for n, p in pids.items()}
        t0 = time.monotonic()
        i = 0
        while time.monotonic() - t0 < window:
            fx.client.send_goal(joint_goal(home + (0.6 if i % 2 == 0 else 0.0), 0.8))
            fx.client.wait_for_result(rospy.Duration(5))
            i += 1
        elapsed = time.monotonic() - t0
        cpu = {n: 100.0 * (cpu_seconds(p) - before[n]) / elapsed for n, p in pids.items()}

        print(f"\nlatency bench (sim_hardware, bus period 1 ms, {args.repeat} repetitions; machine shared, "
              f"load average {os.getloadavg()[0]:.2f})")
        print(f"{'quantity':46s} {'median':>8s} {'p95':>8s} {'max':>8s} {'n':>4s}   target / resolution")
        print(f"{'goal -> first moving setpoint [ms]':46s} {stats(first_motion)}   <= 20 ms / 1 ms (bus cycle)")
        print(f"{'goal -> first measured motion (joint_states) [ms]':46s} {stats(first_measured)}   "
              f"- / 2 ms (500 Hz), |qd| > {MEASURED_MOTION_VELOCITY} rad/s")
        for label in ("LIN", "CIRC", "PTP"):
            target = "<= 50 ms" if label == "LIN" else "-"
            print(f"{'plan_motion ' + label + ' round trip [ms]':46s} {stats(round_trip[label])}   {target} / 1 us")
            print(f"{'  of which planning inside the node [ms]':46s} {stats(inside[label])}")
            if label == "LIN":
                print(f"{'  LIN round trip, persistent connection [ms]':46s} {stats(persistent_rt)}")
        st = fx.status
        print(f"{'delivery margin of chunks [cycles]':46s} min {st.delivery_margin_min}, last "
              f"{st.delivery_margin_last} (hardware/status; < 0: arrived late, a start from rest delayed)")
        print(f"{'cycle offset of the hardware [cycles]':46s} {st.cycle_offset} (sum of the delayed starts)")
        print(f"{'CPU while moving [% of one core]':46s} over {elapsed:.1f} s, resolution "
              f"{100.0 / tick / elapsed:.2f} %")
        for node, value in cpu.items():
            print(f"  {node:44s} {value:8.1f}")
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


if __name__ == "__main__":
    main()
