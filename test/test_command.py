"""
The driver's command path (mecanum_base.core.command), with the time passed in.

Each fault a deterministic test. The wheel speeds are the inverse kinematics (paper eq. 4-7) of the
twist, so they must equal MecanumKinematics.inverse to rounding (a few ulps).
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from lanes import examples
from mecanum_base.core.command import CommandPath
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.limits import TwistLimiter
import numpy as np
import pytest

EPS = np.finfo(float).eps
KIN = MecanumKinematics(0.05, 0.2, 0.15)
MS = 1_000_000  # ns
TIMEOUT_NS = 500 * MS
PERIOD_NS = 20 * MS
T0 = 10 ** 12  # 1000 s: a clock that is well under way


def path(limiter=None, timeout_ns=TIMEOUT_NS, max_wheel_speed=30.0, kin=KIN):
    """Make a command path with the driver's defaults."""
    return CommandPath(kin, limiter or TwistLimiter(), max_wheel_speed, timeout_ns,
                       PERIOD_NS)


def wheels_at(c, now_ns):
    """Update at now_ns; return its wheels (checked to be that update's Commanded)."""
    out = c.update(now_ns)
    assert out.t_ns == now_ns and out.wheels == c.wheels and out.twist == c.commanded
    return out.wheels


def assert_wheels(wheels, twist, kin=KIN):
    """Wheel speeds equal the inverse kinematics of twist, to rounding."""
    expected = kin.inverse(*twist)
    assert len(wheels) == 4 and all(isinstance(w, float) for w in wheels)
    tol = 8 * EPS * max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(wheels, expected, rtol=0, atol=tol)


def test_zeros_until_a_command():
    c = path()
    assert wheels_at(c, T0) == [0.0] * 4
    assert wheels_at(c, T0 + PERIOD_NS) == [0.0] * 4
    assert c.deadline_ns() is None


def test_command_is_the_inverse_kinematics():
    c = path()
    for twist in [(0.3, 0.0, 0.0), (0.0, -0.2, 0.0), (0.0, 0.0, 1.1), (0.2, 0.1, -0.4)]:
        assert c.command(twist, T0) is None
        assert_wheels(wheels_at(c, T0), twist)
    assert c.commanded == (0.2, 0.1, -0.4)


def test_timeout_at_the_deadline_exactly():
    """The command holds until cmd_vel_timeout after it, and not one ns longer."""
    c = path()
    c.command((0.2, 0.1, 0.0), T0)
    assert c.deadline_ns() == T0 + TIMEOUT_NS
    assert_wheels(wheels_at(c, T0 + TIMEOUT_NS - 1), (0.2, 0.1, 0.0))
    assert wheels_at(c, T0 + TIMEOUT_NS) == [0.0] * 4
    # a new command: held again from its own time
    c.command((0.1, 0.0, 0.0), T0 + 2 * TIMEOUT_NS)
    assert_wheels(wheels_at(c, T0 + 2 * TIMEOUT_NS + 1), (0.1, 0.0, 0.0))


def test_timeout_zero_disables():
    c = path(timeout_ns=0)
    c.command((0.2, 0.0, 0.3), T0)
    assert c.deadline_ns() is None
    assert_wheels(wheels_at(c, T0 + 3600 * 10 ** 9), (0.2, 0.0, 0.3))


def test_clock_going_back_zeroes():
    """A clock that went back (a restarted simulation): the command's age is unknown."""
    c = path()
    c.command((0.2, 0.0, 0.0), T0)
    assert wheels_at(c, T0 - 1) == [0.0] * 4


def test_nan_command_ignored_last_good_stays():
    c = path()
    c.command((0.1, 0.0, 0.0), T0)
    for bad in [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)]:
        assert c.command(bad, T0 + MS) == CommandPath.NOT_FINITE
    assert c.last_cmd_ns == T0
    assert_wheels(wheels_at(c, T0 + 2 * MS), (0.1, 0.0, 0.0))


