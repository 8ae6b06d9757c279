"""
The watchdog on the ROS clock (mecanum_base.core.clock_watch), with both clocks passed in.

The driver calls it every WATCH_PERIOD_NS of steady time; these tests do the same with
invented clocks, so each case (no /clock at all, a /clock that stops, one that runs fast,
slow or jumps) is deterministic.
"""

from hypothesis import given, settings
from hypothesis import strategies as st
from lanes import examples
from mecanum_base.core.clock_watch import ClockWatch, WAIT_WARN_NS, WATCH_PERIOD_NS
import pytest

MS = 1_000_000
TIMEOUT = 500 * MS  # cmd_vel_timeout
STEP = WATCH_PERIOD_NS
STOPPED = 7_000 * MS  # a clock that ran to 7 s, then stopped


def run(watch, ros_of, steady_from, steady_to, command_at=()):
    """Call the watch every STEP of steady time; returns {steady_ns: (stopped, expired)}."""
    out = {}
    t = steady_from
    while t <= steady_to:
        if t in command_at:
            watch.command(t)
        stopped = watch.update(ros_of(t), t)
        out[t] = (stopped, watch.expired(t))
        t += STEP
    return out


def first(out, what):
    """First steady time at which what(stopped, expired) holds, or None."""
    return next((t for t in sorted(out) if what(*out[t])), None)


def changes(out):
    """List the steady times at which stopped changed, and to what."""
    times = sorted(out)
    return [(t, out[t][0]) for a, t in zip(times, times[1:]) if out[a][0] != out[t][0]]


def test_no_clock_yet_is_a_wait_not_a_stop():
    """use_sim_time before the first /clock: ROS time 0 all along, waiting, never stopped."""
    w = ClockWatch(TIMEOUT)
    end = WAIT_WARN_NS + 1000 * MS
    out = run(w, lambda t: 0, 0, end, command_at={10 * STEP})
    assert not any(s or e for s, e in out.values()) and w.stops == 0
    assert w.waiting and w.waited_for(end) == pytest.approx(end * 1e-9)
    assert not w.wait_long(WAIT_WARN_NS) and w.wait_long(WAIT_WARN_NS + 1)
    w.update(STEP, end + STEP)  # the first /clock
    assert not w.waiting and w.waited_for(end + STEP) == 0.0 and not w.wait_long(end + STEP)
    # and from then on a clock like any other: it stops a timeout after its last tick
    assert not w.update(STEP, end + STEP + TIMEOUT)
    assert w.update(STEP, end + 2 * STEP + TIMEOUT) and w.stops == 1


def test_a_clock_that_stopped_times_the_command_out_on_the_wall():
    """The sim died: the ROS time stands still; one command, its zero on time."""
    w = ClockWatch(TIMEOUT)
    t_cmd = 10 * STEP
    out = run(w, lambda t: STOPPED, 0, 3000 * MS, command_at={t_cmd})
    stopped = first(out, lambda s, e: s)
    assert stopped == TIMEOUT + STEP and w.stops == 1  # the first call past the timeout
    # expired a timeout of steady time after the command, at the first watch call past it
    expired = first(out, lambda s, e: e)
    assert t_cmd + TIMEOUT < expired <= t_cmd + TIMEOUT + STEP
    assert 2 * WATCH_PERIOD_NS < 100 * MS  # so the zero is within cmd_vel_timeout + 0.1 s


def test_a_clock_that_stops_is_found_stopped_a_timeout_later():
    w = ClockWatch(TIMEOUT)
    stop_at = 1000 * MS

    def ros(t):
        return 5_000 * MS + min(t, stop_at)  # runs at real time, then stands still

    out = run(w, ros, 0, 3000 * MS, command_at={900 * MS})
    stopped = first(out, lambda s, e: s)
    assert stop_at + TIMEOUT < stopped <= stop_at + TIMEOUT + STEP
    expired = first(out, lambda s, e: e)
    assert expired == stopped  # the command (at 0.9 s) is older than the timeout by then
    assert not any(e for t, (s, e) in out.items() if t <= stop_at + TIMEOUT)


def test_it_recovers_when_the_clock_moves_again():
    w = ClockWatch(TIMEOUT)

    def ros(t):
        return t if t < 1000 * MS or t >= 2500 * MS else 1000 * MS

    out = run(w, ros, 0, 4000 * MS)
    assert changes(out) == [(1500 * MS + STEP, True), (2500 * MS, False)]
    assert not w.stopped(4000 * MS) and not w.expired(4000 * MS) and w.stops == 1


@settings(max_examples=examples(100), deadline=None)
@given(st.floats(0.01, 1000.0), st.integers(0, 10 ** 12))
def test_a_moving_clock_is_never_stopped_whatever_its_pace(factor, start):
    """Faster than real time (or slower, down to 1 %): a clock that moves is not stopped."""
    w = ClockWatch(TIMEOUT)
    out = run(w, lambda t: start + int(t * factor), 0, 5000 * MS, command_at={0})
    assert not any(s or e for s, e in out.values()) and w.stops == 0


def test_a_clock_that_jumps_has_moved():
    """Back (a restarted simulation) or forward (3 h): moved, not stopped."""
    w = ClockWatch(TIMEOUT)
    w.update(100 * MS, 0)
    assert not w.update(50 * MS, 400 * MS)  # back
    assert not w.update(50 * MS + 3 * 3600 * 10 ** 9, 800 * MS)  # forward
    assert w.stalled_for(1200 * MS) == pytest.approx(0.4)


def test_a_command_under_a_stopped_clock_holds_a_timeout_of_wall_time():
    """The clock stopped long ago: a new command moves the wheels for cmd_vel_timeout."""
    w = ClockWatch(TIMEOUT)
    run(w, lambda t: STOPPED, 0, 2000 * MS)
    assert w.stopped(2000 * MS) and w.expired(2000 * MS)
    w.command(2000 * MS)
    assert not w.expired(2000 * MS + TIMEOUT)
    assert w.expired(2000 * MS + TIMEOUT + 1)


def test_without_a_timeout_nothing_stops():
    """cmd_vel_timeout 0 (off): a command holds for ever, the clock is never stopped."""
    w = ClockWatch(0)
    out = run(w, lambda t: STOPPED, 0, 3000 * MS, command_at={0})
    assert not any(s or e for s, e in out.values())


def test_configure_keeps_the_state():
    w = ClockWatch(TIMEOUT)
    run(w, lambda t: STOPPED, 0, 1000 * MS)
    assert w.stopped(1000 * MS)
    w.configure(2 * TIMEOUT)
    assert w.timeout_ns == 2 * TIMEOUT and w.stops == 1
    assert not w.stopped(1000 * MS) and w.stopped(1000 * MS + STEP)
