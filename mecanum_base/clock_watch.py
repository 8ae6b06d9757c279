"""
Whether a ROS clock has stopped, seen from the steady (wall) clock. Pure Python.

No frames: time only. Under use_sim_time a clock that no /clock moves stands still (the
simulator died, or was never started); timers on it never fire, and a command timeout
counted in it never runs out. ClockWatch is told both times now and then, and says the
clock stopped when it has not moved for `timeout_ns` of steady time. A clock that moves,
however slowly or fast, has not stopped.
"""


class ClockWatch:
    """The ROS clock has stopped when it has not moved for timeout_ns of steady time."""

    def __init__(self, timeout_ns):
        self.timeout_ns = int(timeout_ns)  # 0: never stopped
        self._last = None       # the ROS time last seen [ns]
        self._moved_at = None   # the steady time it was seen to move [ns]

    def update(self, ros_ns, steady_ns):
        """Take both clocks now; return whether the ROS clock has stopped."""
        if ros_ns != self._last or self._moved_at is None:
            self._last, self._moved_at = ros_ns, steady_ns
        return self.stopped(steady_ns)

    def stopped(self, steady_ns):
        """Return whether the ROS clock has not moved for timeout_ns by steady_ns."""
        return (self.timeout_ns > 0 and self._moved_at is not None
                and steady_ns - self._moved_at > self.timeout_ns)

    def stalled_for(self, steady_ns):
        """Return the steady time since the ROS clock last moved [s]."""
        return 0.0 if self._moved_at is None else (steady_ns - self._moved_at) * 1e-9
