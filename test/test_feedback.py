"""
The driver's feedback path (mecanum_base.core.feedback), with the time passed in.

Each fault of a real base a deterministic test.

The feedback played here is that of a constant body twist, so the exact pose is the closed
form (test_odometry.closed_form) and the integration, exact for a constant twist, may differ
from it by rounding only: a few ulps per interval.
"""

import math
import random

from hypothesis import given, settings
from hypothesis import strategies as st
from lanes import examples
from mecanum_base.core.feedback import FeedbackPath, RESET_SLACK, Sample
from mecanum_base.core.kinematics import MecanumKinematics, NULL_DIRECTION
import numpy as np
import pytest
from test_odometry import angle_diff, closed_form, EPS, step_tol

KIN = MecanumKinematics(0.05, 0.2, 0.15)
JOINTS = ['fr', 'fl', 'rl', 'rr']
MS = 1_000_000  # ns
S = 1_000_000_000
T0 = 5 * S
TIMEOUT = 500 * MS  # feedback_timeout
MAX_W = 30.0  # max_wheel_speed
NOW = 10 ** 15  # arrival time: only used for samples stamped zero


def make(timeout_ns=TIMEOUT, wrap=0.0):
    """Make a feedback path with the driver's defaults."""
    return FeedbackPath(KIN, JOINTS, timeout_ns, MAX_W, wrap)


def sample(t_ns, q=None, w=None, order=(0, 1, 2, 3), names=JOINTS):
    """Make a Sample at t_ns with the joints in the given order."""
    return Sample(t_ns, [names[i] for i in order],
                  [float(q[i]) for i in order] if q is not None else [],
                  [float(w[i]) for i in order] if w is not None else [])


def feed(f, twist, times, positions=True, velocities=True, q0=None, slip=0.0, t_ref=None,
         shuffle=None):
    """Play feedback of a constant body twist at the given stamps; returns the results."""
    w = KIN.inverse(*twist) + slip * NULL_DIRECTION
    q0 = np.zeros(4) if q0 is None else np.asarray(q0, float)
    t_ref = times[0] if t_ref is None else t_ref
    out = []
    for t in times:
        order = list(range(4))
        if shuffle is not None:
            shuffle.shuffle(order)
        q = q0 + w * ((t - t_ref) / S)
        out.append(f.update(sample(t, q if positions else None, w if velocities else None,
                                   order), NOW))
    return out


def pose_of(f):
    """Return (x, y, yaw) of the path's pose."""
    return f.pose.x, f.pose.y, f.pose.yaw


def assert_pose(f, expected, n, size=2.0):
    """Pose equal to the expected one, to the rounding of n intervals."""
    x, y, yaw = pose_of(f)
    assert x == pytest.approx(expected[0], abs=step_tol(n, size))
    assert y == pytest.approx(expected[1], abs=step_tol(n, size))
    assert angle_diff(yaw, expected[2]) == pytest.approx(0.0, abs=step_tol(n, size))


def stream(n=100, dt_ns=10 * MS, t0=T0):
    """Return the stamps of n intervals from t0."""
    return [t0 + i * dt_ns for i in range(n + 1)]


TWIST = (0.4, -0.25, 0.8)


# In order --------------------------------------------------------------------------------

@pytest.mark.parametrize('positions, velocities', [(True, True), (True, False), (False, True)])
def test_paths_match_the_closed_form(positions, velocities):
    f = make()
    times = stream(300)
    assert all(r is None for r in feed(f, TWIST, times, positions, velocities,
                                       shuffle=random.Random(1)))
    assert_pose(f, closed_form(*TWIST, 3.0), 300)
    assert (f.pose.vx, f.pose.vy, f.pose.wz) == pytest.approx(TWIST, abs=1e-12)
    assert f.slip == pytest.approx(0.0, abs=1e-12)
    assert f.newest_ns == times[-1]


def test_positions_are_what_turned_not_the_speeds():
    """Speeds that read 20 % high (within what a reset is not): positions move the pose."""
    w = KIN.inverse(*TWIST)
    f = make()
    for i in range(101):
        t = 0.01 * i
        assert f.update(sample(T0 + i * 10 * MS, w * t, 1.2 * w), NOW) is None
    assert_pose(f, closed_form(*TWIST, 1.0), 100)
    assert (f.pose.vx, f.pose.vy, f.pose.wz) == pytest.approx([1.2 * c for c in TWIST])


