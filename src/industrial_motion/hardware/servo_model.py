"""The servo model of a CSP drive, shared by the simulated hardware and the virtual EtherCAT drives.

Simulated drives behind the :class:`~industrial_motion.hardware.interface.HardwareInterface`.

Each joint is a drive in cyclic synchronous position mode (CSP, CiA 402 mode 8) modelled as a
proportional position loop with velocity feed-forward and a finite bandwidth, whose velocity
command is saturated in velocity and in acceleration:

.. math::

    \\dot q_{cmd,k} = \\mathrm{sat}_{v}\\big(k_{ff}\\,\\dot q_{sp,k} + \\omega_b (q_{sp,k} - q_k)\\big),\\qquad
    \\dot q_{k+1} = \\dot q_k + \\mathrm{sat}_{a\\,T}(\\dot q_{cmd,k} - \\dot q_k),\\qquad
    q_{k+1} = q_k + T\\,\\tfrac12(\\dot q_k + \\dot q_{k+1})

with :math:`\\omega_b = 2\\pi f_b` (rad/s), the bus period :math:`T` and a setpoint applied one
cycle after it was written (the bus transport delay of a real CSP drive). The following error
:math:`q_{sp} - q` is therefore non-zero whenever the setpoint accelerates, and grows without
bound when the setpoint asks for more than the saturation allows.

One model, vectorised over joints (an array of one element for a single drive).
"""
from dataclasses import dataclass

import numpy as np

from industrial_motion.errors import InvalidInput

#: Hz, default position-loop bandwidth of the simulated drives.
DEFAULT_BANDWIDTH = 40.0
#: Drive saturation relative to the planning limits of the robot model (drives are sized larger).
DEFAULT_SATURATION_FACTOR = 1.5


@dataclass(frozen=True)
class ServoModel:
    """Parameters of the simulated CSP drives.

    Attributes
    ----------
    bandwidth : float, Hz
        Position-loop bandwidth :math:`f_b`.
    velocity_feedforward : float
        Gain :math:`k_{ff}` of the setpoint velocity fed forward (1 = full feed-forward).
    max_velocity : (n,) array, rad/s
        Velocity saturation.
    max_acceleration : (n,) array, rad/s^2
        Acceleration saturation.
    """

    bandwidth: float
    velocity_feedforward: float
    max_velocity: np.ndarray
    max_acceleration: np.ndarray

    @staticmethod
    def for_limits(max_velocity, max_acceleration, bandwidth=DEFAULT_BANDWIDTH,
                   saturation_factor=DEFAULT_SATURATION_FACTOR, velocity_feedforward=1.0):
        """Servo model whose saturation is ``saturation_factor`` times the planning limits."""
        return ServoModel(float(bandwidth), float(velocity_feedforward),
                          saturation_factor * np.asarray(max_velocity, dtype=float),
                          saturation_factor * np.asarray(max_acceleration, dtype=float))


class SimulatedDrives:
    """State of n simulated drives stepped once per bus cycle (vectorised over joints).

    Parameters
    ----------
    servo : ServoModel
    period : float, s
    initial_position : (n,) array, rad
    """

    def __init__(self, servo, period, initial_position):
        self.servo = servo
        self.period = float(period)
        self.position = np.array(initial_position, dtype=float)
        self.velocity = np.zeros_like(self.position)
        n = self.position.shape[0]
        if servo.max_velocity.shape != (n,) or servo.max_acceleration.shape != (n,):
            raise InvalidInput(f"ServoModel limits must have shape ({n},), got {servo.max_velocity.shape} "
                               f"and {servo.max_acceleration.shape}")
        if not servo.bandwidth > 0.0 or servo.bandwidth * self.period >= 0.5 / np.pi:
            raise InvalidInput(f"ServoModel.bandwidth {servo.bandwidth} Hz must be in (0, {0.5 / np.pi / period:.1f}) "
                               f"Hz for a stable loop at period {period} s")
        self._pending = None  # setpoint written this cycle, applied at the next step (transport delay)

    def write(self, position, velocity):
        """Latch a setpoint; it takes effect at the next :meth:`step` (one-cycle transport delay)."""
        self._pending = (np.asarray(position, dtype=float), np.asarray(velocity, dtype=float))

    def step(self):
        """Advance the drives by one period with the latched setpoint (holds when none was written)."""
        if self._pending is None:
            target_p, target_v = self.position, np.zeros_like(self.position)
        else:
            target_p, target_v = self._pending
        s = self.servo
        v_cmd = s.velocity_feedforward * target_v + 2.0 * np.pi * s.bandwidth * (target_p - self.position)
        v_cmd = np.clip(v_cmd, -s.max_velocity, s.max_velocity)
        dv_max = s.max_acceleration * self.period
        v_new = self.velocity + np.clip(v_cmd - self.velocity, -dv_max, dv_max)
        self.position = self.position + 0.5 * self.period * (self.velocity + v_new)
        self.velocity = v_new
