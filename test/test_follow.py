"""
The follower's pure core (follow.py): the schedule's bounds, its convergence, the tracking law.

The closed forms: a straight line under traction alone is a triangle of speed at the
traction polytope's forward bound; a diagonal's top speed is the wheels' r w_max / sqrt2,
a spin's r w_max / k; a right angle is taken at a speed that goes to zero with the
resolution.
"""

import math

from hypothesis import given, settings, strategies as st
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import Odometry
from mecanum_base.follow.follower import (ACCELERATION, Bounds, clean, Follower, PathError, plan,
                                          Pose, retime, TRACTION, WHEEL_SPEED)
from mecanum_base.follow.traction import GRAVITY, Traction
import numpy as np
import pytest

R, A, B, W = 0.05, 0.2, 0.15, 30.0
K = A + B
KIN = MecanumKinematics(R, A, B)
COM = (0.0, 0.0, 0.1)


def _traction(mu=0.3, margin=0.8, com=COM):
    return Traction(A, B, 10.0, 0.35, com, mu, margin)


def _bounds(traction=True, **kw):
    return Bounds(KIN, W, traction=_traction() if traction is True else traction, **kw)


def lemniscate(n, width=2.0, height=1.0, yaw=None):
    """Make Gerono's lemniscate, width x height, n segments; yaw 0 or along the tangent."""
    t = np.linspace(0.0, 2.0 * math.pi, n + 1)
    x, y = 0.5 * width * np.sin(t), 0.5 * height * np.sin(2.0 * t)
    heading = np.zeros_like(t) if yaw is None else np.arctan2(
        height * np.cos(2.0 * t), 0.5 * width * np.cos(t))
    return np.column_stack([x, y, heading])


# Closed forms ------------------------------------------------------------------------------

def test_a_straight_line_under_traction_is_a_triangle_at_the_forward_bound():
    length = 0.5
    s = plan([[0, 0, 0], [length, 0, 0]], _bounds(), 0.005)
    a = 0.8 * 0.3 * GRAVITY / (math.sqrt(2) + 0.3 * 0.1 / B)  # traction.py, forward, margin
    assert s.duration == pytest.approx(2.0 * math.sqrt(length / a), rel=1e-9)
    assert s.top_speed == pytest.approx(math.sqrt(a * length), rel=1e-9)
    assert set(s.bound) == {TRACTION}


def test_top_speeds_are_the_wheels_on_a_diagonal_and_in_a_spin():
    free = Bounds(KIN, W)  # no traction bound: the speed jumps, the wheels limit it
    diagonal = plan([[0, 0, 0], [1.0, 1.0, 0]], free, 0.01)
    assert diagonal.top_speed == pytest.approx(R * W / math.sqrt(2), rel=1e-9)
    # the jump to full speed takes one interval ds each end, at half the speed on average
    ds = math.sqrt(2) / math.ceil(math.sqrt(2) / 0.01)
    assert diagonal.duration == pytest.approx((math.sqrt(2) + 2 * ds) / (R * W / math.sqrt(2)),
                                              rel=1e-9)
    forward = plan([[0, 0, 0], [1.0, 0, 0]], free, 0.01)
    assert forward.top_speed == pytest.approx(R * W, rel=1e-9)
    spin = plan([[0, 0, 0], [0, 0, math.pi]], free, 0.01)
    ds = K * math.pi / math.ceil(K * math.pi / 0.01)
    assert spin.duration == pytest.approx((K * math.pi + 2 * ds) / (R * W), rel=1e-9)
    assert spin.length == pytest.approx(K * math.pi)
    assert set(diagonal.bound) == {WHEEL_SPEED}
    limited = plan([[0, 0, 0], [1.0, 0, 0]], Bounds(KIN, W, max_velocity=(0.5, 0.0, 0.0)),
                   0.01)
    assert limited.top_speed == pytest.approx(0.5, rel=1e-9)


def test_a_right_angle_is_taken_at_a_speed_that_goes_to_zero_with_the_resolution():
    corner = [[0, 0, 0], [1, 0, 0], [1, 1, 0]]
    speeds = []
    for res in (0.04, 0.01, 0.0025):
        s = plan(corner, _bounds(), res)
        i = int(np.argmin(np.abs(s.s - 1.0)))
        speeds.append(s.v0[i])
    # the turn within one resolution: centripetal a = v^2 (pi/2) / res, so v ~ sqrt(res)
    assert speeds[0] > speeds[1] > speeds[2]
    assert speeds[1] / speeds[0] == pytest.approx(0.5, rel=0.2)
    assert speeds[2] / speeds[1] == pytest.approx(0.5, rel=0.2)


