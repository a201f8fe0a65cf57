"""The hardware's own stop: every joint to rest after the same whole number of bus cycles.

Used by the setpoint buffer (underrun while moving, halt on a fault) and by the EtherCAT cycle (a
latched bus or drive fault). From position ``p0`` and velocity ``v0`` (rad, rad/s) at ``start_cycle``
each joint decelerates at the constant ``v0 / D``; ``D`` is the longest ``|v0_i| / a_max_i`` rounded
up to whole cycles, so ``|a_i| <= a_max_i`` and all joints stop together on the straight line in
joint space from ``p0`` along ``v0``:

.. math::  p(\\tau) = p_0 + v_0 \\left(\\tau - \\frac{\\tau^2}{2D}\\right), \\quad
           v(\\tau) = v_0 \\left(1 - \\frac{\\tau}{D}\\right), \\quad 0 \\le \\tau \\le D
"""
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SynchronizedStop:
    """A stop ramp from (``position``, ``velocity``) at bus ``start_cycle``, lasting ``duration`` s."""

    start_cycle: int
    position: np.ndarray   # (n,) rad
    velocity: np.ndarray   # (n,) rad/s
    duration: float        # s, a whole number of periods (>= one)
    period: float          # s, bus cycle

    @classmethod
    def plan(cls, start_cycle, position, velocity, max_acceleration, period) -> "SynchronizedStop":
        """The ramp to rest within ``max_acceleration`` (n,) rad/s^2 at the bus ``period`` s."""
        v0 = np.array(velocity, dtype=float)
        stop_time = float(np.max(np.abs(v0) / np.asarray(max_acceleration, dtype=float)))
        steps = max(1, math.ceil(stop_time / period - 1e-9))
        return cls(int(start_cycle), np.array(position, dtype=float), v0, steps * period, float(period))

    def sample(self, cycle):
        """(position (n,) rad, velocity (n,) rad/s) at bus ``cycle`` (held at rest after the end)."""
        tau = min((cycle - self.start_cycle) * self.period, self.duration)
        p = self.position + self.velocity * (tau - tau * tau / (2.0 * self.duration))
        if tau >= self.duration:
            return p, np.zeros_like(self.velocity)
        return p, self.velocity * (1.0 - tau / self.duration)