def test_stale_stamped_command_ignored():
    """Stamped longer than cmd_vel_timeout ago: ignored (diff_drive_controller's rule)."""
    c = path()
    assert c.command((0.3, 0.0, 0.0), T0, stamp_ns=T0 - TIMEOUT_NS - 1) == CommandPath.STALE
    assert wheels_at(c, T0) == [0.0] * 4 and c.last_cmd_ns is None
    # just within: taken, and it times out counted from its stamp
    assert c.command((0.3, 0.0, 0.0), T0, stamp_ns=T0 - TIMEOUT_NS + 10 * MS) is None
    assert_wheels(wheels_at(c, T0 + 9 * MS), (0.3, 0.0, 0.0))
    assert wheels_at(c, T0 + 10 * MS) == [0.0] * 4
    # a zero stamp means now
    assert c.command((0.1, 0.0, 0.0), T0 + 20 * MS, stamp_ns=0) is None
    assert c.deadline_ns() == T0 + 20 * MS + TIMEOUT_NS
    # a stamp from a clock ahead of ours: taken as now, not held past the timeout
    assert c.command((0.1, 0.0, 0.0), T0 + 30 * MS, stamp_ns=T0 + 10 ** 9) is None
    assert c.deadline_ns() == T0 + 30 * MS + TIMEOUT_NS


def test_stamps_not_checked_without_timeout():
    c = path(timeout_ns=0)
    assert c.command((0.3, 0.0, 0.0), T0, stamp_ns=1) is None


def test_acceleration_limit_never_takes_more_than_two_periods():
    """After a long silence (a clock jump, a stalled process) one step of two periods only."""
    accel = 1.0
    c = path(TwistLimiter(max_acceleration=(accel, 0.0, 0.0)), timeout_ns=0)
    wheels_at(c, T0)
    c.command((0.5, 0.0, 0.0), T0 + 10 ** 10)  # 10 s later
    wheels_at(c, T0 + 10 ** 10)
    assert c.commanded[0] == pytest.approx(accel * 2 * PERIOD_NS * 1e-9, rel=1e-12)
    # at the command rate, one period's step each
    wheels_at(c, T0 + 10 ** 10 + PERIOD_NS)
    assert c.commanded[0] == pytest.approx(accel * 3 * PERIOD_NS * 1e-9, rel=1e-12)


def test_acceleration_limit_no_step_without_time():
    c = path(TwistLimiter(max_acceleration=(1.0, 0.0, 0.0)))
    wheels_at(c, T0)
    c.command((0.5, 0.0, 0.0), T0)
    assert wheels_at(c, T0) == [0.0] * 4


def test_desaturation_counted_and_direction_kept():
    c = path()
    twist = np.array([2.0, 1.0, 3.0])
    c.command(tuple(twist), T0)
    wheels = wheels_at(c, T0)
    assert max(map(abs, wheels)) == pytest.approx(30.0, rel=4 * EPS) and c.saturations == 1
    moved = KIN.forward(wheels)
    cos = moved @ twist / (np.linalg.norm(moved) * np.linalg.norm(twist))
    assert cos == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(c.commanded, moved, rtol=1e-12)


def test_huge_finite_command_keeps_its_direction():
    c = path()
    c.command((1e308, 1e308, 0.0), T0)
    np.testing.assert_allclose(wheels_at(c, T0), [30.0, 0.0, 30.0, 0.0], atol=1e-12)


def test_final_guard_never_a_nan():
    """A geometry so small that the wheel speeds overflow: zeros, counted, never a NaN."""
    kin = MecanumKinematics(1e-300, 0.2, 0.15)
    c = path(kin=kin)
    c.command((1e50, 0.0, 0.0), T0)
    wheels = wheels_at(c, T0)
    assert all(math.isfinite(w) for w in wheels)
    assert wheels == [0.0] * 4 and c.not_finite == 1 and c.commanded == (0.0, 0.0, 0.0)


@settings(max_examples=examples(300), deadline=None)
@given(st.floats(1e-3, 2.0), st.floats(1e-3, 2.0), st.floats(1e-3, 2.0),
       st.lists(st.floats(-1e308, 1e308), min_size=3, max_size=3), st.floats(1e-3, 1e6))
def test_any_finite_command_finite_and_bounded(r, a, b, v, max_speed):
    c = path(kin=MecanumKinematics(r, a, b), max_wheel_speed=max_speed)
    c.command(tuple(v), T0)
    wheels = wheels_at(c, T0)
    assert all(math.isfinite(w) and abs(w) <= max_speed for w in wheels)