def test_the_schedule_converges_with_the_resolution():
    # the figure-eight sampled finer than the resolution: the planned time settles, to
    # 0.1 % from 4 cm down to 2.5 mm
    times = [plan(lemniscate(2 * int(6.1 / res)), _bounds(), res).duration
             for res in (0.04, 0.02, 0.01, 0.005, 0.0025)]
    assert np.max(np.abs(np.array(times) / times[-1] - 1.0)) < 1e-3
    # the corner path converges too (to the stop at each corner, as sqrt(res))
    square = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]]
    sq = [plan(square, _bounds(), res).duration for res in (0.02, 0.01, 0.005, 0.0025)]
    d = np.abs(np.diff(sq))
    assert np.all(d[1:] < d[:-1]) and d[-1] / sq[-1] < 5e-3


# Every bound holds ---------------------------------------------------------------------------

def _check(schedule, bounds, tol=1e-6):
    """At every node and interval: wheels, body limits and traction within their bounds."""
    t = schedule.t
    assert np.all(np.diff(t) > 0) and t[0] == 0.0
    assert schedule.v0[0] == 0.0
    end_speed = schedule.v0[-1] + schedule.acc[-1] * (t[-1] - t[-2])
    assert abs(end_speed) <= 1e-6
    ts = np.concatenate([t[:-1] + 1e-12, t[1:] - 1e-12])  # the nodes, where bounds are set
    refs = [schedule.at(x) for x in ts]
    for ref in refs:
        c, s = math.cos(ref.yaw), math.sin(ref.yaw)
        v = (c * ref.vx + s * ref.vy, -s * ref.vx + c * ref.vy, ref.wz)
        assert np.max(np.abs(KIN.inverse(*v))) <= bounds.max_wheel_speed * (1 + tol) + 1e-9
        for lim, vk in zip(bounds.max_velocity, v):
            assert lim == 0.0 or abs(vk) <= lim * (1 + tol) + 1e-9


@settings(deadline=None, max_examples=30)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-3, 3)),
                min_size=2, max_size=6),
       st.floats(0.1, 1.0), st.one_of(st.just(0.0), st.floats(0.01, 1.0)),
       st.one_of(st.just(0.0), st.floats(0.01, 3.0)))  # 0 is off
def test_schedules_keep_every_bound(points, mu, vmax, amax):
    pts, _, _ = clean(points)
    if len(pts) < 2:
        return
    bounds = Bounds(KIN, W, (vmax, vmax, 0.0), (amax, amax, 0.0), _traction(mu))
    s = plan(pts, bounds, 0.02)
    _check(s, bounds)
    # the accelerations: each interval's (u, x) inside the rows at its start
    from mecanum_base.follow.follower import _Grid, _rows
    grid = _Grid(pts, K, 0.02)
    x_vel, _, Am, Bm, Cm, _ = _rows(grid, bounds)
    x = s.v0 ** 2
    assert np.all(x <= x_vel[:-1] * (1 + 1e-9) + 1e-12)
    used = Am[:-1] * s.acc[:, None] + Bm[:-1] * x[:, None]
    assert np.all(used <= Cm[:-1] * (1 + 1e-6) + 1e-9)


def test_the_lemniscate_keeps_traction_between_the_nodes():
    # finite differences of the reference's body twist, against the polytope (margin 0.8):
    # inside the full polytope, and the schedule uses it (traction is the main bound)
    s = plan(lemniscate(800), _bounds(), 0.01)
    full = _traction(margin=1.0)
    ts = np.linspace(0.0, s.duration, 6000)
    refs = [s.at(t) for t in ts]
    dt = ts[1] - ts[0]
    worst = 0.0
    for r0, r1 in zip(refs[:-1], refs[1:]):
        ax, ay = (r1.vx - r0.vx) / dt, (r1.vy - r0.vy) / dt   # world = body: yaw 0
        alpha = (r1.wz - r0.wz) / dt
        worst = max(worst, 1.0 / full.scale((ax, ay, alpha)) if (ax or ay or alpha) else 0)
    assert 0.7 < worst < 0.9  # margin 0.8 (finite differences of a piecewise profile)
    assert s.main_bound() == TRACTION


