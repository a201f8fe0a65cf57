"""diagnostic_msgs/DiagnosticArray of a HardwareStatusData, for hardware that has no diagnostics of its own
(the simulated drives; the EtherCAT master publishes per-slave diagnostics itself).

One DiagnosticStatus ``hardware: <name>`` (level ERROR on a fault, WARN while an underrun stop holds,
OK otherwise) and one ``hardware: <joint>`` per drive with its CiA 402 state and 0x603F error code.
"""
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

import rospy

from industrial_motion.hardware.process import HardwareProcessError

#: Hz, /diagnostics rate (the diagnostic_aggregator's usual 1 Hz).
DIAGNOSTICS_RATE = 1.0


def diagnostics_from_status(status) -> DiagnosticArray:
    """DiagnosticArray of a :class:`~industrial_motion.hardware.interface.HardwareStatusData`."""
    array = DiagnosticArray()
    array.header.stamp = rospy.Time.from_sec(status.stamp)
    top = DiagnosticStatus(name=f"hardware: {status.hardware}", hardware_id=status.hardware)
    if status.fault:
        top.level, top.message = DiagnosticStatus.ERROR, status.fault_message
    elif status.underrun:
        top.level, top.message = DiagnosticStatus.WARN, "setpoint underrun: holding until the next chunk"
    else:
        top.level, top.message = DiagnosticStatus.OK, "moving" if status.moving else "holding"
    top.values = [KeyValue(k, str(getattr(status, k))) for k in (
        "cycle", "period", "buffer_depth", "underrun_count", "deadline_misses", "lost_frames", "cycle_period_max")]
    array.status.append(top)
    for joint, state, code in zip(status.joint_names, status.drive_states, status.drive_error_codes):
        s = DiagnosticStatus(name=f"hardware: {joint}", hardware_id=status.hardware, message=state)
        s.level = DiagnosticStatus.ERROR if state == "FAULT" else (
            DiagnosticStatus.OK if state == "OPERATION_ENABLED" else DiagnosticStatus.WARN)
        s.values = [KeyValue("cia402_state", state), KeyValue("error_code_603F", f"0x{int(code):04X}")]
        array.status.append(s)
    return array


def publish_diagnostics(hardware, rate=DIAGNOSTICS_RATE):
    """Publish ``/diagnostics`` from ``hardware.status()`` at ``rate`` Hz (a rospy Timer; returns it)."""
    pub = rospy.Publisher("/diagnostics", DiagnosticArray, queue_size=10)

    def publish(_event):
        try:
            status = hardware.status()
        except HardwareProcessError:
            if rospy.is_shutdown() or rospy.core.is_shutdown_requested():
                return  # the node stops: the hardware process went first
            raise
        pub.publish(diagnostics_from_status(status))

    return rospy.Timer(rospy.Duration(1.0 / rate), publish)