def test_huge_command_gets_the_wheels_of_a_fast_one():
    """1e300 m/s reaches max_wheel_speed on the fastest wheel, as 100 m/s does: same wheels."""
    for direction in [(1.0, 0.0, 0.0), (0.3, -0.7, 0.2), (0.0, 0.0, -1.0), (1.0, 1.0, 1.0)]:
        fast, huge = path(), path()
        fast.command(tuple(100.0 * d for d in direction), T0)
        huge.command(tuple(1e300 * d for d in direction), T0)
        expected = wheels_at(fast, T0)
        got = wheels_at(huge, T0)
        assert max(map(abs, got)) == pytest.approx(30.0, rel=4 * EPS)
        np.testing.assert_allclose(got, expected, rtol=0, atol=30.0 * 8 * EPS)
        assert huge.saturations == 1


@settings(max_examples=examples(200), deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
    lambda v: max(map(abs, v)) > 1e-3), st.floats(4.0, 308.0))
def test_any_command_beyond_the_wheels_reaches_max_wheel_speed(direction, exponent):
    """From 1e4 to 1e308 m/s (> 10 m/s on an axis): the fastest wheel at max_wheel_speed."""
    c = path()
    c.command(tuple(d * 10.0 ** exponent for d in direction), T0)
    wheels = wheels_at(c, T0)
    assert max(map(abs, wheels)) == pytest.approx(30.0, rel=4 * EPS)
    moved = KIN.forward(wheels)
    cos = moved @ direction / (np.linalg.norm(moved) * np.linalg.norm(direction))
    assert cos == pytest.approx(1.0, abs=1e-9)


# The stream's schedule ---------------------------------------------------------------------

def test_tick_a_period_after_the_last_command():
    """The stream: a tick is due a period after the last wheel command, not just after one."""
    c = path()
    assert c.tick(T0) is not None  # the first ever
    assert c.next_tick_ns() == T0 + PERIOD_NS
    c.command((0.2, 0.0, 0.0), T0 + 15 * MS)
    assert_wheels(wheels_at(c, T0 + 15 * MS), (0.2, 0.0, 0.0))  # sent on arrival
    # a timer event armed before the command, 5 ms after it: a duplicate, nothing due
    assert c.tick(T0 + PERIOD_NS) is None
    assert c.next_tick_ns() == T0 + 15 * MS + PERIOD_NS
    out = c.tick(T0 + 15 * MS + PERIOD_NS)
    assert out is not None and out.t_ns == T0 + 15 * MS + PERIOD_NS
    assert_wheels(out.wheels, (0.2, 0.0, 0.0))
    # ticks after ticks are never held back (a storm of period changes, a timer called
    # late and then on time: each call is a tick)
    last = T0 + 15 * MS + PERIOD_NS
    c.configure(KIN, TwistLimiter(), 30.0, TIMEOUT_NS, 2 * PERIOD_NS)
    assert c.tick(last + 1) is not None


def test_tick_gives_the_timeouts_zero_at_the_deadline():
    """The deadline's zero: at the deadline, even between two stream ticks; once."""
    c = path(timeout_ns=TIMEOUT_NS + 10 * MS)
    c.command((0.2, 0.0, 0.0), T0)
    wheels_at(c, T0)
    t = T0
    while t + PERIOD_NS < c.deadline_ns():
        t += PERIOD_NS
        assert_wheels(c.tick(t).wheels, (0.2, 0.0, 0.0))
    late = c.deadline_ns()
    assert t < late < t + PERIOD_NS  # between two ticks
    assert c.timeout(late - 1) is None
    out = c.timeout(late)
    assert out is not None and out.wheels == [0.0] * 4 and not c.moving
    assert c.timeout(late) is None  # and once only
    assert c.tick(late) is None  # a stream tick queued before it: a duplicate
    assert c.tick(late + PERIOD_NS).wheels == [0.0] * 4  # the stream goes on: zeros


def test_tick_when_the_clock_goes_back():
    c = path()
    c.command((0.2, 0.0, 0.0), T0)
    wheels_at(c, T0)
    assert c.tick(T0 - 1).wheels == [0.0] * 4


# On a stepped clock (use_sim_time): poll at each /clock --------------------------------------

