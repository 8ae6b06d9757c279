"""
The driver's command path: cmd_vel -> four wheel speed commands. Pure Python, no ROS.

Frames: a target or commanded twist (vx, vy, wz) is in ROS base_link (x forward, y left);
wheel speeds are rad/s in the wheel order 1 front-right, 2 front-left, 3 rear-left,
4 rear-right. Times are integers in nanoseconds of the node's clock, passed in by the
caller (as diff_drive_controller's `update(time, period)`), so every fault of this path is
a deterministic unit test (test/test_command.py).

Per update: the command timeout, the body limits (limits.TwistLimiter), the inverse
kinematics (paper eq. 4-7, kinematics.MecanumKinematics) and desaturation
(kinematics.desaturate). A final finiteness guard: what comes out is always four finite
numbers. The path also schedules the stream: `tick(now_ns)` (the stream timer's) and
`timeout(now_ns)` (the deadline timer's) say whether a wheel command is due; on a clock
that moves in steps (use_sim_time: /clock) `poll(now_ns)` at each step says both, as the
two timers would.

What the wheels were commanded comes back as a `Commanded` (wheels and twist): the node
publishes the wheels and, in open loop, hands the twist on to the odometry
(feedback.FeedbackPath.update_open_loop, the one writer of the pose).
"""

from collections import namedtuple
import math

from mecanum_base.core.kinematics import desaturate

ZERO = (0.0, 0.0, 0.0)
# A finite twist this large could overflow the wheel speeds (1e308 * (1/r)): it is taken
# as its direction, in numbers the kinematics can hold. Its wheel speeds are far beyond
# any max_wheel_speed the schema accepts (> 1e90 for every geometry it accepts), so it is
# desaturated to max_wheel_speed on the fastest wheel, as a 100 m/s command is.
_HUGE = 1e100

Commanded = namedtuple('Commanded', 'wheels twist t_ns')
Commanded.__doc__ = """What the wheels were commanded at t_ns: four rad/s, and the body twist."""


