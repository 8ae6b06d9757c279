"""
The path follower: paths in, commands out, and an honest result. Pure; time passed in (ns).

Its parts, downward: path.py (checking the path, its grid and corners), timing.py (the
fastest schedule, and the rest of it re-timed from any state), tracking.py (the tracking
law, within the floor), state.py (the result), traction.py (what the floor transmits).

A new path (`follow`): a geometric path that starts within max_cross_track_error of the base
continues from the base's current velocity (its rest timed from the base's projection onto
it, at the base's speed along it: a path re-sent as the base drives does not stop it);
any other path starts from where the base is, at rest (the base's pose is put first). A
timed path keeps its own timing (from where the base is, a go-to first if it is not at the
path's start).

Recovery. When the base falls behind the clock's reference by more than half of
max_cross_track_error (a hole in the commands, a push, a slide), the rest of the path is
re-timed from its measured state (`timing.Schedule.rest_from`): the fastest from there
within the polygon, instead of a chase after a reference that has run ahead. A smaller lag
is closed at no more than the speed the floor has left (1 / sqrt(traction_margin) - 1 of
the path's speed: at a bound the schedule uses traction_margin of the polygon, and the
centripetal need grows with the speed squared).

The floor at run time (`set_traction`). The mu the schedule is timed with starts as the
bounds' (traction_coefficient); set_traction(mu) replaces it, lower or higher, and re-times
the rest of the path from the measured state at once (the next paths are timed with it
too). Which mu to take, and when (an estimate of the floor, how fast to trust a better
one), is the caller's.
"""

from dataclasses import dataclass
import math
from typing import Optional

from mecanum_base.follow import state as st
from mecanum_base.follow.path import distinct, Grid
from mecanum_base.follow.timing import Bounds, go_on, plan, retime, Schedule
from mecanum_base.follow.tracking import (errors, path_point, Pose, predicted, project,
                                          Reference, track, within_traction)
from mecanum_base.follow.traction import Traction
import numpy as np

__all__ = ['Bounds', 'Command', 'Follower', 'Pose', 'Reference', 'Schedule', 'Settings',
           'plan', 'retime', 'Traction']

_STOP_TIME = 0.1  # s: about how long the wheels' speed loops take to stop the base
RECOVERY_HOLD = 1.0  # s: a recovery shows as WARN for this long


@dataclass(frozen=True)
class Settings:
    """
    The follower's parameters (the node's of the same names).

    gains [1/s]; goal_tolerance (m, rad); pose_timeout [s]; smoothing [s] the reference's
    window; latency [s] how long a command takes to reach the wheels; max_cross_track_error
    [m]; progress_timeout [s]; corner_tolerance [m]; resolution [m of (x, y, k yaw)];
    (the believed mu is the bounds' traction; `Follower.set_traction` changes it).
    """

    position_gain: float = 4.0
    yaw_gain: float = 4.0
    goal_tolerance: tuple = (0.01, 0.02)
    pose_timeout: float = 0.5
    smoothing: float = 0.0
    latency: float = 0.0
    max_cross_track_error: float = 0.1
    progress_timeout: float = 5.0
    corner_tolerance: float = 0.0
    resolution: float = 0.01


@dataclass(frozen=True)
class Command:
    """
    What the follower says now: the twist to send (base_link), its state and why.

    reference: the clock's (None when not following); cross_track [m, + left of the path],
    along_track [m, + ahead of the reference], progress 0..1 along the path, level
    (state.OK / WARN / ERROR).
    """

    twist: tuple
    state: str
    reason: str
    reference: Optional[Reference]
    cross_track: float
    along_track: float
    progress: float
    level: int = st.OK


