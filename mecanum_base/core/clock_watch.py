"""
Whether a ROS clock has stopped, seen from the steady (wall) clock. Pure Python.

No frames: time only. Under use_sim_time a clock that no /clock moves stands still (the
simulator died, or was never started, or a launch file set use_sim_time by mistake);
timers on it never fire, and a command timeout counted in it never runs out. ClockWatch is
told both times (integer ns: the ROS clock's now and a steady clock's) now and then, and
says the clock stopped when it has not moved for `timeout_ns` of steady time. A clock that
moves, however slowly or fast, or that jumps (back or forward), has not stopped.

Before its first tick (ROS time 0 all along: use_sim_time, and no /clock has come yet, a
simulation still starting) the clock is not stopped but `waiting`: nothing has run on it
yet, so nothing can have stopped; `waited_for` says how long, and `wait_long` whether that
is longer than WAIT_WARN_NS (the driver then warns).

Beside it the age of the last command on the steady clock (`command`, `expired`): under a
stopped clock a command times out after timeout_ns of steady time instead. The driver and
the sim both run their command timeout on it.
"""

# How often the driver calls update [ns] (steady time). The clock's last move is seen up to
# a period late and its stop found up to a period late again: a stopped clock's zero comes
# within cmd_vel_timeout + 2 periods (plus delivery) of the clock's last tick; 0.1 s asked.
WATCH_PERIOD_NS = 20_000_000
# How long a wait for the first /clock is starting up (a fleet of 20 on a loaded machine
# takes seconds to start its sim), and past which it is worth a warning [ns], steady time.
WAIT_WARN_NS = 10_000_000_000


class ClockWatch:
    """
    The ROS clock has stopped when it has not moved for timeout_ns of steady time.

    timeout_ns = 0: never stopped. Configured by `configure` (the state stays). `stops`
    counts the times it was found stopped (by update).
    """

    def __init__(self, timeout_ns):
        self.stops = 0
        self._last = None       # the ROS time last seen [ns]
        self._moved_at = None   # the steady time it was seen to move [ns]
        self._stopped = False   # as the last update found it
        self._command_at = None  # the steady time of the last command [ns]
        self._first_seen = None  # the steady time of the first update [ns]
        self.waiting = True     # no ROS time yet: 0 in every update so far
        self.configure(timeout_ns)

    def configure(self, timeout_ns):
        """Take a new timeout [ns] (0: never stopped); what was seen stays."""
        self.timeout_ns = int(timeout_ns)

    def update(self, ros_ns, steady_ns):
        """Take both clocks now; return whether the ROS clock has stopped."""
        if self._first_seen is None:
            self._first_seen = steady_ns
        if ros_ns != 0:
            self.waiting = False
        if ros_ns != self._last or self._moved_at is None:
            self._last, self._moved_at = ros_ns, steady_ns
        stopped = self.stopped(steady_ns)
        if stopped and not self._stopped:
            self.stops += 1
        self._stopped = stopped
        return stopped

    def stopped(self, steady_ns):
        """Return whether the ROS clock, once started, has stood for timeout_ns by steady_ns."""
        return (self.timeout_ns > 0 and self._moved_at is not None and not self.waiting
                and steady_ns - self._moved_at > self.timeout_ns)

    def waited_for(self, steady_ns):
        """Return the steady time waited for the clock's first tick [s] (0 once it came)."""
        if not self.waiting or self._first_seen is None:
            return 0.0
        return (steady_ns - self._first_seen) * 1e-9

    def wait_long(self, steady_ns):
        """Return whether the wait for the first tick has lasted longer than WAIT_WARN_NS."""
        return self.waiting and self._first_seen is not None and \
            steady_ns - self._first_seen > WAIT_WARN_NS

    def stalled_for(self, steady_ns):
        """Return the steady time since the ROS clock last moved [s]."""
        return 0.0 if self._moved_at is None else (steady_ns - self._moved_at) * 1e-9

    def command(self, steady_ns):
        """Mark a command taken at steady_ns."""
        self._command_at = steady_ns

    def expired(self, steady_ns):
        """
        Return whether a command must stop: the clock stopped, the last command timed out.

        Timed out: more than timeout_ns of steady time since it (or no command at all).
        """
        if not self.stopped(steady_ns):
            return False
        return self._command_at is None or steady_ns - self._command_at > self.timeout_ns
