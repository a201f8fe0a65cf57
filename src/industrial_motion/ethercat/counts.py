"""Exact joint radians <-> encoder counts of the drives, and the INTEGER32 wrap of the wire.

Conversion (per joint, ``R = encoder_counts_per_rev * gear_ratio`` counts per joint revolution,
``d`` the direction, ``o`` the home offset):

.. math::

    c = o + d \\, \\mathrm{rint}\\!\\left(\\frac{R\\, q}{2\\pi}\\right), \\qquad
    q = d \\, \\frac{2\\pi (c - o)}{R}

``counts`` here are unwrapped (int64, multi-turn); the wire carries INTEGER32 (0x607A, 0x6064)
which wraps modulo 2^32: :func:`wrap_int32` and :class:`PositionUnwrapper` convert.
"""
import math
from dataclasses import dataclass

import numpy as np

#: The wire's INTEGER32 (0x607A target position, 0x6064 position actual value) wraps modulo 2^32.
INT32_MODULUS = 1 << 32
INT32_MIN = -(1 << 31)


@dataclass(frozen=True)
class JointScaling:
    """Vectorised joint radians <-> encoder counts of n drives (see the module docstring).

    Attributes
    ----------
    counts_per_joint_rev : (n,) array of Fraction-exact float, counts
    direction : (n,) int64 array, +1/-1
    home_offset_counts : (n,) int64 array, counts
    """

    counts_per_joint_rev: np.ndarray
    direction: np.ndarray
    home_offset_counts: np.ndarray

    @classmethod
    def from_slaves(cls, slaves):
        return cls(np.array([float(s.counts_per_joint_rev) for s in slaves]),
                   np.array([s.direction for s in slaves], dtype=np.int64),
                   np.array([s.home_offset_counts for s in slaves], dtype=np.int64))

    @property
    def counts_per_radian(self) -> np.ndarray:
        """(n,) counts/rad = R / (2 pi)."""
        return self.counts_per_joint_rev / (2.0 * math.pi)

    def to_counts(self, position) -> np.ndarray:
        """Joint positions (n,) rad -> unwrapped encoder counts (n,) int64 (nearest count)."""
        scaled = np.rint(np.asarray(position, dtype=float) * self.counts_per_joint_rev / (2.0 * math.pi))
        return self.home_offset_counts + self.direction * scaled.astype(np.int64)

    def to_radians(self, counts) -> np.ndarray:
        """Unwrapped encoder counts (n,) -> joint positions (n,) rad."""
        delta = (np.asarray(counts, dtype=np.int64) - self.home_offset_counts) * self.direction
        return delta.astype(float) * (2.0 * math.pi) / self.counts_per_joint_rev

    def velocity_to_radians(self, counts_per_second) -> np.ndarray:
        """Encoder velocity (n,) counts/s (0x606C) -> joint velocity (n,) rad/s."""
        return (np.asarray(counts_per_second, dtype=float) * self.direction * (2.0 * math.pi)
                / self.counts_per_joint_rev)

    def velocity_to_counts(self, velocity) -> np.ndarray:
        """Joint velocity (n,) rad/s -> encoder velocity (n,) counts/s (float)."""
        return np.asarray(velocity, dtype=float) * self.direction * self.counts_per_joint_rev / (2.0 * math.pi)


def wrap_int32(counts):
    """Unwrapped counts (int or int64 array) -> the INTEGER32 the wire carries (two's complement)."""
    c = np.asarray(counts, dtype=np.int64)
    wrapped = (c - INT32_MIN) % INT32_MODULUS + INT32_MIN
    return int(wrapped) if wrapped.ndim == 0 else wrapped


class PositionUnwrapper:
    """Multi-turn position from INTEGER32 readings of 0x6064 that wrap modulo 2^32.

    The first reading is taken as is (an absolute encoder within the INTEGER32 range); every
    later reading adds the signed 32-bit difference to the previous one, so a counter that wraps
    from +2^31-1 to -2^31 keeps counting up. Valid while a joint moves less than 2^31 counts per
    reading, i.e. always at bus rate.
    """

    def __init__(self, n):
        self.unwrapped = np.zeros(n, dtype=np.int64)
        self._raw = np.zeros(n, dtype=np.int64)
        self.initialized = False

    def update(self, raw) -> np.ndarray:
        """raw : (n,) INTEGER32 readings -> (n,) int64 unwrapped counts."""
        raw = np.asarray(raw, dtype=np.int64)
        if not self.initialized:
            self.unwrapped = raw.copy()
            self.initialized = True
        else:
            self.unwrapped = self.unwrapped + ((raw - self._raw - INT32_MIN) % INT32_MODULUS + INT32_MIN)
        self._raw = raw.copy()
        return self.unwrapped

    def reset(self):
        self.initialized = False