def test_velocity_path_is_the_trapezoid():
    """Wheel speeds ramping linearly: the trapezoid gives the exact wheel displacement."""
    fv, fq = make(), make()
    w_end = KIN.inverse(0.5, 0.2, 0.6)
    for i in range(51):
        s = i / 50
        t = T0 + i * 10 * MS
        fv.update(sample(t, None, w_end * s), NOW)
        fq.update(sample(t, w_end * (0.25 * s * s), None), NOW)
    assert_pose(fv, pose_of(fq), 50, size=1.0)


def test_slip_reported_and_moves_nothing():
    f = make()
    feed(f, (0.2, 0.0, 0.0), stream(2), slip=0.7)
    assert f.slip == pytest.approx(0.7, abs=1e-12)
    assert_pose(f, closed_form(0.2, 0.0, 0.0, 0.02), 2)


def test_zero_stamp_is_the_arrival_time():
    f = make()
    w = KIN.inverse(*TWIST)
    f.update(sample(0, None, w), NOW)
    f.update(sample(0, None, w), NOW + 10 * MS)
    assert f.newest_ns == NOW + 10 * MS
    assert_pose(f, closed_form(*TWIST, 0.01), 1)


# Bad input -------------------------------------------------------------------------------

def test_bad_samples_dropped_and_the_interval_spans_them():
    """Each bad sample changes nothing; the next good one integrates from the last good."""
    w = KIN.inverse(*TWIST)
    f = make()
    assert f.update(sample(T0, 0 * w, w), NOW) is None
    t = T0 + 10 * MS
    bad = [
        (Sample(t, ['a', 'b', 'c', 'd'], [0.0] * 4, []), FeedbackPath.JOINT_NAMES),
        (Sample(t, JOINTS[:3], [0.0] * 3, []), FeedbackPath.JOINT_NAMES),
        (Sample(t, JOINTS + ['fr'], [0.0] * 5, []), FeedbackPath.JOINT_NAMES),
        (Sample(t, JOINTS, [0.0] * 3, [0.0] * 4), FeedbackPath.ARRAY_LENGTHS),
        (Sample(t, JOINTS, [0.0] * 4, [0.0] * 4, [0.0] * 2), FeedbackPath.ARRAY_LENGTHS),
        (Sample(t, JOINTS, [], []), FeedbackPath.NOT_FINITE),
        (Sample(t, JOINTS, [math.nan, 0.0, 0.0, 0.0], []), FeedbackPath.NOT_FINITE),
        (Sample(t, JOINTS, [], [0.0, math.inf, 0.0, 0.0]), FeedbackPath.NOT_FINITE),
        (Sample(t, JOINTS, list(w * 0.01), list(w * 1e3)), FeedbackPath.IMPLAUSIBLE),
    ]
    for s, reason in bad:
        assert f.update(s, NOW) == reason, s.name
        assert f.detail
        assert pose_of(f) == (0.0, 0.0, 0.0) and f.newest_ns == T0
    assert f.update(sample(T0 + 20 * MS, w * 0.02, w), NOW) is None
    assert_pose(f, closed_form(*TWIST, 0.02), 1)


def test_other_joints_ignored_ours_by_name():
    w = KIN.inverse(*TWIST)
    names = JOINTS + ['arm']
    f = make()
    for i, t in enumerate(stream(10)):
        q = np.append(w * (i * 0.01), 7.0 * i)
        f.update(sample(t, q, np.append(w, -3.0), order=[4, 2, 0, 3, 1], names=names), NOW)
    assert_pose(f, closed_form(*TWIST, 0.1), 10)


def test_new_joint_mapping_starts_a_new_interval():
    w = KIN.inverse(*TWIST)
    f = make()
    feed(f, TWIST, stream(1))
    at = pose_of(f)
    f.configure(KIN, ['fl', 'fr', 'rl', 'rr'], TIMEOUT, MAX_W)
    assert f.update(sample(T0 + 20 * MS, w * 0.02, w), NOW) is None
    assert pose_of(f) == at
    f.configure(KIN, ['fl', 'fr', 'rl', 'rr'], TIMEOUT, MAX_W)  # the same again: nothing restarts
    assert f.update(sample(T0 + 30 * MS, w * 0.03, w), NOW) is None
    assert pose_of(f) != at


# Order -----------------------------------------------------------------------------------