class CommandPath:
    """
    The cmd_vel path: `command` takes one cmd_vel, `update(now_ns)` gives the wheel command.

    Configured by `configure` (at construction, and again whenever the parameters change:
    the last command and the stream's timing are kept). kinematics, limiter and
    max_wheel_speed are the driver's; cmd_vel_timeout_ns = 0 disables the timeout;
    command_period_ns is the stream's period, and bounds the dt the acceleration limiter
    may take (two periods: a clock jump or a stalled process gives no full step at once).
    """

    NOT_FINITE = 'nan_command'
    STALE = 'stale_command'

    def __init__(self, kinematics, limiter, max_wheel_speed, cmd_vel_timeout_ns,
                 command_period_ns):
        self.target = ZERO        # the last good cmd_vel
        self.commanded = ZERO     # the twist the wheels were last commanded
        self.wheels = [0.0, 0.0, 0.0, 0.0]  # the wheels' last command
        self.last_cmd_ns = None   # the time of the last good cmd_vel
        self.last_update_ns = None  # the time of the last wheel command
        self._off_stream = False  # whether that was sent outside the stream (not by tick)
        self._due_ns = None       # poll's next stream tick (None: at the first poll)
        self.saturations = 0      # commands scaled down to max_wheel_speed
        self.not_finite = 0       # wheel commands the final guard replaced by zeros
        self.configure(kinematics, limiter, max_wheel_speed, cmd_vel_timeout_ns,
                       command_period_ns)

    def configure(self, kinematics, limiter, max_wheel_speed, cmd_vel_timeout_ns,
                  command_period_ns):
        """Take new parameters; they apply from the next update on (the state stays)."""
        self.kinematics = kinematics
        self.limiter = limiter
        self.max_wheel_speed = max_wheel_speed
        self.cmd_vel_timeout_ns = int(cmd_vel_timeout_ns)
        self.command_period_ns = int(command_period_ns)

    def command(self, twist, now_ns, stamp_ns=0):
        """
        Take one cmd_vel (vx, vy, wz) arrived at now_ns; returns None, or why it is ignored.

        stamp_ns: the TwistStamped's stamp (0: unstamped, or a zero stamp, means now). A
        command stamped longer than cmd_vel_timeout ago is stale and ignored (as
        diff_drive_controller does); the command's age then counts from its stamp (not
        later than its arrival: a stamp from a clock ahead of ours is taken as now).
        """
        vx, vy, wz = twist
        if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(wz)):
            return self.NOT_FINITE
        t_ns = now_ns
        if stamp_ns:
            if 0 < self.cmd_vel_timeout_ns < now_ns - stamp_ns:
                return self.STALE
            t_ns = min(stamp_ns, now_ns)
        self.target = (vx, vy, wz)
        self.last_cmd_ns = t_ns
        return None

    def deadline_ns(self):
        """When the last command times out (node clock, ns), or None (none, or no timeout)."""
        if self.last_cmd_ns is None or self.cmd_vel_timeout_ns <= 0:
            return None
        return self.last_cmd_ns + self.cmd_vel_timeout_ns

    def next_tick_ns(self):
        """When the stream's next wheel command is due: a period after the last, or None."""
        if self.last_update_ns is None:
            return None
        return self.last_update_ns + self.command_period_ns

    def tick(self, now_ns):
        """
        Tick the stream at now_ns: the wheel command if one is due, else None.

        The node's stream timer calls it a period after the last wheel command (the timer is
        re-armed by each wheel command sent outside it, so a cmd_vel stream at command_rate
        or faster is the stream itself). Due, then, unless a wheel command went out outside
        the stream (a cmd_vel's own, the timeout's zero) less than half a period before:
        that call is a timer event queued before the timer was re-armed, a duplicate. A
        clock that went back: due (the command's age is unknown: zero).
        """
        last = self.last_update_ns
        if last is not None and self._off_stream and 0 <= now_ns - last < \
                self.command_period_ns // 2:
            return None
        out = self.update(now_ns)
        self._off_stream = False
        return out

    def timeout(self, now_ns):
        """
        Give the timeout's zero at now_ns, if the deadline passed since the last command.

        Else None. The node's deadline timer calls it at the deadline, so the zero goes out
        then whatever command_rate is, once.
        """
        last, deadline = self.last_update_ns, self.deadline_ns()
        if deadline is not None and deadline <= now_ns and (last is None or last < deadline):
            return self.update(now_ns)
        return None

    def defer_tick(self, now_ns):
        """Move poll's next stream tick to a period after now_ns (a command went out then)."""
        self._due_ns = now_ns + self.command_period_ns

    def poll(self, now_ns):
        """
        Say at one step of a stepped clock (now_ns) what the stream and deadline timers would.

        The timeout's zero if the deadline passed since the last command; else a stream tick
        if one is due: at the first poll, on the stream's grid of periods (a period after
        the last `defer_tick`, then every period; a clock step over several periods gives
        one tick, the grid kept, as a timer of that clock), or when the clock went back
        (the command's age is unknown: zero). Else None. A poll again at the same time gives
        nothing more, so the caller may poll at every step of the clock it hears.
        """
        period, due, last = self.command_period_ns, self._due_ns, self.last_update_ns
        zero = self.timeout(now_ns)
        if due is None or (last is not None and now_ns < last):
            self._due_ns = now_ns + period
        elif now_ns >= due:
            self._due_ns = due + ((now_ns - due) // period + 1) * period
        else:
            return zero
        if zero is not None:
            return zero
        out = self.update(now_ns)
        self._off_stream = False
        return out

    @property
    def moving(self):
        """Whether the wheels' last command was not zero."""
        return any(self.wheels)

    def active_target(self, now_ns):
        """Return the target at now_ns: the last command, or zero once it timed out (or none)."""
        if self.last_cmd_ns is None:
            return ZERO
        if self.cmd_vel_timeout_ns > 0:
            age = now_ns - self.last_cmd_ns
            # too old, or the clock went back (a restarted simulation): an unknown age
            if not 0 <= age < self.cmd_vel_timeout_ns:
                return ZERO
        return self.target

    def update(self, now_ns):
        """Command the wheels at now_ns: returns the Commanded (four finite floats, rad/s)."""
        last = self.last_update_ns
        dt = 0.0 if last is None else (now_ns - last) * 1e-9
        self.last_update_ns = now_ns
        target = self.active_target(now_ns)
        limiter = self.limiter
        if limiter.active:
            # never a longer step than two command periods
            step = min(dt, 2e-9 * self.command_period_ns)
            twist = limiter.limit(target, self.commanded, step)[0]
        else:
            twist = target
        vx, vy, wz = twist
        peak = max(abs(vx), abs(vy), abs(wz))
        if peak > _HUGE:  # its direction, beyond any max_wheel_speed (see _HUGE)
            vx, vy, wz = vx / peak, vy / peak, wz / peak
            w = self.kinematics.wheel_speeds(vx, vy, wz)
            grow = 2.0 * self.max_wheel_speed / max(map(abs, w))
            vx, vy, wz = vx * grow, vy * grow, wz * grow
        wheels, scale = desaturate(self.kinematics.wheel_speeds(vx, vy, wz),
                                   self.max_wheel_speed)
        if scale < 1.0:
            self.saturations += 1
            vx, vy, wz = vx * scale, vy * scale, wz * scale
        w1, w2, w3, w4 = wheels
        if not math.isfinite(w1 + w2 + w3 + w4):  # final guard: never a NaN on the wheels
            self.not_finite += 1
            wheels, vx, vy, wz = [0.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0
        return self._commanded(wheels, (vx, vy, wz), now_ns)

    def halt(self, now_ns):
        """
        Zero on the wheels at once, past the limits, and forget the last command.

        For a stop the limiter cannot ramp (the clock stopped: no time passes for it).
        """
        self.target, self.last_cmd_ns = ZERO, None
        self.last_update_ns = now_ns
        return self._commanded([0.0, 0.0, 0.0, 0.0], ZERO, now_ns)

    def _commanded(self, wheels, twist, now_ns):
        self.wheels, self.commanded = wheels, twist
        self._off_stream = True  # until a tick says otherwise
        return Commanded(wheels, twist, now_ns)
