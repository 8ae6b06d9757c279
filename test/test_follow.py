"""
The follower's pure core: the path (path.py), the schedule (timing.py), the tracking law.

The closed forms: a straight line under traction alone is a triangle of speed at the
traction polytope's forward bound; a diagonal's top speed is the wheels' r w_max / sqrt2,
a spin's r w_max / k; a polygon is driven rest to rest from corner to corner
(corner_tolerance 0), faster when its corners are blended, never further from its
vertices than that. The cases of the world that is not the plan are in
test_follow_cases.py.
"""

import math

from hypothesis import given, settings, strategies as st
from lanes import examples
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import Odometry
from mecanum_base.follow.follower import Follower, Pose, Settings
from mecanum_base.follow.path import clean, Grid, PathError
from mecanum_base.follow.timing import (ACCELERATION, Bounds, plan, retime, rows, TRACTION,
                                        WHEEL_SPEED)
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


@pytest.mark.parametrize('points', [
    [[0, 0, 0], [0.005, 0, 0]],                                   # shorter than the resolution
    [[0, 0, 0], [0.3, 0, 0], [0.3, 0.005, 0], [0.6, 0.005, 0]],   # a jog between two corners
    [[0, 0, 0], [0, 0, 0.03125], [0, 0, -1.0]],                   # a spin that reverses
])
def test_a_segment_shorter_than_the_resolution_between_rests_is_driven(points):
    # each segment from rest to rest, in a time of the order of the triangle at the forward
    # traction bound (it was 1e298 s: one interval with both ends at rest); a straight one
    # exactly that triangle, as a longer line is
    s = plan(points, _bounds(), 0.02)
    _check(s, _bounds())
    q = np.array(points, dtype=float)
    length = np.linalg.norm(np.diff(q, axis=0) * (1.0, 1.0, K), axis=1)
    forward = 0.8 * 0.3 * GRAVITY / (math.sqrt(2) + 0.3 * 0.1 / B)
    triangles = [2.0 * math.sqrt(d / forward) for d in length]
    if len(points) == 2:
        assert s.duration == pytest.approx(triangles[0], rel=1e-9)
    assert s.duration < 3.0 * sum(triangles)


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


def polygon(n, side):
    """Make a closed regular polygon of n sides from the origin, heading 0: (n + 1, 3)."""
    ang = np.arange(n + 1) * 2.0 * math.pi / n
    r = 0.5 * side / math.sin(math.pi / n)
    return np.column_stack([r * np.cos(ang) - r, r * np.sin(ang), np.zeros(n + 1)])


@pytest.mark.parametrize('n', [3, 4, 6])
def test_a_polygon_is_driven_rest_to_rest_from_corner_to_corner(n):
    # corner_tolerance 0: through each vertex at rest, so the planned time is the sum of
    # the sides driven alone (issue 21: the hexagon was planned faster than that, 7.87 s
    # against 8.01 s, driven through its corners at 0.1 m/s, and slid)
    pts = polygon(n, 0.75)
    s = plan(pts, _bounds(), 0.01)
    sides = sum(plan(pts[i:i + 2], _bounds(), 0.01).duration for i in range(n))
    assert s.duration == pytest.approx(sides, rel=1e-9)
    vertex = [int(np.argmin(np.abs(s.s - 0.75 * i))) for i in range(1, n)]
    assert np.all(s.v0[vertex] == 0.0)


@pytest.mark.parametrize('tolerance', [0.01, 0.05])
def test_blended_corners_are_faster_and_stay_within_the_tolerance(tolerance):
    pts = polygon(6, 0.75)
    stop = plan(pts, _bounds(), 0.01)
    s = plan(pts, _bounds(), 0.01, corner_tolerance=tolerance)
    assert s.duration < stop.duration
    from mecanum_base.tools.follow_demo import cross_track
    off = cross_track(s.q[:, :2], pts[:, :2])
    assert np.max(off) <= tolerance * (1 + 1e-9)
    # it still keeps every bound
    _check(s, _bounds())


def test_samples_of_a_curve_are_no_corners_a_polyline_s_vertices_are():
    fine = lemniscate(800)  # 7.6 mm apart: finer than the resolution, a curve
    assert not Grid(fine, K, 0.01).stop.any()
    assert Grid(polygon(4, 1.0), K, 0.01).stop.sum() == 3
    # collinear poses are no corner
    assert not Grid([[0, 0, 0], [0.5, 0, 0], [1.0, 0, 0]], K, 0.01).stop.any()


