"""ROS glue shared by sim_hardware and ethercat_master (docs/architecture.md, "the bridge").

Subscribes ``hardware/setpoints`` (msg/SetpointChunk) into the hardware's SetpointBuffer (through
``write_chunk``: in-process, or across the boundary of ``hardware.process``) and
publishes ``joint_states`` (sensor_msgs/JointState, measured), ``hardware/status``
(msg/HardwareStatus) and ``hardware/cycle_periods`` (msg/CyclePeriods: every measured cycle
period, contiguous across messages) from their own threads; the cycle loop belongs to the hardware.
"""
import os
import threading
import time

import rospy
from sensor_msgs.msg import JointState

from industrial_motion.errors import InvalidInput
from industrial_motion.hardware.process import HardwareProcessError
from industrial_motion.msg import CyclePeriods, HardwareStatus, SetpointChunk
from industrial_motion.ros.conversions import chunk_from_msg, joint_state_to_msg, status_to_msg

#: Hz, default joint_states rate (contract: >= 250 Hz).
DEFAULT_JOINT_STATE_RATE = 500.0
#: Hz, default hardware/status rate.
DEFAULT_STATUS_RATE = 100.0
#: Hz, default hardware/cycle_periods rate (~100 periods per message at a 1 ms bus cycle).
DEFAULT_CYCLE_PERIODS_RATE = 10.0
#: Niceness of the node's ROS side (publishers, subscriber, rospy's own threads) when permitted: ahead
#: of the host's ordinary processes (a CPU hog at nice 0 halved joint_states, 235 of 500 Hz), behind
#: every SCHED_FIFO thread of the hardware (the cycle, the virtual drives).
DEFAULT_ROS_NICE = -10
#: s, at most one log line per publisher this often when its message cannot be built or sent.
PUBLISH_ERROR_LOG_PERIOD = 5.0


