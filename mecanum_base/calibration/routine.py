"""
The live calibration's routine: what to command when, with the time passed in. Pure Python.

Frames: ROS (REP 103/105), the commanded twists (vx, vy, wz) in base_link. Times are
integer nanoseconds on the node's clock (sim time under use_sim_time), given by the caller;
the segments are cut on the wheels' timeline (the stamps of the wheel_states taken), so that
the fit's windows and the report's segments are the same instants.
"""

from mecanum_base.core.stamps import NS_PER_S


def routine(speed, turn_speed, size, angle, pause=1.0):
    """
    Make the live routine: [(segment, seconds, (vx, vy, wz))], ROS frame, pauses named 'stop'.

    Straight out and back, sideways left and right, a rotation each way, then a square.
    """
    d, t = size / speed, angle / turn_speed
    moves = [('straight', d, (speed, 0.0, 0.0)), ('straight', d, (-speed, 0.0, 0.0)),
             ('sideways', d, (0.0, speed, 0.0)), ('sideways', d, (0.0, -speed, 0.0)),
             ('rotation', t, (0.0, 0.0, turn_speed)), ('rotation', t, (0.0, 0.0, -turn_speed)),
             ('square', d, (speed, 0.0, 0.0)), ('square', d, (0.0, speed, 0.0)),
             ('square', d, (-speed, 0.0, 0.0)), ('square', d, (0.0, -speed, 0.0))]
    out = [('stop', pause, (0.0, 0.0, 0.0))]
    for move in moves:
        out += [move, ('stop', pause, (0.0, 0.0, 0.0))]
    return out


class Routine:
    """Step through a routine's segments by the time given; remember where each began."""

    def __init__(self, steps):
        self.steps = list(steps)
        self.step = None           # index of the segment being driven, None before the start
        self._step_start_ns = None
        self.boundaries = []       # (wheels' stamp ns, step index) where each segment began

    @property
    def done(self):
        """Whether every segment has been driven."""
        return self.step is not None and self.step >= len(self.steps)

    @property
    def seconds(self):
        """How long the routine takes, s."""
        return sum(s[1] for s in self.steps)

    def twist(self, now_ns, wheel_ns):
        """
        Give the twist to command at now_ns, or None once the routine is done.

        The first call starts it; wheel_ns is the stamp of the newest wheel_states, the
        segments' boundaries on the wheels' timeline.
        """
        if self.step is None:
            self.step, self._step_start_ns = 0, now_ns
            self.boundaries.append((wheel_ns, 0))
        while not self.done and now_ns - self._step_start_ns >= round(
                self.steps[self.step][1] * NS_PER_S):
            self._step_start_ns += round(self.steps[self.step][1] * NS_PER_S)
            self.step += 1
            self.boundaries.append((wheel_ns, self.step))
        return None if self.done else self.steps[self.step][2]

    def segments(self):
        """List the routine's moves as (name, start ns, end ns) on the wheels' timeline."""
        out = []
        for (start, i), (end, _) in zip(self.boundaries[:-1], self.boundaries[1:]):
            if self.steps[i][0] != 'stop':
                out.append((self.steps[i][0], start, end))
        return out
