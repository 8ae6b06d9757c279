"""
The driver's feedback path: wheel_states -> odometry. Pure Python, no ROS.

Frames: wheel angles (rad) and speeds (rad/s) in the wheel order 1 front-right,
2 front-left, 3 rear-left, 4 rear-right; the body twist and displacement of each interval
in ROS base_link at its start; the pose (odometry.Odometry) that of base_link in odom.
Times are integers in nanoseconds, passed in (the sample's stamp, and the node's clock for
a sample stamped zero), so every fault of this path is a deterministic unit test
(test/test_feedback.py).

Per sample: our four joints picked by name, the array lengths and finiteness checked, then
the stamp against our clock (a stamp from the future dropped, a feed's clock ahead of ours
followed), the order of stamps (stale and repeated samples dropped, a time reset detected),
then the interval since the last sample: wrapped increments unwrapped, encoder resets
detected per wheel, gaps and clock jumps, and the forward kinematics (paper eq. 8-11) of
the interval integrated on the arc (odometry.Odometry, SE(2) exponential).

With an IMU (`imu`), each interval is also compared with it (slip.SlipDetector): while the
base slides, the pose takes the gyro's rotation and the wheels' displacement less the slide,
and `covariance` (slip.SlipCovariance) grows with the slip detected (the odometry's
covariance model, docs/interface.md).
"""

import math

from mecanum_base.core.joints import joint_indices
from mecanum_base.core.odometry import Odometry
from mecanum_base.core.slip import SlipCovariance, SlipDetector

# Feedback of wheels turning this many times max_wheel_speed is not believed: absurd
# speeds are dropped; positions that moved this fast are an encoder reset.
PLAUSIBLE = 10.0
# How far [rad] a wheel's increment may differ from what its own speeds say it turned (the
# trapezoid of the interval's end speeds) beyond half the larger end speed times dt: the
# trapezoid's own error for 100 Hz feedback and wheel accelerations up to 4000 rad/s^2
# (alpha dt^2 / 4), and a few encoder counts at 1000 counts a revolution. Beyond it the
# encoder restarted (an ESC reboot, a respawned simulation).
RESET_SLACK = 0.1


class Sample:
    """
    One wheel feedback message: stamp (ns, 0 = none), names, positions, velocities, efforts.

    Sequences as in sensor_msgs/JointState: all of one length, or empty.
    """

    __slots__ = ('stamp_ns', 'name', 'position', 'velocity', 'effort')

    def __init__(self, stamp_ns=0, name=(), position=(), velocity=(), effort=()):
        self.stamp_ns = stamp_ns
        self.name = name
        self.position = position
        self.velocity = velocity
        self.effort = effort