def test_a_reordered_stream_integrates_each_interval_once():
    """Stamps 0, .01, .04, .02, .03, .05, .05, .06 at 1 m/s: 0.06 m, not 0.07."""
    f = make()
    w = KIN.inverse(1.0, 0.0, 0.0)
    results = []
    for ms in [0, 10, 40, 20, 30, 50, 50, 60]:
        results.append(f.update(sample(T0 + ms * MS, w * (ms / 1000), w), NOW))
    assert results.count(FeedbackPath.STAMP_NOT_INCREASING) == 3
    assert f.pose.x == pytest.approx(0.06, abs=4 * 8 * 1e-16)


@settings(max_examples=examples(200), deadline=None)
@given(st.lists(st.integers(0, 30), min_size=2, max_size=60), st.booleans())
def test_reordered_or_repeated_never_more_than_in_order(indices, positions):
    """
    Any order, any repeats: only newer stamps are taken, each interval once.

    At constant speed the distance is then exactly that between the first sample and the
    newest, never more than the in-order stream's; the stamps taken only increase.
    """
    f = make()
    v = 1.0
    w = KIN.inverse(v, 0.0, 0.0)
    taken = []
    for i in indices:  # 30 intervals of 10 ms: all within feedback_timeout
        t = T0 + i * 10 * MS
        r = f.update(sample(t, w * (i * 0.01) if positions else None, w), NOW)
        if r is None:
            taken.append(t)
    assert taken == sorted(set(taken)) and taken[0] == T0 + indices[0] * 10 * MS
    span = (max(indices) - indices[0]) * 0.01
    assert f.pose.x == pytest.approx(v * max(span, 0.0), abs=step_tol(len(indices), 1.0))
    assert f.pose.x <= v * 0.3 + step_tol(len(indices), 1.0)


def test_one_stale_sample_far_behind_is_dropped():
    f = make()
    ref = make()
    times = stream(100)
    feed(ref, TWIST, times)
    w = KIN.inverse(*TWIST)
    for i, t in enumerate(times):
        f.update(sample(t, w * ((t - T0) / S), w), NOW)
        if i == 60:
            r = f.update(sample(T0 - 10 * S, 0 * w, w), NOW)  # a stray far behind
            assert r == FeedbackPath.STAMP_NOT_INCREASING
    assert f.time_resets == 0
    assert_pose(f, pose_of(ref), 100)


def test_time_reset_re_anchors_without_a_jump():
    """The clock went back (a simulation restarted /clock, and its encoders): no jump."""
    f = make()
    feed(f, TWIST, stream(100))  # 5 .. 6 s
    before = pose_of(f)
    # a new timeline from 1 ms (a zero stamp would mean "now"), positions from zero
    results = feed(f, TWIST, stream(100, t0=MS))
    # the first sample far behind is held; the second confirms: the new timeline's first
    # interval is integrated from the first, and the stamps run on from there
    assert results[0] == FeedbackPath.STAMP_NOT_INCREASING
    assert results[1] == FeedbackPath.TIME_RESET and f.time_resets == 1
    assert all(r is None for r in results[2:])
    assert f.newest_ns == MS + 100 * 10 * MS
    assert_pose(f, closed_form(*TWIST, 1.0, *before), 200)


def test_a_jump_back_within_the_timeout_is_not_a_time_reset():
    f = make()
    feed(f, TWIST, stream(100))
    results = feed(f, TWIST, stream(5, t0=T0 + S - 200 * MS))
    assert all(r == FeedbackPath.STAMP_NOT_INCREASING for r in results)
    assert f.time_resets == 0


# Encoder resets --------------------------------------------------------------------------

@pytest.mark.parametrize('wheels', [[1], [0, 1, 2, 3]])
@pytest.mark.parametrize('pause_ms', [10, 200, 490])
def test_encoder_reset_with_speeds_keeps_the_distance(wheels, pause_ms):
    """
    One wheel's ESC reboots, or all four (a respawned sim), after any pause.

    Within the timeout the restarted wheels' interval is taken from their speeds; no jump.
    """
    w = KIN.inverse(*TWIST)
    f = make()
    q_off = np.full(4, 100.0)  # encoders far from zero
    times = stream(50)
    feed(f, TWIST, times, q0=q_off)
    t_reset = times[-1] + pause_ms * MS
    after = stream(50, t0=t_reset)
    q0 = q_off + w * ((t_reset - T0) / S)
    q0[wheels] = 0.0  # restarted from zero
    results = feed(f, TWIST, after, q0=q0)
    assert results[0] == FeedbackPath.ENCODER_RESET and all(r is None for r in results[1:])
    assert f.encoder_resets == len(wheels)
    # the speeds are constant, so the trapezoid is exact: the full distance
    assert_pose(f, closed_form(*TWIST, (after[-1] - T0) / S), 101)