def test_the_schedule_converges_with_the_resolution():
    # the figure-eight sampled finer than the resolution: the planned time settles, to
    # 0.1 % from 4 cm down to 2.5 mm
    times = [plan(lemniscate(2 * int(6.1 / res)), _bounds(), res).duration
             for res in (0.04, 0.02, 0.01, 0.005, 0.0025)]
    assert np.max(np.abs(np.array(times) / times[-1] - 1.0)) < 1e-3
    # the corner path converges too (rest to rest along each side)
    square = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]]
    sq = [plan(square, _bounds(), res).duration for res in (0.02, 0.01, 0.005, 0.0025)]
    assert np.max(np.abs(np.array(sq) / sq[-1] - 1.0)) < 1e-3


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


@settings(deadline=None, max_examples=examples(30))
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-3, 3)),
                min_size=2, max_size=6),
       st.floats(0.1, 1.0), st.one_of(st.just(0.0), st.floats(0.01, 1.0)),
       st.one_of(st.just(0.0), st.floats(0.01, 3.0)))  # 0 is off
def test_schedules_keep_every_bound(points, mu, vmax, amax):
    pts = clean(points)
    if len(pts.points) < 2:
        return
    bounds = Bounds(KIN, W, (vmax, vmax, 0.0), (amax, amax, 0.0), _traction(mu))
    s = plan(pts.points, bounds, 0.02)
    _check(s, bounds)
    # the accelerations: each interval's (u, x) inside the rows at its start
    rw = rows(s.timing.grid, bounds)
    x = s.v0 ** 2
    assert np.all(x <= rw.x_vel[:-1] * (1 + 1e-9) + 1e-12)
    used = rw.A[:-1] * s.acc[:, None] + rw.B[:-1] * x[:, None]
    assert np.all(used <= rw.C[:-1] * (1 + 1e-6) + 1e-9)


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
    c = clean([[0, 0, 0], [0, 0, 0], [1, 0, 0]], [1, 2, 3])
    assert len(c.points) == 2 and [n.kind for n in c.notes] == ['repeated_poses']
    assert list(c.stamps) == [1, 3]
    c = clean([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [5, 3, 9])
    assert c.stamps is None and [n.kind for n in c.notes] == ['stamps_not_increasing']
    c = clean([[0, 0, 0], [1, 0, 0]], [0, 0])
    assert c.stamps is None and c.notes == []


def test_a_yaw_jump_beyond_pi_is_taken_the_shorter_way_and_counted():
    # yaw 0 then 4 rad: the shorter turn is -2.28 rad; counted as a yaw_jump
    c = clean([[0, 0, 0.0], [1, 0, 4.0], [2, 0, 4.1]])
    assert [n.kind for n in c.notes] == ['yaw_jump']
    assert c.points[1, 2] == pytest.approx(4.0 - 2 * math.pi)
    assert c.points[2, 2] == pytest.approx(4.1 - 2 * math.pi)
    # a quaternion's yaw wrapping at pi (3.1 then -3.1) is a turn of 0.08 rad, no jump
    c = clean([[0, 0, 3.1], [1, 0, -3.1]])
    assert c.notes == [] and c.points[1, 2] == pytest.approx(2 * math.pi - 3.1)
    # a path whose yaw turns 2 pi as quaternions give it is one turn, not none
    t = np.linspace(0.0, 2.0 * math.pi, 101)
    c = clean(np.column_stack([t, 0 * t, np.angle(np.exp(1j * t))]))
    assert c.notes == [] and c.points[-1, 2] - c.points[0, 2] == pytest.approx(2 * math.pi)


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


def _follower(traction=None, **kw):
    settings = Settings(**{**{'position_gain': 4.0, 'yaw_gain': 4.0,
                              'goal_tolerance': (0.005, 0.01), 'pose_timeout': 0.5}, **kw})
    return Follower(settings, Bounds(KIN, W, traction=traction))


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
    f = _follower()
    base = Base()
    out = _run(s, f, base, s.duration + 3.0)
    states = [c.state for c in out]
    assert states[0] == 'following' and states[-1] == 'done'
    assert out[-1].reason == 'goal_reached'
    assert max(abs(c.cross_track) for c in out) < 0.01  # one command's lag, fed back
    assert out[-1].twist == (0.0, 0.0, 0.0)
    assert math.hypot(base.pose.x, base.pose.y) <= 0.005


def test_the_follower_starts_from_where_the_base_is_and_turns_to_the_goal_heading():
    start = (0.3, -0.2, 1.0)
    s = plan([start, [0.0, 0.0, -0.5]], _bounds(), 0.01)  # a go-to from the base's pose
    f = _follower(goal_tolerance=(0.002, 0.005))
    base = Base(*start)
    out = _run(s, f, base, s.duration + 3.0)
    assert out[-1].state == 'done'
    assert abs(base.pose.yaw + 0.5) <= 0.005 and math.hypot(base.pose.x, base.pose.y) <= 0.002


def test_a_silent_pose_source_fails_with_its_reason():
    s = plan([[0, 0, 0], [1.0, 0, 0]], _bounds(), 0.01)
    f = _follower()
    f.start(s, 0)
    assert f.update(Pose(0.0, 0.0, 0.0, 0), 100_000_000).state == 'following'
    cmd = f.update(Pose(0.0, 0.0, 0.0, 0), 600_000_001)
    assert cmd.state == 'failed' and cmd.reason == 'pose_timeout' and cmd.twist == (0, 0, 0)
    assert cmd.level == 2
    assert f.update(None, 700_000_000).twist == (0.0, 0.0, 0.0)
    assert _follower().update(None, 0).state == 'idle'


def test_the_smoothed_reference_starts_and_ends_at_rest_on_the_path_within_traction():
    from mecanum_base.follow.tracking import reference
    w = 0.4
    s = plan(lemniscate(800), _bounds(), 0.01, smoothing=w)
    start, end = reference(s, -w, w), reference(s, s.duration + w, w)
    assert (start.vx, start.vy, start.wz) == (0.0, 0.0, 0.0)
    assert (end.vx, end.vy, end.wz) == (0.0, 0.0, 0.0)
    assert (end.x, end.y) == pytest.approx(tuple(s.q[-1, :2]), abs=1e-12)
    # the timing smoothed, the schedule slowed where its mean would not keep the bounds
    # (at the tips, minima of the speed): the finite differences of the smoothed twist stay
    # within the margin's polytope, up to the 3 % slack plan allows and the differences' error
    margined = _traction()
    ts = np.linspace(-w, s.duration + w, 3000)
    refs = [reference(s, t, w) for t in ts]
    dt = ts[1] - ts[0]
    worst = max(1.0 / margined.scale(((b.vx - a.vx) / dt, (b.vy - a.vy) / dt, 0.0))
                for a, b in zip(refs[:-1], refs[1:]) if (b.vx, b.vy) != (a.vx, a.vy))
    assert worst < 1.05
    # unsmoothed the same reference would ask 15 % more than the bounds at the tips
    raw = plan(lemniscate(800), _bounds(), 0.01)
    rough = [reference(raw, t, w) for t in np.linspace(-w, raw.duration + w, 3000)]
    assert max(1.0 / margined.scale(((b.vx - a.vx) / dt, (b.vy - a.vy) / dt, 0.0))
               for a, b in zip(rough[:-1], rough[1:]) if (b.vx, b.vy) != (a.vx, a.vy)) > 1.1
    assert raw.duration < s.duration < 1.05 * raw.duration
    # it stays on the path: only the timing is smoothed (the polyline of 7.6 mm chords is
    # within their sagitta, 7 um at R >= 1 m, of the curve)
    from mecanum_base.tools.follow_demo import cross_track
    dense = lemniscate(8000)[:, :2]
    off = cross_track([(r.x, r.y) for r in refs], dense)
    assert np.max(off) <= 1e-4


def test_the_pose_is_predicted_over_its_age_and_the_latency():
    from mecanum_base.follow.tracking import predicted
    # measured 0.05 s ago moving at 1 m/s along x, latency 0.05 s: 0.1 m on
    now = 500_000_000
    p = predicted(Pose(0.0, 0.0, 0.0, now, 1.0, 0.0, 0.0, now - 50_000_000), now, 0.05)
    assert p.x == pytest.approx(0.1, rel=1e-12)
    # a stamp from another clock (older than 0.1 s) is not trusted: only the latency
    p = predicted(Pose(0.0, 0.0, 0.0, now, 1.0, 0.0, 0.0, now - 10_000_000_000), now, 0.05)
    assert p.x == pytest.approx(0.05, rel=1e-12)
    # no twist: as it is
    assert predicted(Pose(0.3, 0.0, 0.0, now), now, 0.05).x == 0.3


def test_the_command_changes_no_faster_than_the_floor_allows():
    # a base found 0.5 m off the path: the feedback asks for a jump, the command ramps at
    # most at the unmargined traction bound
    traction = _traction()
    s = plan([[0, 0, 0], [1.0, 0, 0]], _bounds(), 0.01)
    f = _follower(traction, max_cross_track_error=1.0)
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
