"""The executor's record of the setpoint rows it generated, indexed by stream cycle (no ROS)."""
import numpy as np


class SetpointHistory:
    """Generated setpoint rows, row k at stream cycle ``first + k`` (arrays grown by concatenation).

    Per row: position ``p``, velocity ``v``, acceleration ``a`` (rad, rad/s, rad/s^2), path
    velocity ``vt`` and acceleration ``at`` per path time, path time ``tau`` (s), speed scaling
    ``s`` and its rate ``ds`` (1/s), goal id ``gid`` (0 = hold).
    """

    FIELDS = ("p", "v", "a", "vt", "at", "tau", "s", "ds", "gid")

    def __init__(self, cycle, position, tau, scale):
        n = len(position)
        self.first = int(cycle)
        self.p = np.array([position], dtype=float)
        self.v, self.a, self.vt, self.at = (np.zeros((1, n)) for _ in range(4))
        self.tau = np.array([tau], dtype=float)
        self.s = np.array([scale], dtype=float)
        self.ds = np.zeros(1)
        self.gid = np.zeros(1, dtype=np.int64)

    @property
    def end(self):
        """Stream cycle of the last row."""
        return self.first + len(self.s) - 1

    def index(self, cycle):
        k = int(cycle) - self.first
        return k if 0 <= k < len(self.s) else None

    def append(self, **rows):
        for name in self.FIELDS:
            setattr(self, name, np.concatenate([getattr(self, name), rows[name]]))

    def truncate_after(self, cycle):
        k = int(cycle) - self.first + 1
        for name in self.FIELDS:
            setattr(self, name, getattr(self, name)[:max(k, 1)])

    def trim_before(self, cycle):
        k = min(int(cycle) - self.first, len(self.s) - 1)
        if k > 0:
            for name in self.FIELDS:
                setattr(self, name, getattr(self, name)[k:])
            self.first += k