def test_poll_ticks_on_the_grid_of_periods():
    """The first poll ticks; then one tick per period of the clock, none between, none twice."""
    c = path(timeout_ns=0)
    assert c.poll(T0) is not None
    assert c.poll(T0) is None  # the same step heard again
    assert c.poll(T0 + PERIOD_NS - 1) is None
    assert c.poll(T0 + PERIOD_NS).t_ns == T0 + PERIOD_NS
    # a step over several periods: one tick, and the grid kept (a timer of that clock)
    assert c.poll(T0 + 3 * PERIOD_NS + PERIOD_NS // 2) is not None
    assert c.poll(T0 + 4 * PERIOD_NS - 1) is None
    assert c.poll(T0 + 4 * PERIOD_NS) is not None


def test_poll_defer_tick_moves_the_grid():
    """A command sent on arrival: the stream's next tick a period after it."""
    c = path(timeout_ns=0)
    c.poll(T0)
    c.command((0.2, 0.0, 0.0), T0 + 5 * MS)
    wheels_at(c, T0 + 5 * MS)
    c.defer_tick(T0 + 5 * MS)
    assert c.poll(T0 + PERIOD_NS) is None
    out = c.poll(T0 + 5 * MS + PERIOD_NS)
    assert out is not None
    assert_wheels(out.wheels, (0.2, 0.0, 0.0))


def test_poll_gives_the_timeouts_zero_at_the_deadline_once():
    """The deadline between two ticks: its zero at the first step at or past it, once."""
    c = path(timeout_ns=TIMEOUT_NS + 10 * MS)
    c.command((0.2, 0.0, 0.0), T0)
    wheels_at(c, T0)
    c.defer_tick(T0)
    t = T0
    while t + PERIOD_NS < c.deadline_ns():
        t += PERIOD_NS
        assert_wheels(c.poll(t).wheels, (0.2, 0.0, 0.0))
    late = c.deadline_ns()
    assert c.poll(late - 1) is None
    out = c.poll(late)
    assert out.wheels == [0.0] * 4 and not c.moving
    assert c.poll(late) is None
    assert c.poll(t + PERIOD_NS).wheels == [0.0] * 4  # the stream's tick on its grid: zero


def test_poll_when_the_clock_goes_back():
    """A clock that went back (a restarted simulation): a tick at once, the age unknown: zero."""
    c = path()
    c.command((0.2, 0.0, 0.0), T0)
    wheels_at(c, T0)
    c.defer_tick(T0)
    assert c.poll(T0 - 50 * 10 ** 9).wheels == [0.0] * 4
    assert c.poll(T0 - 50 * 10 ** 9) is None


@settings(max_examples=examples(200), deadline=None)
@given(st.lists(st.integers(0, 3 * PERIOD_NS), min_size=1, max_size=60))
def test_poll_ticks_as_a_timer_of_the_clock(steps):
    """
    Tick at the steps that reach a new point of the grid, as a timer of that clock fires.

    Polled at every step of a clock moving forward by any amounts, the stream ticks exactly
    at the steps that reach a new point of T0 + k period (the first poll's time and every
    period after it).
    """
    c = path(timeout_ns=0)
    assert c.poll(T0) is not None
    t, grid_done = T0, 0
    for dt in steps:
        t += dt
        reached = (t - T0) // PERIOD_NS
        out = c.poll(t)
        assert (out is not None) == (reached > grid_done), (t, reached, grid_done)
        grid_done = reached


def test_configure_keeps_the_command_and_the_schedule():
    """New parameters apply from the next update; the last command and its time stay."""
    c = path()
    c.command((0.2, 0.1, 0.0), T0)
    wheels_at(c, T0)
    kin = MecanumKinematics(0.1, 0.2, 0.15)
    c.configure(kin, TwistLimiter(), 30.0, 2 * TIMEOUT_NS, 2 * PERIOD_NS)
    assert c.last_cmd_ns == T0 and c.deadline_ns() == T0 + 2 * TIMEOUT_NS
    assert c.next_tick_ns() == T0 + 2 * PERIOD_NS
    assert_wheels(c.tick(T0 + 2 * PERIOD_NS).wheels, (0.2, 0.1, 0.0), kin)


def test_halt_stops_past_the_acceleration_limit():
    """A stop the limiter cannot ramp (no time passes): zero at once, the command forgotten."""
    c = path(TwistLimiter(max_acceleration=(1.0, 1.0, 1.0)), timeout_ns=0)
    c.command((0.5, 0.0, 0.0), T0)
    for k in range(100):
        wheels_at(c, T0 + k * PERIOD_NS)
    assert c.moving
    out = c.halt(T0 + 100 * PERIOD_NS)
    assert out.wheels == [0.0] * 4 and out.twist == (0.0, 0.0, 0.0) and not c.moving
    assert c.last_cmd_ns is None
    assert wheels_at(c, T0 + 101 * PERIOD_NS) == [0.0] * 4  # no command held