class HardwareNode:
    """Bridge a :class:`HardwareInterface` to ROS topics.

    Parameters
    ----------
    hardware : HardwareInterface or hardware.process.HardwareProcess
        Anything with joint_names, period, read, status, cycle_periods_since, write_chunk, start, stop.
    joint_state_rate : float, Hz
    status_rate : float, Hz
    cycle_periods_rate : float, Hz
    nice : int or None
        Niceness given to every thread of this process in :meth:`spin` (:func:`raise_ros_priority`);
        None leaves the scheduling alone.
    """

    def __init__(self, hardware, joint_state_rate=DEFAULT_JOINT_STATE_RATE,
                 status_rate=DEFAULT_STATUS_RATE, cycle_periods_rate=DEFAULT_CYCLE_PERIODS_RATE,
                 nice=DEFAULT_ROS_NICE):
        self.hardware = hardware
        self.nice = nice
        self.joint_state_rate = float(joint_state_rate)
        self.status_rate = float(status_rate)
        self.cycle_periods_rate = float(cycle_periods_rate)
        self.rejected_chunks = 0
        self.publish_errors = 0
        #: Periods the hardware's ring buffer dropped before they were published (publisher stalled).
        self.lost_periods = 0
        self._next_period_cycle = 0
        self._hardware_name = None
        self._joint_pub = rospy.Publisher("joint_states", JointState, queue_size=10)
        self._status_pub = rospy.Publisher("hardware/status", HardwareStatus, queue_size=10)
        self._periods_pub = rospy.Publisher("hardware/cycle_periods", CyclePeriods, queue_size=10)
        self._sub = rospy.Subscriber("hardware/setpoints", SetpointChunk, self._on_chunk, queue_size=20,
                                     tcp_nodelay=True)
        self._threads = []

    def _on_chunk(self, msg):
        try:
            receipt = self.hardware.write_chunk(chunk_from_msg(msg))
        except InvalidInput as exc:
            # A malformed chunk is dropped; the buffer keeps playing (or stops on underrun).
            self.rejected_chunks += 1
            rospy.logerr("hardware/setpoints: chunk trajectory_id %d rejected: %s", msg.trajectory_id, exc)
            return
        except HardwareProcessError:
            if rospy.is_shutdown() or rospy.core.is_shutdown_requested():
                return  # a chunk still arriving while the node stops: the hardware process went first
            raise
        if receipt.delayed:
            # The normal case, not a warning: the server asks for a start only start_delay (5 ms) ahead, for
            # the shortest goal -> motion latency, and a first chunk through ROS takes longer; a start from
            # rest simply waits for its setpoints (the offset is reported in hardware/status).
            rospy.loginfo("hardware/setpoints: chunk for cycle %d arrived after cycle %d was played; start from rest "
                          "delayed (cycle offset now %d)", msg.first_cycle, receipt.played_cycle, receipt.cycle_offset)
        elif receipt.late:
            rospy.logwarn("hardware/setpoints: chunk for cycle %d arrived after cycle %d was played while moving: %s",
                          msg.first_cycle + receipt.cycle_offset, receipt.played_cycle,
                          "joined to the motion (an offset that decays within half the acceleration limits)"
                          if receipt.joined else "only its last row was left, held")

    def _loop(self, rate_hz, publish):
        rate = rospy.Rate(rate_hz)
        while not (rospy.is_shutdown() or rospy.core.is_shutdown_requested()):
            try:
                publish()
                rate.sleep()
            except Exception as exc:  # noqa: BLE001 - a publisher thread must outlive one bad message
                # Publishing or sleeping during shutdown (ROSInterruptException is a subclass); topics
                # close before is_shutdown() turns true, so ask for a requested shutdown too.
                if rospy.is_shutdown() or rospy.core.is_shutdown_requested():
                    return
                # Anything else is logged and the loop goes on: a thread that died here would leave its
                # topic silent (hardware/status: the trajectory server would never see a fault).
                self.publish_errors += 1
                rospy.logerr_throttle(PUBLISH_ERROR_LOG_PERIOD, "%s: %s: %s (%d errors so far; publishing goes on)",
                                      publish.__name__, type(exc).__name__, exc, self.publish_errors)
                time.sleep(1.0 / rate_hz)

    def _publish_joint_state(self):
        self._joint_pub.publish(joint_state_to_msg(self.hardware.read()))

    def _publish_status(self):
        self._status_pub.publish(status_to_msg(self.hardware.status()))

    def _publish_cycle_periods(self):
        """Publish the periods measured since the previous message (nothing when there is none)."""
        data = self.hardware.cycle_periods_since(self._next_period_cycle)
        if data.first_cycle > self._next_period_cycle:
            self.lost_periods += data.first_cycle - self._next_period_cycle
            rospy.logwarn("hardware/cycle_periods: %d periods of cycles %d..%d were overwritten before they were "
                          "published", data.first_cycle - self._next_period_cycle, self._next_period_cycle,
                          data.first_cycle - 1)
            self._next_period_cycle = data.first_cycle
        if len(data.periods) == 0:
            return
        if self._hardware_name is None:
            self._hardware_name = self.hardware.status().hardware
        msg = CyclePeriods()
        msg.header.stamp = rospy.Time.now()
        msg.first_cycle = data.first_cycle
        msg.periods = data.periods.astype("float32").tolist()
        msg.hardware = self._hardware_name
        self._periods_pub.publish(msg)
        self._next_period_cycle = data.next_cycle

    def spin(self):
        """Start the hardware, publish until shutdown, then stop the hardware."""
        if self.nice is not None:
            raised, what = raise_ros_priority(self.nice)
            (rospy.loginfo if raised else rospy.logwarn)("hardware node: ROS side %s", what)
        self.hardware.start()
        for rate, fn in ((self.joint_state_rate, self._publish_joint_state), (self.status_rate, self._publish_status),
                         (self.cycle_periods_rate, self._publish_cycle_periods)):
            t = threading.Thread(target=self._loop, args=(rate, fn), daemon=True)
            t.start()
            self._threads.append(t)
        rospy.spin()
        self.hardware.stop()


def raise_ros_priority(nice=DEFAULT_ROS_NICE):
    """Give every thread of this process the niceness ``nice`` (``setpriority(PRIO_PROCESS, tid)``:
    on Linux a thread's own); threads started later inherit it from the thread that starts them.

    Returns (done, text for the log): (True, "nice -10 (7 threads)"), or (False, why not: no CAP_SYS_NICE).
    """
    tids = [int(t) for t in os.listdir("/proc/self/task")]
    for tid in tids:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, int(nice))
        except PermissionError as exc:
            return False, f"left at its niceness (setpriority {nice}: {exc.strerror}; needs CAP_SYS_NICE)"
        except ProcessLookupError:
            pass  # a thread that ended meanwhile
    return True, f"nice {int(nice)} ({len(tids)} threads)"