class Follower:
    """The tracking law, its schedule and its result (the module's)."""

    IDLE, FOLLOWING, HOLDING, DONE, FAILED, STOPPED = st.STATES

    def __init__(self, settings=None, bounds=None):
        self.settings, self.bounds = Settings(), None
        self.result = st.Result()
        self.schedule = None
        self.start_ns = None
        self.run_ns = None          # when the run began: its first path from rest
        self.offset = 0.0           # the schedule's time at the start [s]
        self.last_twist, self.last_ns = (0.0, 0.0, 0.0), None
        self.last = None            # the last Command
        self.recovered_ns = None    # when the rest was last re-timed from behind
        self.recoveries = 0
        self.mu_used = None         # the mu the schedule is timed with (None: no traction)
        self.configure(settings or Settings(), bounds)

    # Settings -----------------------------------------------------------------------

    def configure(self, settings, bounds=None):
        """
        Take new settings and bounds; the path being followed carries on as it was timed.

        The mu in use stays (a run-time limit, `set_traction`) unless there was none; a new
        traction_coefficient is taken with set_traction (it re-times the rest).
        """
        self.settings = settings
        self.result.limits = st.Limits(settings.max_cross_track_error,
                                       settings.progress_timeout)
        if bounds is not None:
            self.bounds = bounds
            if bounds.traction is None:
                self.mu_used = None
            elif self.mu_used is None:
                self.mu_used = bounds.traction.mu

    @property
    def traction(self):
        """Return the Traction in use: the bounds' at the mu used (None: no bound)."""
        tr = self.bounds.traction if self.bounds is not None else None
        if tr is None or self.mu_used is None or self.mu_used == tr.mu:
            return tr
        return tr.with_mu(self.mu_used)

    def timing_bounds(self):
        """Return the bounds the schedule is timed with (the floor at the mu used)."""
        tr = self.traction
        return self.bounds if tr is self.bounds.traction else self.bounds.with_traction(tr)

    # State --------------------------------------------------------------------------

    @property
    def state(self):
        """Return the state: one of state.STATES."""
        return self.result.state

    @property
    def reason(self):
        """Return why it is done, failed or stopped."""
        return self.result.reason

    @property
    def finished_after(self):
        """
        Return seconds from the run's start to done (None before).

        Paths that go on at speed from one another (re-sent as the base drives) are one run.
        """
        return self.result.finished_after

    def elapsed(self, now_ns):
        """Return the time since the start of the schedule [s] (0 without one)."""
        return 0.0 if self.start_ns is None else (now_ns - self.start_ns) * 1e-9

    def recovering(self, now_ns):
        """Whether the rest was re-timed from behind in the last RECOVERY_HOLD s."""
        return self.recovered_ns is not None and \
            (now_ns - self.recovered_ns) * 1e-9 <= RECOVERY_HOLD

    @property
    def floor_worse(self):
        """Whether the mu in use is below the bounds' (the floor worse than believed)."""
        tr = self.bounds.traction if self.bounds is not None else None
        return tr is not None and self.mu_used is not None and self.mu_used < tr.mu

    # Paths --------------------------------------------------------------------------

    def follow(self, path, pose, now_ns):
        """
        Start a checked path (path.CleanPath) from the base at pose (a Pose) now.

        Returns the Schedule started (see the module for where it starts from). Raises
        PathError, ValueError or ArithmeticError for a path that cannot be timed.
        """
        bounds, s = self.timing_bounds(), self.settings
        here = np.array([pose.x, pose.y, pose.yaw])
        points = np.asarray(path.points, dtype=float)
        # the path's yaw taken from the base's turn (the same heading, not 2 pi away)
        points[:, 2] += 2.0 * math.pi * round((here[2] - points[0, 2]) / (2.0 * math.pi))
        if path.stamps is not None:
            schedule = retime(points, path.stamps, bounds, s.resolution)
            pos_tol, yaw_tol = s.goal_tolerance
            if math.hypot(*(points[0, :2] - here[:2])) > pos_tol or \
                    abs(math.remainder(points[0, 2] - here[2], 2 * math.pi)) > yaw_tol:
                schedule = plan([here, points[0]], bounds, s.resolution).then(schedule)
            self.start(schedule, now_ns)
            return schedule
        near = math.hypot(*(points[0, :2] - here[:2])) <= s.max_cross_track_error
        velocity = self._measured(pose)
        k = bounds.kinematics.k
        pts = distinct(points, k)
        if near and len(pts) > 1 and any(abs(v) > 1e-9 for v in velocity):
            grid = Grid(pts, k, s.resolution, corner_tolerance=s.corner_tolerance)
            schedule = self._go_on(grid, bounds, pose, velocity, now_ns)
            if schedule is not None:
                self.start(schedule, now_ns)
                return schedule
        schedule = plan(np.vstack([here, points]), bounds, s.resolution, s.corner_tolerance,
                        smoothing=s.smoothing)
        self.start(schedule, now_ns)
        return schedule

    def _go_on(self, grid, bounds, pose, velocity, now_ns):
        """
        Return the schedule of a new path (its grid) that goes on from the motion now.

        While a path is followed, from where its (unsmoothed) reference is now, at its speed,
        and with its past (Schedule.past): the reference goes on without a step, and the
        base's lag with it. Else from the base's projection onto the path at its speed.
        """
        k, w = bounds.kinematics.k, self.settings.smoothing
        if self.schedule is not None and self.state == st.FOLLOWING:
            t = self.elapsed(now_ns) + self.offset
            if 0.0 <= t < self.schedule.duration:
                r = self.schedule.at(t)
                at = Pose(r.x, r.y, r.yaw, now_ns)
                s_r = project(grid, at, 0.0, k)
                if s_r <= 0.0 and np.linalg.norm((grid.q[0] - (r.x, r.y, r.yaw)) *
                                                 (1.0, 1.0, k)) > 1e-9:
                    # the path starts ahead of the reference: from the reference to it
                    grid = Grid(np.vstack([[r.x, r.y, r.yaw], grid.points]), k,
                                self.settings.resolution,
                                corner_tolerance=self.settings.corner_tolerance)
                c, sn = math.cos(r.yaw), math.sin(r.yaw)
                body = (c * r.vx + sn * r.vy, -sn * r.vx + c * r.vy, r.wz)
                return go_on(grid, bounds, w, s_r, self._speed_along(grid, s_r, at, body),
                             (self.schedule, t))
        s_b = project(grid, pose, 0.0, k)
        speed = self._speed_along(grid, s_b, pose, velocity)
        return self._lead(go_on(grid, bounds, w, s_b, speed), speed)

    def _measured(self, pose):
        """
        Return the base's twist: the last command's while it is driven, else the source's.

        While driven, the wheels' speed loops hold the base at the command (the source's
        twist lags it by their response): a schedule that goes on from the command goes on
        without a step in it.
        """
        if self.state in st.MOVING:
            return self.last_twist
        return pose.twist if pose.twist is not None else (0.0, 0.0, 0.0)

    def _speed_along(self, schedule, s, pose, twist):
        """Return sdot: the base's twist (base_link) along the path's tangent at s."""
        _, d = path_point(schedule, s)
        k = self.bounds.kinematics.k
        c, sn = math.cos(pose.yaw), math.sin(pose.yaw)
        vx, vy, wz = twist
        wx, wy = c * vx - sn * vy, sn * vx + c * vy
        return max(0.0, wx * d[0] + wy * d[1] + k * k * wz * d[2])

    def start(self, schedule, now_ns):
        """Follow this schedule from now (replacing any other); from rest or at its speed."""
        moving = self.state in st.MOVING
        self.schedule, self.start_ns = schedule, int(now_ns)
        self.offset = self._offset(schedule)
        if not moving:
            self.last_twist, self.last_ns = (0.0, 0.0, 0.0), int(now_ns)
        if not (moving and schedule.start_speed > 0.0) or self.run_ns is None:
            self.run_ns = int(now_ns)   # a path that goes on at speed goes on with the run
        self.result.start(now_ns)

    def stop(self, reason=st.EMPTY_PATH):
        """Stop: no schedule, zero twist; reason says why."""
        self.schedule = None
        self.result.stop(reason)

    # The floor ------------------------------------------------------------------------

    def set_traction(self, mu, pose, now_ns):
        """
        Time with a floor of mu from now (a run-time traction limit, lower or higher).

        The rest of the path being followed is re-timed at once from the base's measured
        state (pose, a Pose; its twist along the path, and at most what the rest can still
        take at that mu); the next paths are timed with it too. Returns whether the rest
        was re-timed. A mu that is not finite and > 0 is refused (ValueError).
        """
        mu = float(mu)
        if not (mu > 0.0 and math.isfinite(mu)):
            raise ValueError('traction mu must be finite and > 0, not %r' % mu)
        if self.bounds is None or self.bounds.traction is None or mu == self.mu_used:
            return False
        self.mu_used = mu
        if self.schedule is None or self.state != st.FOLLOWING or pose is None:
            return False
        return self._rest_from(pose, now_ns, self.timing_bounds())

    def _rest_from(self, pose, now_ns, bounds=None):
        """Re-time the rest from the measured state; True if it was."""
        sch = self.schedule
        t = self.elapsed(now_ns) + self.offset
        ref = sch.at(t)
        k = self.bounds.kinematics.k
        s_b = project(sch, pose, ref.s, k)
        rest = self._rest(sch, s_b, self._measured(pose), pose, bounds)
        if rest is None:
            return False
        self.schedule, self.start_ns = rest, int(now_ns)
        self.offset = self._offset(rest)
        return True

    def _offset(self, schedule):
        """
        Return the schedule's time at its start [s]: its smoothed reference starts there.

        From rest the reference's mean starts a window early (all of it at rest); at speed
        at the time its mean is at the start (under acceleration a mean of the poses runs
        a sigma^2 / 2 ahead of the schedule's own).
        """
        return 0.0 if schedule.start_speed > 0.0 else -self.settings.smoothing

    def _rest(self, schedule, s, twist, pose, bounds=None):
        """Re-time schedule's rest from s at the base's twist along it (None: nothing left)."""
        speed = self._speed_along(schedule, s, pose, twist)
        return self._lead(schedule.rest_from(s, speed, bounds), speed)

    def _lead(self, rest, speed):
        """
        Return rest (a schedule from the base's state) started so that its reference is there.

        At speed under acceleration a, the mean of the progress over the smoothing's
        triangle (variance w^2 / 6) runs a w^2 / 12 ahead of the schedule's own: the rest
        starts that much behind the base, so that its reference starts at the base's pose.
        """
        w = self.settings.smoothing
        if rest is None or rest.start_speed <= 0.0 or w <= 0.0 or not len(rest.acc):
            return rest
        lead = rest.acc[0] * w * w / 12.0
        return (rest.rest_from(-lead, speed) or rest) if lead != 0.0 else rest

    # Commands -----------------------------------------------------------------------

    def _command(self, twist, ref=None, cross=0.0, along=0.0, progress=0.0, level=None):
        return Command(twist, self.state, self.reason, ref, cross, along, progress,
                       self.result.level(cross) if level is None else level)

    def update(self, pose, now_ns):
        """Return the Command now for the latest pose (a Pose, or None if none came)."""
        zero = (0.0, 0.0, 0.0)
        s = self.settings
        if self.schedule is None or not self.result.moving:
            return self._command(zero, progress=1.0 if self.state == st.DONE else 0.0)
        if pose is None or (now_ns - pose.stamp_ns) * 1e-9 > s.pose_timeout:
            self.result.fail(st.POSE_TIMEOUT)
            return self._command(zero)
        dt = (now_ns - self.last_ns) * 1e-9 if self.last_ns is not None else 0.0
        k = self.bounds.kinematics.k
        ahead = predicted(pose, now_ns, s.latency)
        t = self.elapsed(now_ns) + self.offset + s.latency
        sched = self.schedule
        tr = self.traction
        spare = (1.0 / math.sqrt(tr.margin) - 1.0) if tr is not None else math.inf
        slack = s.goal_tolerance[0]
        gains = (s.position_gain, s.yaw_gain)
        out = track(sched, t, ahead, gains, k, s.smoothing, spare, slack)
        if self.state == st.FOLLOWING and sched.timing is not None and gains != (0.0, 0.0) \
                and -out.along_track > 0.5 * s.max_cross_track_error \
                and t < sched.duration:
            if self._rest_from(ahead, now_ns):  # fallen behind: the rest from here
                self.recovered_ns, self.recoveries = int(now_ns), self.recoveries + 1
                sched = self.schedule
                t = self.elapsed(now_ns) + self.offset + s.latency
                out = track(sched, t, ahead, gains, k, s.smoothing, spare, slack)
        # the result, on the pose as the source gave it (not as predicted)
        s_raw = project(sched, pose, out.s_base, k)
        cross, _ = errors(sched, pose, s_raw)
        progress = out.reference.s / sched.length if sched.length > 0 else 1.0
        if self.result.progress(sched.s_start + s_raw, cross, s.goal_tolerance[0], now_ns):
            return self._command(zero, out.reference, cross, out.along_track, progress)
        if t >= sched.duration + s.smoothing:  # the reference has come to rest
            if self._at_goal(pose, sched):
                self.result.done((now_ns - self.run_ns) * 1e-9)
                return self._command(zero, out.reference, cross, out.along_track, 1.0)
            self.result.hold(now_ns)
        twist = out.twist if all(map(math.isfinite, out.twist)) else zero
        measured = pose.twist
        twist = within_traction(tr, twist, self.last_twist, dt, measured)
        if dt > 0.0 or self.last_ns is None:
            self.last_twist, self.last_ns = twist, int(now_ns)
        else:
            twist = self.last_twist
        level = self.result.level(cross, self.recovering(now_ns), self.floor_worse)
        return self._command(twist, out.reference, cross, out.along_track, progress, level)

    def _at_goal(self, pose, sched):
        """Within goal_tolerance of the last pose, slow enough to stop within it."""
        pos_tol, yaw_tol = self.settings.goal_tolerance
        gx, gy, gyaw = sched.q[-1]
        slow = pose.vx is None or (math.hypot(pose.vx, pose.vy) * _STOP_TIME <= pos_tol
                                   and abs(pose.wz) * _STOP_TIME <= yaw_tol)
        return math.hypot(gx - pose.x, gy - pose.y) <= pos_tol and \
            abs(math.remainder(gyaw - pose.yaw, 2 * math.pi)) <= yaw_tol and slow
