"""/diagnostics of hardware without its own (the simulated drives): one status for the hardware, one per drive."""
import dataclasses

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus

from industrial_motion.hardware.servo_model import ServoModel
from industrial_motion.hardware.sim import SimulatedHardware
from industrial_motion.ros.hardware_diagnostics import diagnostics_from_status

NAMES = ("a", "b", "c")


def sim_status():
    servo = ServoModel.for_limits(np.full(3, 2.0), np.full(3, 10.0))
    return SimulatedHardware(NAMES, 0.001, np.full(3, 10.0), servo, np.zeros(3), clock=lambda: 100.0).status()


def test_a_healthy_sim_is_ok_with_one_status_per_drive():
    array = diagnostics_from_status(sim_status())
    assert [s.name for s in array.status] == ["hardware: sim", "hardware: a", "hardware: b", "hardware: c"]
    assert array.status[0].level == DiagnosticStatus.OK
    assert {v.key for v in array.status[0].values} >= {"cycle", "underrun_count", "deadline_misses"}


def test_a_fault_is_an_error_with_its_message():
    status = dataclasses.replace(sim_status(), fault=True, fault_message="joint b: drive fault 0x8611")
    top = diagnostics_from_status(status).status[0]
    assert top.level == DiagnosticStatus.ERROR and top.message == "joint b: drive fault 0x8611"


def test_an_underrun_is_a_warning():
    top = diagnostics_from_status(dataclasses.replace(sim_status(), underrun=True)).status[0]
    assert top.level == DiagnosticStatus.WARN and "underrun" in top.message