def test_encoder_reset_in_a_gap_is_not_integrated():
    w = KIN.inverse(*TWIST)
    f = make()
    feed(f, TWIST, stream(50), q0=np.full(4, 100.0))
    at = pose_of(f)
    t = T0 + 500 * MS + 2 * S
    assert f.update(sample(t, 0 * w, w), NOW) == FeedbackPath.ENCODER_RESET
    assert pose_of(f) == at and f.encoder_resets == 4
    feed(f, TWIST, stream(10, t0=t))
    assert_pose(f, closed_form(*TWIST, 0.1, *at), 60)


def test_encoder_reset_without_speeds_re_anchors_without_moving():
    w = KIN.inverse(*TWIST)
    f = make()
    feed(f, TWIST, stream(50), velocities=False, q0=np.full(4, 100.0))
    at = pose_of(f)
    q = w * 0.51 + 100.0
    q[2] = 0.0
    assert f.update(sample(T0 + 510 * MS, q, None), NOW) == FeedbackPath.ENCODER_RESET
    assert pose_of(f) == at and f.encoder_resets == 1
    # on from the new positions
    assert f.update(sample(T0 + 520 * MS, q + w * 0.01, None), NOW) is None
    assert_pose(f, closed_form(*TWIST, 0.01, *at), 51)


def test_reset_threshold():
    """Within RESET_SLACK of the speeds' trapezoid: believed; beyond it: a reset."""
    w = np.zeros(4)
    f = make()
    f.update(sample(T0, np.zeros(4), w), NOW)
    q = np.array([0.9, 0.0, 0.0, 0.0]) * RESET_SLACK
    assert f.update(sample(T0 + 10 * MS, q, w), NOW) is None
    q[0] += 1.1 * RESET_SLACK
    assert f.update(sample(T0 + 20 * MS, q, w), NOW) == FeedbackPath.ENCODER_RESET


def test_positions_that_overflow_are_a_reset_not_an_inf():
    w = KIN.inverse(*TWIST)
    f = make()
    feed(f, TWIST, stream(1))
    for k, q in enumerate([[1e308, -1e308, 1e308, -1e308], [-1e308, 1e308, -1e308, 1e308],
                           list(w * 0.04)]):
        assert f.update(sample(T0 + (k + 2) * 10 * MS, q, w), NOW) == \
            FeedbackPath.ENCODER_RESET
    assert all(math.isfinite(v) for v in pose_of(f) + (f.pose.vx, f.slip))
    assert_pose(f, closed_form(*TWIST, 0.04), 4)


# Gaps ------------------------------------------------------------------------------------

def test_gap_with_positions_is_one_arc():
    """Silent for 1 s while the wheels turn: the encoders say how far, on the arc."""
    f = make()
    times = stream(50) + [T0 + 1500 * MS] + stream(50, t0=T0 + 1500 * MS)[1:]
    results = feed(f, TWIST, times)
    assert results[51] == FeedbackPath.FEEDBACK_GAP and f.feedback_gaps == 1
    assert all(r is None for i, r in enumerate(results) if i != 51)
    assert_pose(f, closed_form(*TWIST, 2.0), 101)


def test_gap_with_speeds_only_is_not_integrated():
    f = make()
    feed(f, TWIST, stream(50), positions=False)
    at = pose_of(f)
    t = T0 + 2500 * MS
    results = feed(f, TWIST, stream(50, t0=t), positions=False)
    assert results[0] == FeedbackPath.FEEDBACK_GAP and f.feedback_gaps == 1
    assert_pose(f, closed_form(*TWIST, 0.5, *at), 100)


