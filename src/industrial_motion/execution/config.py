"""Parameters of the trajectory server's logic (config/controller.yaml), SI units."""
import math
from dataclasses import dataclass

from industrial_motion.errors import InvalidInput


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of the executor (config/controller.yaml).

    Attributes
    ----------
    period : float, s
        Bus cycle period.
    start_delay : float, s
        Shortest lead between the current cycle and the replacement cycle of a new goal (covers
        the transport of the first chunk to the hardware).
    max_start_delay : float, s
        Longest lead: the lead grows from ``start_delay`` when the hardware reports a delivery
        margin below ``delivery_margin_target`` (see :meth:`replacement_lead_cycles`).
    delivery_margin_target : float, s
        Margin wanted between a chunk's arrival at the hardware and the play of its first row.
    lookahead : float, s
        Setpoints kept queued in the hardware ahead of the current cycle.
    chunk_duration : float, s
        A new chunk is sent once less than ``lookahead - chunk_duration`` is queued.
    path_tolerance : float, rad
        Default position path tolerance (goal tolerance 0 = this; -1 = none).
    goal_tolerance : float, rad
        Default position goal tolerance.
    goal_velocity_tolerance : float, rad/s
        Default velocity goal tolerance (the joint must also have stopped to this).
    goal_time_tolerance : float, s
        Default time allowed after the trajectory's end to reach the goal tolerance.
    velocity_limit_tolerance, acceleration_limit_tolerance : float
        Relative tolerance of the fine-interpolation limit check at goal validation. Plans of
        motion_planner (sampled at the bus period) pass with 1e-6; a client's sparse waypoints of a
        time-optimal profile make the quintic overshoot its acceleration steps (measured 2-21 % at
        2 ms samples), which these tolerances bound: 2 % velocity, 5 % acceleration by default.
    jerk_limit_tolerance : float
        Relative tolerance of the jerk check at goal validation: the change of acceleration between
        two consecutive bus cycles over the period, against each joint's ``max_jerk`` (a joint
        without a jerk limit is not checked). Jerk-limited plans pass with 1e-6.
    position_limit_tolerance : float, rad
        Absolute tolerance of the position-limit check.
    max_scaling_rate : float, 1/s
        Fastest change of the speed-scaling factor requested by the user.
    max_scaling_acceleration : float, 1/s^2
        Largest second derivative of the speed-scaling factor for a user change (the factor
        follows an S-curve, so joint accelerations stay continuous).
    start_timeout : float, s
        Longest time the hardware may take to report that it played a goal's first row, counted
        from the cycle that row was due: then the goal is aborted (the hardware refused or never
        got its setpoints: stopped on a fault, its node gone). Well above the delivery delays of an
        ordinary host (0.1-0.4 s measured on a loaded 2-core VM).
    """

    period: float = 0.001
    start_delay: float = 0.01
    max_start_delay: float = 0.1
    delivery_margin_target: float = 0.005
    lookahead: float = 0.2
    chunk_duration: float = 0.1
    path_tolerance: float = 0.1
    goal_tolerance: float = 0.01
    goal_velocity_tolerance: float = 0.05
    goal_time_tolerance: float = 0.5
    velocity_limit_tolerance: float = 0.02
    acceleration_limit_tolerance: float = 0.05
    jerk_limit_tolerance: float = 0.05
    position_limit_tolerance: float = 1e-6
    max_scaling_rate: float = 2.0
    max_scaling_acceleration: float = 20.0
    start_timeout: float = 2.0

    def __post_init__(self):
        """Reject a non-finite field, a non-positive period / lookahead / chunk / rate, a negative tolerance.

        Raises
        ------
        InvalidInput
            Names the field, its value and the bound.
        """
        positive = ("period", "lookahead", "chunk_duration", "max_scaling_rate", "max_scaling_acceleration",
                    "start_timeout")
        for f in self.__dataclass_fields__:
            value = getattr(self, f)
            if not math.isfinite(value):
                raise InvalidInput(f"controller config {f} = {value} is not finite")
            if f in positive and value <= 0.0:
                raise InvalidInput(f"controller config {f} = {value} must be > 0")
            if f not in positive and value < 0.0:
                raise InvalidInput(f"controller config {f} = {value} must be >= 0")

    @property
    def start_delay_cycles(self):
        """Replacement lead in cycles (>= 1)."""
        return max(1, int(math.ceil(self.start_delay / self.period - 1e-9)))

    def replacement_lead_cycles(self, delivery_margin_min):
        """Lead of a replacement in cycles, from the lowest delivery margin the hardware reported.

        ``start_delay`` plus what the worst observed chunk lacked of ``delivery_margin_target``
        (``delivery_margin_min`` cycles, None = nothing reported yet), at most ``max_start_delay``.
        """
        lead = self.start_delay_cycles
        if delivery_margin_min is not None:
            target = int(math.ceil(self.delivery_margin_target / self.period - 1e-9))
            lead += max(0, target - int(delivery_margin_min))
        longest = max(self.start_delay_cycles, int(math.ceil(self.max_start_delay / self.period - 1e-9)))
        return min(lead, longest)

    @property
    def lookahead_cycles(self):
        """Lookahead in cycles (> the longest replacement lead)."""
        longest = int(math.ceil(self.max_start_delay / self.period - 1e-9))
        return max(self.start_delay_cycles + 1, longest + 1, int(round(self.lookahead / self.period)))

    @property
    def start_timeout_cycles(self):
        """``start_timeout`` in cycles (>= 1)."""
        return max(1, int(math.ceil(self.start_timeout / self.period - 1e-9)))

    @property
    def chunk_cycles(self):
        """Refill threshold in cycles."""
        return max(1, int(round(self.chunk_duration / self.period)))

