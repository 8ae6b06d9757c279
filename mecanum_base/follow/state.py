"""
The follower's result: its state, why, and how bad (the level /diagnostics shows). Pure.

States: idle (no path yet), following, holding (the schedule has ended: the last pose is
held until the base is within goal_tolerance), done, failed, stopped. `reason` says why for
the last three:
- done: 'goal_reached' (the pose source within goal_tolerance of the path's last pose, and
  slow enough to stop within it);
- failed (the base is stopped): 'cross_track_error' (the pose source further from the path
  than max_cross_track_error), 'no_progress' (the base got no further along the path for
  progress_timeout; holding: not within goal_tolerance in that time), 'pose_timeout' (no pose
  for pose_timeout: the pose source is lost);
- stopped: 'empty_path' (an empty path was sent: stop).
Levels: OK on the path; WARN while the cross-track error is beyond half
max_cross_track_error, while the base is being recovered (its rest re-timed from where it
fell behind, in the last recovery_hold seconds) or while the floor is known worse than
traction_coefficient; ERROR when failed.
"""

from dataclasses import dataclass

IDLE, FOLLOWING, HOLDING, DONE, FAILED, STOPPED = (
    'idle', 'following', 'holding', 'done', 'failed', 'stopped')
STATES = (IDLE, FOLLOWING, HOLDING, DONE, FAILED, STOPPED)
MOVING = (FOLLOWING, HOLDING)
GOAL_REACHED, CROSS_TRACK, NO_PROGRESS, POSE_TIMEOUT, EMPTY_PATH = (
    'goal_reached', 'cross_track_error', 'no_progress', 'pose_timeout', 'empty path')
OK, WARN, ERROR = 0, 1, 2   # diagnostic_msgs/DiagnosticStatus's levels


@dataclass
class Limits:
    """What makes a run fail: max_cross_track_error [m], progress_timeout [s]."""

    max_cross_track_error: float = 0.1
    progress_timeout: float = 5.0


class Result:
    """
    The state machine of one path after another; time passed in (integer ns).

    `progress(s, cross, now_ns)` each step while moving: fails on the limits; `hold`,
    `done`, `fail`, `stop` move it on; `level(...)` is what /diagnostics shows.
    """

    def __init__(self, limits=None):
        self.limits = limits or Limits()
        self.state, self.reason = IDLE, 'no path yet'
        self.best_s = 0.0
        self.progress_ns = None
        self.holding_ns = None
        self.finished_after = None

    def start(self, now_ns):
        """Start a new path now."""
        self.state, self.reason = FOLLOWING, ''
        self.best_s, self.progress_ns, self.holding_ns = 0.0, int(now_ns), None
        self.finished_after = None

    @property
    def moving(self):
        """Whether the base is being driven (following or holding)."""
        return self.state in MOVING

    def progress(self, s, cross, slack, now_ns):
        """
        Take the base's s along the path [m] and its cross-track error [m] now.

        Progress is s beyond the best so far by slack [m] (the position tolerance); returns
        the reason it failed now, or ''.
        """
        if abs(cross) > self.limits.max_cross_track_error:
            return self.fail(CROSS_TRACK)
        if s > self.best_s + slack:
            self.best_s, self.progress_ns = s, int(now_ns)
        since = self.holding_ns if self.state == HOLDING else self.progress_ns
        if since is not None and (now_ns - since) * 1e-9 > self.limits.progress_timeout:
            return self.fail(NO_PROGRESS)
        return ''

    def hold(self, now_ns):
        """Hold the last pose: the schedule has ended."""
        if self.state != HOLDING:
            self.state, self.holding_ns = HOLDING, int(now_ns)

    def done(self, elapsed):
        """Finish: within the goal tolerance, elapsed [s] since the start."""
        self.state, self.reason = DONE, GOAL_REACHED
        self.finished_after = elapsed
        return ''

    def fail(self, reason):
        """Fail (the base stops): reason says why."""
        self.state, self.reason = FAILED, reason
        return reason

    def stop(self, reason):
        """Stop as asked: reason says why."""
        self.state, self.reason = STOPPED, reason

    def level(self, cross, recovering=False, floor_worse=False):
        """Return OK, WARN or ERROR for the cross-track error now [m] and the flags."""
        if self.state == FAILED:
            return ERROR
        if self.moving and (abs(cross) > 0.5 * self.limits.max_cross_track_error
                            or recovering or floor_worse):
            return WARN
        return OK