def test_any_dt_one_interval_equals_many_within_the_timeout():
    one, many = make(timeout_ns=10 * S), make(timeout_ns=10 * S)
    feed(one, TWIST, [T0, T0 + 3 * S])
    feed(many, TWIST, [T0 + 3 * S * i // 997 for i in range(998)])
    assert_pose(many, pose_of(one), 997)
    assert_pose(one, closed_form(*TWIST, 3.0), 1)


# Wrapping encoders -----------------------------------------------------------------------

@pytest.mark.parametrize('velocities', [True, False])
def test_wrapping_encoders(velocities):
    """Angles modulo 2 pi: every wrap interval counted."""
    twist = (1.0, 0.5, 2.0)  # wheel speeds up to 41 rad/s: 0.41 rad per 10 ms
    w = KIN.inverse(*twist)
    f = make(wrap=2 * math.pi)
    for i, t in enumerate(stream(300)):
        q = np.mod(w * (i * 0.01), 2 * math.pi)
        assert f.update(sample(t, q, w if velocities else None), NOW) is None
    assert f.encoder_resets == 0
    assert_pose(f, closed_form(*twist, 3.0), 300, size=3.0)


def test_wrapping_encoder_over_half_a_turn_per_interval_with_speeds():
    """Faster than half a turn an interval: the speeds pick which wrap (25 rad/s, 0.1 s)."""
    twist = (1.25, 0.0, 0.0)
    w = KIN.inverse(*twist)
    f = make(wrap=2 * math.pi)
    for i, t in enumerate(stream(20, dt_ns=100 * MS)):
        assert f.update(sample(t, np.mod(w * (i * 0.1), 2 * math.pi), w), NOW) is None
    assert_pose(f, closed_form(*twist, 2.0), 20, size=3.0)


def test_without_wrap_a_wrapping_encoder_is_a_reset():
    twist = (1.0, 0.0, 0.0)
    w = KIN.inverse(*twist)
    f = make()
    results = [f.update(sample(t, np.mod(w * (i * 0.01), 2 * math.pi), w), NOW)
               for i, t in enumerate(stream(100))]
    assert FeedbackPath.ENCODER_RESET in results
    # each wrap interval is then taken from the speeds: still no jump, the distance kept
    assert_pose(f, closed_form(*twist, 1.0), 100)


# Stamps ahead of our clock ---------------------------------------------------------------

def test_one_sample_from_the_future_is_dropped():
    """A sample stamped far ahead of our clock: dropped, counted; the timeline untouched."""
    w = KIN.inverse(*TWIST)
    f = make()
    now = T0 + 10 * S  # our clock, 10 s after the stream's first stamp
    for t in stream(10):
        assert f.update(sample(t, w * ((t - T0) / S), w), now) is None
    for ahead in [TIMEOUT + 1, 10 * S, 10 ** 6 * S]:  # +0.5 s, +10 s, +1e6 s
        newest, at = f.newest_ns, pose_of(f)
        t = now + ahead
        assert f.update(sample(t, w * ((t - T0) / S), w), now) == FeedbackPath.STAMP_IN_FUTURE
        assert f.newest_ns == newest and pose_of(f) == at and f.clock_offset_ns == 0
        # the next good one: the interval from the last good, no time reset
        t = newest + 10 * MS
        assert f.update(sample(t, w * ((t - T0) / S), w), now) is None
    assert f.time_resets == 0
    assert_pose(f, closed_form(*TWIST, (f.newest_ns - T0) / S), 13)
    # within feedback_timeout ahead is taken (clocks a little apart)
    t = now + TIMEOUT
    assert f.update(sample(t, w * ((t - T0) / S), w), now) in (
        None, FeedbackPath.FEEDBACK_GAP, FeedbackPath.CLOCK_JUMP)


def test_a_feed_whose_clock_is_ahead_is_followed():
    """Two in a row ahead by the same: the feed's clock is ahead of ours; followed, in order."""
    w = KIN.inverse(*TWIST)
    offset = 3600 * S  # the robot computer's clock an hour ahead
    f = make()
    now = 100 * S
    results, stamps = [], []
    for i in range(20):
        now += 10 * MS
        t = now + offset
        results.append(f.update(sample(t, w * (i * 0.01), w), now))
        stamps.append(f.newest_ns)
    assert results[0] == FeedbackPath.STAMP_IN_FUTURE
    assert results[1] == FeedbackPath.CLOCK_AHEAD and all(r is None for r in results[2:])
    assert f.clock_offset_ns == offset
    assert stamps[1:] == sorted(set(stamps[1:])) and stamps[1] == 100 * S + 20 * MS + offset
    assert_pose(f, closed_form(*TWIST, 0.18), 18)  # from the second on, each interval once
    # the feed's clock set right again: in step with ours, taken as a time reset (the
    # one place stamps go back), the offset ended
    for i in range(20, 23):
        now += 10 * MS
        f.update(sample(now, w * (i * 0.01), w), now)
    assert f.clock_offset_ns == 0 and f.time_resets == 1


def test_nothing_is_ahead_of_a_clock_that_has_not_started():
    """Our clock at 0 (sim time before the first /clock): samples are taken as they come."""
    w = KIN.inverse(*TWIST)
    f = make()
    for i in range(5):
        assert f.update(sample(T0 + i * 10 * MS, w * (i * 0.01), w), 0) is None
    assert f.clock_offset_ns == 0 and f.newest_ns == T0 + 40 * MS


def test_samples_ahead_that_disagree_are_each_dropped():
    """Stamps ahead by different amounts (garbage, not a clock): none is followed."""
    w = KIN.inverse(*TWIST)
    f = make()
    now = 100 * S
    for k, ahead in enumerate([10 * S, 20 * S, 11 * S, 10 ** 6 * S, 40 * S]):
        now += 10 * MS
        assert f.update(sample(now + ahead, w * (k * 0.01), w), now) == \
            FeedbackPath.STAMP_IN_FUTURE
    assert f.newest_ns is None and f.clock_offset_ns == 0


@settings(max_examples=examples(200), deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(0, 10 ** 6)), min_size=1, max_size=40))
def test_odom_stamps_never_go_backwards_nor_far_ahead(events):
    """
    Any mix of good samples and samples far ahead: the stamps taken never go back.

    (Back only by a time reset.) None is taken more than feedback_timeout ahead of our
    clock beyond the offset of a feed's clock confirmed ahead (two in a row, consistent).
    """
    w = KIN.inverse(*TWIST)
    f = make()
    now = 100 * S
    last = None
    for i, (ahead, secs) in enumerate(events):
        now += 10 * MS
        t = now + (TIMEOUT + 1 + secs * S if ahead else 0)
        resets = f.time_resets
        f.update(sample(t, w * (i * 0.01), w), now)
        if f.newest_ns != last:  # taken
            # back only by a time reset (the feed's clock set back into step with ours)
            assert last is None or f.newest_ns > last or f.time_resets == resets + 1
            assert f.newest_ns - now <= TIMEOUT + f.clock_offset_ns
            last = f.newest_ns


