"""
A watchdog on the ROS clock, kept on the steady clock. Pure Python, no ROS.

Under use_sim_time the ROS clock is /clock: with none (a sim that died, a launch file that
sets use_sim_time by mistake) it stands still, and so does every timeout measured on it.
ClockWatch is told both clocks (integer ns: the ROS clock's now, and a steady clock's) and
says when the ROS clock has not moved for `timeout_ns` of steady time: the clock stopped.
A clock that moves at any pace, faster than real time too, is not stopped; one that jumps
(back or forward) has moved. Beside it the age of the last command on the steady clock:
under a stopped clock a command times out after `timeout_ns` of steady time.
"""

# Without a command timeout, the clock is still watched (for the status): this long [ns].
STALL_NS = 1_000_000_000
# How often the driver calls update [ns] (steady time). The clock's last move is seen up to
# a period late and its stop found up to a period late again: a stopped clock's zero comes
# within cmd_vel_timeout + 2 periods (plus delivery) of the clock's last tick; 0.1 s asked.
WATCH_PERIOD_NS = 20_000_000


class ClockWatch:
    """
    Whether the ROS clock moves, judged on the steady clock.

    `update(ros_ns, steady_ns)` is called regularly (the driver: every WATCH_PERIOD_NS of
    steady time) and returns STOPPED or MOVING when that changes, else None. `command(steady_ns)`
    marks a command taken; `expired(steady_ns)` says whether the wheels must stop: the
    clock stopped and no command for timeout_ns of steady time. timeout_ns = 0 (no command
    timeout): the clock is watched after STALL_NS, and nothing expires.
    """

    STOPPED = 'clock_stopped'
    MOVING = 'clock_moving'

    def __init__(self, timeout_ns):
        self.stopped = False
        self.stops = 0               # times the clock was found stopped
        self._ros_ns = None          # the ROS clock when last seen
        self._moved_ns = None        # steady time it was last seen moving
        self._command_ns = None      # steady time of the last command
        self.configure(timeout_ns)

    def configure(self, timeout_ns):
        """Take the command timeout [ns] (0: none); the state stays."""
        self.timeout_ns = int(timeout_ns)

    @property
    def stall_ns(self):
        """How long the ROS clock may stand still before it is stopped [ns]."""
        return self.timeout_ns if self.timeout_ns > 0 else STALL_NS

    def command(self, steady_ns):
        """Mark a command taken at steady_ns."""
        self._command_ns = steady_ns

    def update(self, ros_ns, steady_ns):
        """See the clocks now; returns STOPPED or MOVING when the clock's state changes."""
        if ros_ns != self._ros_ns or self._moved_ns is None:
            self._ros_ns, self._moved_ns = ros_ns, steady_ns
            if self.stopped:
                self.stopped = False
                return self.MOVING
            return None
        if not self.stopped and steady_ns - self._moved_ns >= self.stall_ns:
            self.stopped = True
            self.stops += 1
            return self.STOPPED
        return None

    def still_for_ns(self, steady_ns):
        """How long the ROS clock has stood still, in steady time [ns] (0 if never seen)."""
        return 0 if self._moved_ns is None else steady_ns - self._moved_ns

    def expired(self, steady_ns):
        """Whether the wheels must stop: the clock stopped and the last command timed out."""
        if not self.stopped or self.timeout_ns <= 0:
            return False
        return self._command_ns is None or steady_ns - self._command_ns >= self.timeout_ns