def test_acceleration_limits_are_bounds_of_their_own():
    s = plan([[0, 0, 0], [1.0, 0, 0]], Bounds(KIN, W, max_acceleration=(0.5, 0, 0)), 0.01)
    assert s.duration == pytest.approx(2 * math.sqrt(1.0 / 0.5), rel=1e-9)
    assert set(s.bound) == {ACCELERATION}


# Timed paths and bad paths ---------------------------------------------------------------

def test_a_feasible_timed_path_keeps_its_timing_an_infeasible_one_is_slowed():
    pts = [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0]]
    stamps = [int(1e9 * t) for t in (10.0, 11.0, 12.0, 13.0)]
    s = retime(pts, stamps, _bounds(), 0.01)
    assert s.slowed == 1.0 and s.duration == pytest.approx(3.0)
    assert s.at(1.5).x == pytest.approx(0.15)
    fast = [int(1e9 * t) for t in (10.0, 10.01, 10.02, 10.03)]  # 10 m/s: past the wheels
    s = retime(pts, fast, _bounds(), 0.01)
    assert s.slowed > 1.0
    assert s.top_speed <= R * W * (1 + 1e-9)


def test_clean_refuses_nan_drops_repeats_and_reads_stamps():
    with pytest.raises(PathError) as e:
        clean([[0, 0, 0], [math.nan, 0, 0]])
    assert e.value.kind == 'not_finite'
    pts, stamps, notes = clean([[0, 0, 0], [0, 0, 0], [1, 0, 0]], [1, 2, 3])
    assert len(pts) == 2 and [k for k, _ in notes] == ['repeated_poses']
    assert list(stamps) == [1, 3]
    _, stamps, notes = clean([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [5, 3, 9])
    assert stamps is None and [k for k, _ in notes] == ['stamps_not_increasing']
    _, stamps, notes = clean([[0, 0, 0], [1, 0, 0]], [0, 0])
    assert stamps is None and notes == []


# The tracking law --------------------------------------------------------------------------

class Base:
    """A kinematic base: it moves with the commanded twist, a lag of one command late."""

    def __init__(self, x=0.0, y=0.0, yaw=0.0):
        self.pose = Odometry()
        self.pose.x, self.pose.y, self.pose.yaw = x, y, yaw
        self.twist = (0.0, 0.0, 0.0)

    def step(self, twist, dt):
        self.pose.integrate(*(v * dt for v in self.twist))
        self.twist = twist


def _run(schedule, follower, base, seconds, dt=0.02, start_ns=1_000_000_000):
    follower.start(schedule, start_ns)
    now, out = start_ns, []
    for _ in range(int(seconds / dt)):
        p = base.pose
        cmd = follower.update(Pose(p.x, p.y, p.yaw, now), now)
        assert all(map(math.isfinite, cmd.twist))
        out.append(cmd)
        base.step(cmd.twist, dt)
        now += int(dt * 1e9)
    return out


def test_the_follower_tracks_holds_and_finishes():
    s = plan(lemniscate(800), _bounds(), 0.01)
    f = Follower(4.0, 4.0, (0.005, 0.01), 0.5)
    base = Base()
    out = _run(s, f, base, s.duration + 3.0)
    states = [c.state for c in out]
    assert states[0] == 'following' and states[-1] == 'done'
    assert max(abs(c.cross_track) for c in out) < 0.01  # one command's lag, fed back
    assert out[-1].twist == (0.0, 0.0, 0.0)
    assert math.hypot(base.pose.x, base.pose.y) <= 0.005 + 1e-3


def test_the_follower_starts_from_where_the_base_is_and_turns_to_the_goal_heading():
    start = (0.3, -0.2, 1.0)
    s = plan([start, [0.0, 0.0, -0.5]], _bounds(), 0.01)  # a go-to from the base's pose
    f = Follower(4.0, 4.0, (0.002, 0.005), 0.5)
    base = Base(*start)
    out = _run(s, f, base, s.duration + 3.0)
    assert out[-1].state == 'done'
    assert abs(base.pose.yaw + 0.5) <= 0.006 and math.hypot(base.pose.x, base.pose.y) < 0.003


def test_a_silent_pose_source_stops_with_its_reason():
    s = plan([[0, 0, 0], [1.0, 0, 0]], _bounds(), 0.01)
    f = Follower(4.0, 4.0, (0.005, 0.01), 0.5)
    f.start(s, 0)
    assert f.update(Pose(0.0, 0.0, 0.0, 0), 100_000_000).state == 'following'
    cmd = f.update(Pose(0.0, 0.0, 0.0, 0), 600_000_001)
    assert cmd.state == 'stopped' and cmd.reason == 'pose_timeout' and cmd.twist == (0, 0, 0)
    assert f.update(None, 700_000_000).twist == (0.0, 0.0, 0.0)
    assert Follower(4.0, 4.0, (0.005, 0.01), 0.5).update(None, 0).state == 'idle'


def test_the_smoothed_reference_starts_and_ends_at_rest_and_keeps_traction():
    s = plan(lemniscate(800), _bounds(), 0.01)
    w = 0.4
    f = Follower(4.0, 4.0, (0.005, 0.01), 0.5, smoothing=w)
    f.start(s, 0)
    start, end = f.reference(-0.5 * w), f.reference(s.duration + 0.5 * w)
    assert (start.vx, start.vy, start.wz) == (0.0, 0.0, 0.0)
    assert (end.vx, end.vy, end.wz) == (0.0, 0.0, 0.0)
    assert (end.x, end.y) == pytest.approx(tuple(s.q[-1, :2]), abs=1e-12)
    # a mean of accelerations inside the (convex) polytope is inside it: the finite
    # differences of the smoothed twist stay within the margin's polytope, up to the
    # midpoint rule's error
    margined = _traction()
    ts = np.linspace(-0.5 * w, s.duration + 0.5 * w, 3000)
    refs = [f.reference(t) for t in ts]
    dt = ts[1] - ts[0]
    worst = max(1.0 / margined.scale(((b.vx - a.vx) / dt, (b.vy - a.vy) / dt, 0.0))
                for a, b in zip(refs[:-1], refs[1:]) if (b.vx, b.vy) != (a.vx, a.vy))
    assert worst < 1.05
    # it stays near the path: a mean of the points of an arc lies inside its chord, at most
    # the sagitta L^2 / (8 R) off, L <= top speed x w, R >= 1 m (the tips)
    from mecanum_base.tools.follow_demo import cross_track
    dense = lemniscate(8000)[:, :2]
    off = cross_track([(r.x, r.y) for r in refs], dense)
    assert np.max(off) <= (s.top_speed * w) ** 2 / (8 * 1.0)


def test_the_pose_is_predicted_over_its_age_and_the_latency():
    s = plan([[0, 0, 0], [1.0, 0, 0]], _bounds(), 0.01)
    f = Follower(1.0, 1.0, (0.005, 0.01), 0.5, latency=0.05)
    f.start(s, 0)
    # measured 0.05 s ago moving at 1 m/s along x: predicted 0.1 m on, at the reference
    # of 0.05 s from now
    now = 500_000_000
    cmd = f.update(Pose(0.0, 0.0, 0.0, now, 1.0, 0.0, 0.0, now - 50_000_000), now)
    ref = s.at(0.55)
    assert cmd.twist[0] == pytest.approx(ref.vx + (ref.x - 0.1), rel=1e-9)
    # a stamp from another clock (older than 0.1 s) is not trusted: only the latency
    cmd = f.update(Pose(0.0, 0.0, 0.0, now, 1.0, 0.0, 0.0, now - 10_000_000_000), now)
    assert cmd.twist[0] == pytest.approx(ref.vx + (ref.x - 0.05), rel=1e-9)


def test_the_command_changes_no_faster_than_the_floor_allows():
    # a base found 0.5 m off the path: the feedback asks for a jump, the command ramps at
    # most at the unmargined traction bound
    traction = _traction()
    s = plan([[0, 0, 0], [1.0, 0, 0]], _bounds(), 0.01)
    f = Follower(4.0, 4.0, (0.005, 0.01), 0.5, traction=traction)
    f.start(s, 0)
    dt_ns = 10_000_000
    last, used = (0.0, 0.0, 0.0), []
    for k in range(1, 30):
        cmd = f.update(Pose(0.0, -0.5, 0.0, k * dt_ns), k * dt_ns)
        q = [(a - b) / 0.01 for a, b in zip(cmd.twist, last)]
        assert traction.scale(q) / traction.margin >= 1.0 - 1e-9
        last = cmd.twist
        used.append(traction.margin / traction.scale(q))
    # and it does go there, at that bound
    assert max(used) == pytest.approx(1.0, rel=1e-9) and last[1] > 0.3