# Clock jumps -----------------------------------------------------------------------------

def test_a_forward_clock_jump_is_not_an_encoder_reset():
    """The stamps jump 3 h ahead, the wheels turn on as ever: a clock jump, the encoders'."""
    w = KIN.inverse(*TWIST)
    f = make()
    times = stream(50)
    feed(f, TWIST, times)
    jump = 3 * 3600 * S
    after = [t + jump + 10 * MS for t in stream(20, t0=times[-1])]
    q0 = w * ((times[-1] + 10 * MS - T0) / S)  # the wheels turned 10 ms' worth, not 3 h
    results = feed(f, TWIST, after, q0=q0, t_ref=after[0])
    assert results[0] == FeedbackPath.CLOCK_JUMP and all(r is None for r in results[1:])
    assert f.clock_jumps == 1 and f.encoder_resets == 0 and f.feedback_gaps == 0
    assert_pose(f, closed_form(*TWIST, 0.5 + 0.01 + 0.2), 71)


def test_all_encoders_restarting_in_a_gap_is_not_a_clock_jump():
    """A respawned sim after a pause: the encoders from zero fit no short forward interval."""
    w = KIN.inverse(*TWIST)
    f = make()
    feed(f, TWIST, stream(50), q0=np.full(4, 3.0))
    t = T0 + 500 * MS + 2 * S
    assert f.update(sample(t, 0.01 * w, w), NOW) == FeedbackPath.ENCODER_RESET
    assert f.clock_jumps == 0 and f.encoder_resets == 4


# Open loop -------------------------------------------------------------------------------

def test_open_loop_integrates_the_commanded_twist():
    """Open loop: each command moves the pose by the twist held since the one before."""
    f = make()
    twist = (0.3, 0.1, 0.5)
    f.update_open_loop((0.0, 0.0, 0.0), T0)
    for k in range(11):
        f.update_open_loop(twist, T0 + k * 20 * MS)
    x, y, yaw = closed_form(*twist, 10 * 20 * MS * 1e-9)
    assert (f.pose.x, f.pose.y, f.pose.yaw) == pytest.approx((x, y, yaw), abs=16 * EPS * 10)
    assert (f.pose.vx, f.pose.vy, f.pose.wz) == twist
    f.update_open_loop(twist, T0)  # the clock went back: nothing integrated
    assert (f.pose.x, f.pose.y) == pytest.approx((x, y), abs=16 * EPS * 10)