class FeedbackPath:
    """
    Odometry from wheel feedback that survives the faults of a real base.

    `update(sample, now_ns)` returns None for an interval integrated as it should be, else a
    reason: one of DROPPED (the sample is bad input: nothing changes, no odometry to
    publish) or of HANDLED (a fault dealt with: the pose is good at the sample's stamp).

    - Order: a stamp not newer than the newest taken is dropped (nothing is integrated
      twice; the stamps of the poses never go backwards). Two samples in a row more than
      feedback_timeout behind it, in order, are a time reset (a simulation restarted its
      clock): the interval between them is the first of the new timeline.
    - Encoder resets: a wheel whose increment disagrees with its own speeds (or, without
      speeds, is implausibly fast) restarted counting: that interval of that wheel is taken
      from its speeds (the trapezoid), or, without speeds, the whole interval is not
      integrated; the next one starts from the new positions. Counted per wheel.
    - Gaps longer than feedback_timeout: with positions (and no reset) integrated as one
      arc, so no distance is lost; with speeds only not integrated. Counted.
    - wheel_position_wrap > 0: encoders that count modulo it (2 pi for an angle sensor);
      an increment is taken modulo the wrap, the one nearest what the speeds say.
    - Stamps ahead: a sample stamped more than feedback_timeout ahead of our clock (now_ns)
      is dropped; two in a row, in order and ahead by the same (within feedback_timeout),
      are the feed's clock being ahead of ours: its offset (clock_offset_ns) is followed.
    - Clock jumps: a gap across which the increments fit the speeds over a short interval
      (at most feedback_timeout), not the stamps' long one, is the feed's clock jumping
      forward: the increments are integrated; counted, not taken for encoder resets.

    The pose (an odometry.Odometry) is this path's: from wheel feedback, or in open loop
    from the commanded twists handed on (`update_open_loop`). Configured by `configure`.
    """

    JOINT_NAMES = 'joint_names'
    ARRAY_LENGTHS = 'array_lengths'
    NOT_FINITE = 'nan_feedback'
    IMU_NOT_FINITE = 'nan_imu'
    STAMP_NOT_INCREASING = 'stamp_not_increasing'
    STAMP_IN_FUTURE = 'stamp_in_future'
    IMPLAUSIBLE = 'implausible_feedback'
    DROPPED = frozenset((JOINT_NAMES, ARRAY_LENGTHS, NOT_FINITE, STAMP_NOT_INCREASING,
                         STAMP_IN_FUTURE, IMPLAUSIBLE, IMU_NOT_FINITE))
    ENCODER_RESET = 'encoder_reset'
    FEEDBACK_GAP = 'feedback_gap'
    TIME_RESET = 'time_reset'
    CLOCK_JUMP = 'clock_jump'
    CLOCK_AHEAD = 'clock_ahead'
    HANDLED = frozenset((ENCODER_RESET, FEEDBACK_GAP, TIME_RESET, CLOCK_JUMP, CLOCK_AHEAD))

    def __init__(self, kinematics, joint_names, feedback_timeout_ns, max_wheel_speed,
                 wheel_position_wrap=0.0, imu=False, imu_pose=(0.0, 0.0, 0.0, 0.0)):
        self.pose = Odometry()    # the one pose: this path is its only writer
        self.slip = 0.0
        self.detector = self.covariance = None
        self.encoder_resets = 0   # wheels found restarted
        self.feedback_gaps = 0
        self.time_resets = 0
        self.clock_jumps = 0      # the feed's stamps jumped forward, the wheels did not
        self.clock_offset_ns = 0  # how far the feed's clock is ahead of ours (followed)
        self.detail = ''          # what was wrong with the last dropped sample
        self._wheel_twist = (0.0, 0.0, 0.0)  # the wheels' twist of the newest interval
        self.joint_names = None
        self._held = None         # open loop: (t, twist) commanded last
        self.configure(kinematics, joint_names, feedback_timeout_ns, max_wheel_speed,
                       wheel_position_wrap, imu, imu_pose)

    def configure(self, kinematics, joint_names, feedback_timeout_ns, max_wheel_speed,
                  wheel_position_wrap=0.0, imu=False, imu_pose=(0.0, 0.0, 0.0, 0.0)):
        """
        Take new parameters (the pose stays); a new joint mapping starts a new interval.

        imu: an IMU is expected (its samples are waited for, slip.SlipDetector); imu_pose
        its pose [x, y, z, yaw] in base_link.
        """
        self.kinematics = kinematics
        self.feedback_timeout_ns = int(feedback_timeout_ns)
        if self.detector is None:
            self.detector = SlipDetector(kinematics, feedback_timeout_ns, imu, imu_pose)
            self.covariance = SlipCovariance(kinematics)
        else:
            self.detector.configure(kinematics, feedback_timeout_ns, imu, imu_pose)
            self.covariance.configure(kinematics)
        self.max_wheel_speed = max_wheel_speed
        self.wheel_position_wrap = wheel_position_wrap
        names = list(joint_names)
        if names != self.joint_names:
            self.joint_names = names
            self._index = {}
            self.restart()

    def restart(self):
        """Forget the last sample: the next one starts a new interval (the pose stays)."""
        self._t = self._q = self._w = None
        self._behind = None  # (t, q, w) of a sample far behind: a time reset, if confirmed
        self._ahead = None   # (t, lead) of a sample far ahead: the feed's clock, if confirmed
        self.detector.restart()

    def reset_pose(self):
        """Pose and twist back to zero, and what the slides added (the timeline stays)."""
        self.pose.reset()
        self.covariance.reset()

    def imu(self, sample, now_ns):
        """
        Take one IMU sample (slip.ImuSample, stamp 0 = now_ns); None, or a reason dropped.

        Dropped (DROPPED's IMU_NOT_FINITE): a NaN or infinite reading. Intervals the sample
        completes are compared; while the base slides, their corrections move the pose.
        """
        if not math.isfinite(sample.gyro_z + sample.accel_x + sample.accel_y):
            self.detail = 'imu: a NaN or infinite reading'
            return self.IMU_NOT_FINITE
        if not sample.stamp_ns:
            sample.stamp_ns = now_ns
        self._judged(self.detector.imu(sample))
        return None

    def _judged(self, correction):
        """Move the pose by a slide's correction (base_link); grow the covariance."""
        pose = self.pose
        if correction is not None:
            pose.integrate(*correction)
            pose.vx, pose.vy, pose.wz = self.detector.twist(*self._wheel_twist)
        speed = math.hypot(pose.vx, pose.vy)
        for m in self.detector.motions:
            self.covariance.add(m, speed)

    def update_open_loop(self, twist, t_ns):
        """
        Open loop: the wheels were commanded twist at t_ns; integrate the one held until then.

        The twist commanded before is taken as held from its time to t_ns, and is the pose's
        twist then (a clock that went back integrates nothing).
        """
        held = self._held
        self._held = (t_ns, tuple(twist))
        if held is not None and t_ns > held[0]:
            self.pose.update_from_twist(*held[1], (t_ns - held[0]) * 1e-9)

    @property
    def newest_ns(self):
        """Stamp of the newest sample taken (ns), or None."""
        return self._t

    def _order(self, names):
        """Find our four joints in a sample's names: indices, or None (self.detail says why)."""
        key = tuple(names)
        found = self._index.get(key)
        if found is None:
            found, why = joint_indices(names, self.joint_names)
            if found is None:
                self.detail = '%s (got %s)' % (why, list(names))
                return None
            if len(self._index) > 32:  # name lists keep changing: do not grow forever
                self._index.clear()
            self._index[key] = found
        return found

    def update(self, sample, now_ns):
        """Take one feedback sample arrived at now_ns; returns None or a reason (see class)."""
        names = sample.name
        order = self._order(names)
        if order is None:
            return self.JOINT_NAMES
        n = len(names)
        position, velocity = sample.position, sample.velocity
        lp, lv, le = len(position), len(velocity), len(sample.effort)
        if (lp and lp != n) or (lv and lv != n) or (le and le != n):
            self.detail = '%d names, %d positions, %d velocities, %d efforts' % (n, lp, lv, le)
            return self.ARRAY_LENGTHS
        i1, i2, i3, i4 = order
        q = [position[i1], position[i2], position[i3], position[i4]] if lp else None
        w = [velocity[i1], velocity[i2], velocity[i3], velocity[i4]] if lv else None
        # (a sum of finite values overflows only where the motion would too: refused alike)
        if (q is None and w is None) or (q is not None and not math.isfinite(sum(q))) or (
                w is not None and not math.isfinite(sum(w))):
            self.detail = 'no data or a NaN/infinite value'
            return self.NOT_FINITE
        bound = PLAUSIBLE * self.max_wheel_speed
        if w is not None and max(map(abs, w)) > bound:
            self.detail = 'wheel speeds beyond %g rad/s' % bound
            return self.IMPLAUSIBLE
        t = sample.stamp_ns or now_ns
        lead = t - now_ns
        ahead = self._beyond_our_clock(t, lead)
        if ahead == self.STAMP_IN_FUTURE:
            return ahead
        prev_t = self._t
        if prev_t is not None and t <= prev_t:
            result = self._behind_newest(t, q, w, prev_t)
        else:
            self._behind = None
            result = self._interval(t, q, w)
        if result not in self.DROPPED and lead <= self.feedback_timeout_ns:
            self.clock_offset_ns = 0  # taken, in step with our clock
        return ahead if result is None else result

    def _beyond_our_clock(self, t, lead):
        """
        Check a sample's lead on our clock: None (take it), STAMP_IN_FUTURE or CLOCK_AHEAD.

        More than feedback_timeout ahead of our clock (beyond the feed's offset already
        followed) is a stamp from the future: dropped. The second in a row, in order, ahead
        by the same within feedback_timeout, is the feed's clock being ahead of ours (a
        robot computer's clock set wrong): its offset is followed from then on (the sample
        is taken; its stamps are kept, never stamped back). A sample in step with our clock
        taken again ends the offset. A clock at 0 (sim time before the first /clock) has not
        started: nothing is ahead of it.
        """
        timeout = self.feedback_timeout_ns
        if lead - self.clock_offset_ns <= timeout or t == lead:  # (t == lead: at 0)
            self._ahead = None
            return None
        first = self._ahead
        if first is not None and t > first[0] and abs(lead - first[1]) <= timeout:
            self._ahead = None
            self.clock_offset_ns = lead
            return self.CLOCK_AHEAD
        self._ahead = (t, lead)
        self.detail = 'stamp %.3f s ahead of our clock' % (lead * 1e-9)
        return self.STAMP_IN_FUTURE

    def _behind_newest(self, t, q, w, prev_t):
        """Take a sample not newer than the newest: stale, repeated, or a time reset."""
        behind = self._behind
        if prev_t - t > self.feedback_timeout_ns:
            if behind is not None and t > behind[0]:
                # The second in a row, in order, far behind: the clock went back. The new
                # timeline starts at the first of them; no interval crosses the jump.
                self.time_resets += 1
                self._t, self._q, self._w = behind
                self._behind = None
                result = self._interval(t, q, w)
                return self.TIME_RESET if result is None else result
            self._behind = (t, q, w)
        self.detail = 'stamp %d ns not after the newest, %d ns' % (t, prev_t)
        return self.STAMP_NOT_INCREASING

    def _interval(self, t, q, w):
        """Integrate the interval from the last sample to this one (t newer); anchor on it."""
        prev_t, prev_q, prev_w = self._t, self._q, self._w
        self._t, self._q, self._w = t, q, w
        if prev_t is None:
            return None
        dt_ns = t - prev_t
        dt = dt_ns * 1e-9
        gap = dt_ns > self.feedback_timeout_ns
        result = None
        if q is not None and prev_q is not None:
            dq, resets = self._increments(q, prev_q, w, prev_w, dt)
            if resets and gap and self._clock_jumped(q, prev_q, w, prev_w):
                # the stamps jumped forward, not the wheels: the encoders say how far
                self.clock_jumps += 1
                result = self.CLOCK_JUMP
                dq, resets, gap = [a - b for a, b in zip(q, prev_q)], 0, False
            if resets:
                self.encoder_resets += resets
                if w is None or prev_w is None or gap:
                    return self.ENCODER_RESET  # what the restarted wheel turned is unknown
                result = self.ENCODER_RESET
            elif gap:
                self.feedback_gaps += 1
                result = self.FEEDBACK_GAP
            displacement = self.kinematics.body_twist(dq)
            w_end = w if w is not None else [d / dt for d in dq]
        elif w is not None:
            if gap:
                self.feedback_gaps += 1
                return self.FEEDBACK_GAP  # what happened between is unknown
            if prev_w is None:
                w_mean = w
            else:
                w_mean = [(a + b) * 0.5 for a, b in zip(w, prev_w)]
            displacement = tuple(c * dt for c in self.kinematics.body_twist(w_mean))
            w_end = w
        else:
            return None  # positions after a sample without: nothing to integrate yet
        twist = self.kinematics.body_twist(w_end)
        if not math.isfinite(sum(displacement) + sum(twist)):
            self.detail = 'motion too large to integrate'
            return self.NOT_FINITE
        self.slip = self.kinematics.slip(w_end)
        self.pose.update(displacement, twist)
        self._wheel_twist = twist
        correction = self.detector.wheels(t, twist, displacement, self.slip)
        self.pose.vx, self.pose.vy, self.pose.wz = self.detector.twist(*twist)
        self._judged(correction)
        return result

    def _clock_jumped(self, q, prev_q, w, prev_w):
        """
        Whether the increments of a long interval fit the speeds over a short one instead.

        Each wheel turned what its mean speed gives over one common dt' of at most
        feedback_timeout (the least-squares dt', each wheel within the reset test's slack):
        the stamps jumped forward (a clock jump), not the encoders (an ESC reboot, after
        which the increments fit no common forward dt').
        """
        if w is None or prev_w is None or self.wheel_position_wrap > 0.0:
            return False
        dq = [a - b for a, b in zip(q, prev_q)]
        mean = [(a + b) * 0.5 for a, b in zip(w, prev_w)]
        norm = sum(m * m for m in mean)
        if not norm > 0.0:
            return False
        dt = sum(d * m for d, m in zip(dq, mean)) / norm
        if not 0.0 < dt <= self.feedback_timeout_ns * 1e-9:
            return False
        return all(abs(d - m * dt) <= RESET_SLACK + 0.5 * max(abs(a), abs(b)) * dt
                   for d, m, a, b in zip(dq, mean, w, prev_w))

    def _increments(self, q, prev_q, w, prev_w, dt):
        """
        Wheel angle increments of the interval, and how many wheels restarted counting.

        A restarted wheel's increment is the trapezoid of its speeds (when there are any).
        """
        wrap = self.wheel_position_wrap
        dq = [a - b for a, b in zip(q, prev_q)]
        resets = 0
        if w is not None and prev_w is not None:
            for i in range(4):
                w0, w1 = prev_w[i], w[i]
                expected = (w0 + w1) * 0.5 * dt
                d = dq[i]
                if wrap > 0.0 and math.isfinite(d):
                    d -= wrap * round((d - expected) / wrap)
                if not abs(d - expected) <= RESET_SLACK + 0.5 * max(abs(w0), abs(w1)) * dt:
                    d = expected
                    resets += 1
                dq[i] = d
        else:
            limit = PLAUSIBLE * self.max_wheel_speed * dt + RESET_SLACK
            for i in range(4):
                d = dq[i]
                if wrap > 0.0 and math.isfinite(d):
                    d = (d + 0.5 * wrap) % wrap - 0.5 * wrap
                if not abs(d) <= limit:
                    resets += 1
                dq[i] = d
        return dq, resets
