"""
The follower where the world is not the plan (issue 21): the pure Follower, time passed in.

Each case on an ideal kinematic base (it moves with the command, one command late) and,
where the floor matters, on the contact model (physics.SimulatedBase, roller_contact:
four ESC speed loops, rollers that slide past mu). Paths: a lemniscate whose yaw turns
0 to 2 pi while it drives, the same at a fixed heading, a hexagon. The targets are the
issue's: turning while driving <= 10 mm RMS, <= 30 mm max, yaw within 2 deg at mu 0.3;
closed loop never worse than open loop; a polygon's share of slipping steps < 2 %; a lap
of paths re-sent every 0.5 s within 1.1x of the single path's; a hole in the commands
recovered without a slide; an honest result.
"""

import math

from mecanum_base.core.kinematics import desaturate, MecanumKinematics
from mecanum_base.core.odometry import Odometry
from mecanum_base.follow.follower import Follower, Pose, Settings
from mecanum_base.follow.path import clean
from mecanum_base.follow.timing import Bounds, plan
from mecanum_base.follow.tracking import largest_share
from mecanum_base.follow.traction import Traction
from mecanum_base.physics.simulated_base import SimulatedBase
from mecanum_base.tools.follow_demo import cross_track, yaw_error
import numpy as np
import pytest

R, A, B, W = 0.05, 0.2, 0.15, 30.0   # the schema's defaults
KIN = MecanumKinematics(R, A, B)
DT = 0.01                             # the command period (100 Hz, as the bench)


def traction(mu, margin=0.8):
    """Return the schema's body on a floor of mu."""
    return Traction(A, B, 10.0, 0.35, (0.0, 0.0, 0.1), mu, margin)


def turning_lemniscate(n=800, turns=1.0):
    """Make Gerono's lemniscate 2 m x 1 m, its yaw turning 2 pi turns along it."""
    t = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return np.column_stack([np.sin(t), 0.5 * np.sin(2.0 * t), turns * t])


def hexagon(side=0.75):
    """Make a regular hexagon of side `side` from the origin, heading 0: (7, 3)."""
    ang = np.arange(7) * math.pi / 3.0
    return np.column_stack([side * np.cos(ang) - side, side * np.sin(ang), np.zeros(7)])


class Kinematic:
    """An ideal base: it moves with the command it was last sent, at once."""

    def __init__(self, x=0.0, y=0.0, yaw=0.0):
        self.pose = Odometry()
        self.pose.reset(x, y, yaw)
        self.twist = (0.0, 0.0, 0.0)
        self.steps = self.slipping = 0

    def step(self, twist, dt):
        self.twist = twist
        self.pose.integrate(*(v * dt for v in self.twist))

    def measured(self, now_ns):
        p = self.pose
        return Pose(p.x, p.y, p.yaw, now_ns, *self.twist, now_ns)


class Contact:
    """The contact model: the driver's inverse kinematics to four ESCs, roller_contact."""

    def __init__(self, mu):
        self.sim = SimulatedBase(dynamics_model='roller_contact', friction_coefficient=mu)
        self.pose = self.sim.pose
        self.steps = self.slipping = 0   # physics steps, and those in which a roller slid

    def step(self, twist, dt):
        self.sim.set_setpoint(desaturate(KIN.inverse(*twist), W)[0])
        for _ in range(int(round(dt / self.sim.h))):
            before = int(self.sim.slip_steps.sum())
            self.sim.advance(1)
            self.steps += 1
            self.slipping += int(self.sim.slip_steps.sum()) > before

    def measured(self, now_ns):
        p = self.sim.pose
        return Pose(p.x, p.y, p.yaw, now_ns, *self.sim.twist.tolist(), now_ns)


def follower(mu, **kw):
    """Make the follower of the node's defaults (smoothing 0.4 s) on a floor of mu."""
    settings = {'position_gain': 4.0, 'yaw_gain': 4.0, 'goal_tolerance': (0.01, 0.02),
                'pose_timeout': 0.5, 'smoothing': 0.4, 'latency': 0.01}
    settings.update(kw)
    return Follower(Settings(**settings), Bounds(KIN, W, traction=traction(mu)))


class Run:
    """One run: the truth, the commands, the slip; `lap` from the path to done [s]."""

    def __init__(self, points, base, f, seconds, hole=None, push=None, every=None,
                 traction_at=None):
        now = 1_000_000_000
        self.schedule = f.follow(clean(points), base.measured(now), now)
        self.planned = self.schedule.duration
        self.truth, self.commands = [], []
        self.lap = None
        self.slip_after = [0, 0]        # steps and slipping steps after a hole or push
        index = 0
        for i in range(int(seconds / DT)):
            t = i * DT
            if every is not None and i > 0 and i % int(round(every / DT)) == 0:
                # a navigation stack: the rest of the path from the base's nearest pose
                here = (base.pose.x, base.pose.y)
                near = np.linalg.norm(points[index:index + 1000, :2] - here, axis=1)
                index += int(np.argmin(near))
                if index < len(points) - 2:
                    f.follow(clean(points[index:]), base.measured(now), now)
            if traction_at is not None and abs(t - traction_at[0]) < 0.5 * DT:
                f.set_traction(traction_at[1], base.measured(now), now)
            if push is not None and abs(t - push[0]) < 0.5 * DT:
                base.pose.x += push[1][0]
                base.pose.y += push[1][1]
            cmd = f.update(base.measured(now), now)
            self.commands.append(cmd)
            held = hole is not None and hole[0] <= t < hole[1]
            before = (base.steps, base.slipping)
            base.step((0.0, 0.0, 0.0) if held else cmd.twist, DT)   # a hole: the driver's
            after = hole or push                                     # timeout stops
            if after is not None and t >= after[0] + (hole[1] - hole[0] if hole else 0) + 0.5:
                self.slip_after[0] += base.steps - before[0]
                self.slip_after[1] += base.slipping - before[1]
            now += int(DT * 1e9)
            self.truth.append((base.pose.x, base.pose.y, base.pose.yaw))
            if cmd.state in ('done', 'failed'):
                self.lap = t if cmd.state == 'done' else None
                break
        self.last = self.commands[-1]
        self.base = base
        truth = np.array(self.truth)
        err = cross_track(truth[:, :2], np.asarray(points)[:, :2])
        self.rms, self.max = float(np.sqrt(np.mean(err ** 2))), float(np.max(err))
        self.yaw_max = float(np.max(yaw_error(truth, points, KIN.k)))
        self.slip = base.slipping / base.steps if base.steps else 0.0
        self.goal_error = math.hypot(base.pose.x - points[-1][0], base.pose.y - points[-1][1])


# Turning while driving ----------------------------------------------------------------------

def reference_deviation(f, points):
    """Return the largest distance of the follower's smoothed reference from the path."""
    from mecanum_base.follow.tracking import reference
    s, w = f.schedule, f.settings.smoothing
    refs = [reference(s, t, w) for t in np.linspace(-w, s.duration + w, 2000)]
    return float(np.max(cross_track([(r.x, r.y) for r in refs], points[:, :2])))


@pytest.mark.parametrize('mu', [0.3, 0.8])
def test_turning_while_driving_tracks_on_an_ideal_base(mu):
    # issue 21: the traction clamp read the rotation of base_link as acceleration and left
    # the path by 1.0 m at mu 0.3
    f = follower(mu)
    path = turning_lemniscate()
    run = Run(path, Kinematic(), f, 20.0)
    assert run.last.state == 'done'
    assert run.yaw_max <= math.radians(2.0), math.degrees(run.yaw_max)
    if mu == 0.3:  # the targets
        assert run.rms <= 0.010 and run.max <= 0.030, (run.rms, run.max)
    else:  # faster: the smoothed reference itself cuts the curves by more
        deviation = reference_deviation(f, path)
        assert run.max <= deviation + 0.005, (run.max, deviation)


def test_turning_while_driving_on_the_contact_model():
    run = Run(turning_lemniscate(), Contact(0.3), follower(0.3), 20.0)
    assert run.last.state == 'done'
    assert run.rms <= 0.010 and run.max <= 0.030, (run.rms, run.max)
    assert run.yaw_max <= math.radians(2.0), math.degrees(run.yaw_max)
    assert run.slip < 0.02, run.slip


def test_the_floor_frame_clamp_passes_a_steady_motion_while_turning():
    # 1 m/s over the floor while turning at 3 rad/s: in base_link the command rotates by
    # -wz dt each period (an acceleration of 3 m/s^2 read there) though over the floor
    # nothing accelerates: the clamp takes all of it
    tr = traction(0.3)
    v, wz, dt = (1.0, 0.0, 1.0), 3.0, 0.01
    c, s = math.cos(-wz * dt), math.sin(-wz * dt)
    turned = (c * v[0] - s * v[1], s * v[0] + c * v[1], wz)
    last = (v[0], v[1], wz)
    change = [a - b for a, b in zip(turned, last)]
    assert largest_share(tr, change, 1.0 / dt, last) == 1.0
    # the same change with the base not turning is an acceleration of 3 m/s^2 sideways,
    # beyond the floor's 0.3 g / (sqrt2 + 0.3 h / a) = 1.9 m/s^2: cut
    assert largest_share(tr, change, 1.0 / dt, (v[0], v[1], 0.0)) < 1.0


# Feedback that never hurts -------------------------------------------------------------------

BASES = {'kinematic': lambda mu: Kinematic(), 'contact': Contact}


@pytest.mark.parametrize('base', BASES)
@pytest.mark.parametrize('turns', [0.0, 1.0])
def test_closed_loop_is_never_worse_than_open_loop(base, turns):
    # issue 21: on the deterministic sim the feedback made the tracking 2-3x worse
    path = turning_lemniscate(turns=turns)
    closed = Run(path, BASES[base](0.3), follower(0.3), 20.0)
    open_ = Run(path, BASES[base](0.3), follower(0.3, position_gain=0.0, yaw_gain=0.0), 20.0)
    if base == 'kinematic' and turns == 0.0:
        # the base does what it is told: the feedforward alone is exact, the feedback has
        # nothing to remove (the command's latency is 0.01 s, the base's half a period)
        assert open_.rms < 1e-4 and closed.rms < 0.002, (closed.rms, open_.rms)
    else:
        assert closed.rms <= open_.rms, (closed.rms, open_.rms)
        assert closed.max <= open_.max, (closed.max, open_.max)
    assert closed.slip < 0.02


# Corners --------------------------------------------------------------------------------------

@pytest.mark.parametrize('base', BASES)
@pytest.mark.parametrize('tolerance', [0.0, 0.05])
def test_a_polygon_does_not_slip(base, tolerance):
    # issue 21: the hexagon was planned faster than rest to rest from corner to corner
    # allows, driven through each corner at 0.1 m/s, and slid in 10-12 % of the steps
    pts = hexagon()
    f = follower(0.3, corner_tolerance=tolerance)
    run = Run(pts, BASES[base](0.3), f, 20.0)
    assert run.last.state == 'done'
    assert run.slip < 0.02, run.slip
    sides = sum(plan(pts[i:i + 2], f.bounds, 0.01).duration for i in range(6))
    if tolerance == 0.0:
        assert run.planned >= sides * (1 - 1e-9)
        assert run.max <= 0.01, run.max
    else:
        assert run.planned < sides
        assert run.max <= tolerance + 0.01, run.max  # the blend, and the tracking


# Recovery -------------------------------------------------------------------------------------

def test_a_hole_in_the_commands_is_recovered_not_chased():
    # issue 21: after a 0.6 s hole in cmd_vel (the driver's timeout stopped the wheels) the
    # follower chased a reference that had run ahead: the base slid in 15-88 % of the steps
    # and left the path by 601 mm. Here the rest is re-timed from where the base stopped.
    path = turning_lemniscate(turns=0.0)
    f = follower(0.3)
    run = Run(path, Contact(0.3), f, 25.0, hole=(3.0, 3.6))
    assert f.recoveries >= 1
    assert run.last.state == 'done' and run.goal_error <= 0.01
    assert run.max <= 0.030, run.max
    assert run.slip_after[1] / run.slip_after[0] < 0.02, run.slip_after


def test_a_push_back_along_the_path_is_re_timed_from_there():
    path = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 1.0]])
    f = follower(0.3)
    run = Run(path, Kinematic(), f, 25.0, push=(1.0, (-0.15, 0.0)))
    assert f.recoveries >= 1
    assert run.last.state == 'done' and run.goal_error <= 0.01
    levels = [c.level for c in run.commands]
    assert 1 in levels and levels[-1] == 0  # WARN while recovering, OK when done


# Replanning ----------------------------------------------------------------------------------

@pytest.mark.parametrize('base, turns', [('kinematic', 0.0), ('contact', 0.0),
                                         ('contact', 1.0)])
def test_paths_re_sent_every_half_second_keep_the_lap(base, turns):
    # issue 21: every new path started at rest: a base at speed stopped at each replan
    path = turning_lemniscate(turns=turns)
    single = Run(path, BASES[base](0.3), follower(0.3), 20.0)
    f = follower(0.3)
    replanned = Run(path, BASES[base](0.3), f, 20.0, every=0.5)
    # one run: its time to done counts from the first path (the others went on from it)
    assert f.finished_after == pytest.approx(replanned.lap, abs=1e-6)
    assert single.lap is not None and replanned.lap is not None
    assert replanned.lap <= 1.1 * single.lap, (replanned.lap, single.lap)
    assert replanned.slip < 0.02, replanned.slip
    assert replanned.max <= 0.03, replanned.max


def test_a_path_far_from_the_base_starts_from_where_it_is_at_rest():
    f = follower(0.3)
    base = Kinematic()
    now = 1_000_000_000
    f.follow(clean([[0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]), base.measured(now), now)
    assert f.schedule.start_speed == 0.0
    assert tuple(f.schedule.q[0]) == (0.0, 0.0, 0.0)
    # near a base that moves (driven by another, or by a path that failed): it goes on at
    # the base's speed, from the base's projection onto the path
    f = follower(0.3)
    moving = Pose(0.0, 0.0, 0.0, now, 0.5, 0.0, 0.0, now)
    f.follow(clean([[-0.02, 0.01, 0.0], [1.0, 0.01, 0.0]]), moving, now)
    assert f.schedule.start_speed == pytest.approx(0.5, rel=1e-6)
    # its reference (smoothed over 0.4 s) starts at the base's projection, at its speed
    from mecanum_base.follow.timing import reference
    r = reference(f.schedule, f.offset, f.settings.smoothing)
    assert (r.x, r.y, r.yaw) == pytest.approx((0.0, 0.01, 0.0), abs=1e-3)
    assert r.vx == pytest.approx(0.5, abs=0.01)


# An honest result ----------------------------------------------------------------------------

def test_a_base_pushed_off_the_path_fails_and_stops():
    # mid-way along the hexagon's first side, 0.25 m outwards (further from every side
    # than max_cross_track_error)
    f = follower(0.3)
    run = Run(hexagon(), Kinematic(), f, 20.0, push=(0.8, (0.25 * 0.866, 0.25 * 0.5)))
    assert run.last.state == 'failed' and run.last.reason == 'cross_track_error'
    assert run.last.twist == (0.0, 0.0, 0.0) and run.last.level == 2
    assert len(run.commands) * DT <= 0.8 + 2 * DT   # at once
    assert all(c.level == 0 for c in run.commands[:75])  # OK before


class Stuck(Kinematic):
    """A base that does not move (a wall, a wheel stuck)."""

    def step(self, twist, dt):
        pass


def test_no_progress_for_progress_timeout_fails():
    f = follower(0.3, progress_timeout=2.0, max_cross_track_error=10.0)
    run = Run(hexagon(), Stuck(), f, 10.0)
    assert run.last.state == 'failed' and run.last.reason == 'no_progress'
    assert 2.0 <= len(run.commands) * DT <= 2.0 + 2 * DT


def test_done_is_never_further_than_the_goal_tolerance():
    for base in (Kinematic(), Contact(0.3)):
        run = Run(hexagon(), base, follower(0.3), 20.0)
        assert run.last.state == 'done' and run.last.reason == 'goal_reached'
        assert run.goal_error <= 0.01


# A traction limit that changes at run time (the floor's estimate, issue 22) --------------------

def test_a_traction_limit_set_at_run_time_re_times_the_rest():
    path = turning_lemniscate(turns=0.0)
    f = follower(0.3)
    base = Kinematic()
    now = 1_000_000_000
    f.follow(clean(path), base.measured(now), now)
    for _ in range(200):  # 2 s along
        base.step(f.update(base.measured(now), now).twist, DT)
        now += int(DT * 1e9)
    before = f.schedule
    rest_before = before.duration - f.elapsed(now)
    assert f.set_traction(0.15, base.measured(now), now)
    assert f.mu_used == 0.15 and f.schedule is not before
    slower = f.schedule.duration
    assert slower > rest_before * 1.2   # a worse floor: longer
    cmd = f.update(base.measured(now), now)
    assert cmd.level == 1   # WARN: the floor is worse than believed
    base.step(cmd.twist, DT)
    now += int(DT * 1e9)
    assert f.set_traction(0.3, base.measured(now), now)   # back: faster again
    assert f.schedule.duration < slower - 1.0
    assert not f.set_traction(0.3, base.measured(now), now)   # the same: nothing to do
    run_on = [f.update(base.measured(now + i * int(DT * 1e9)), now) for i in range(1)]
    assert run_on[0].level == 0
    with pytest.raises(ValueError):
        f.set_traction(math.nan, base.measured(now), now)


def test_a_floor_worse_than_believed_stops_sliding_once_the_limit_is_lowered():
    # believed mu 0.3, the floor 0.15: the schedule slides (from 0.43 s on); told the floor
    # at 1 s, the rest is re-timed from where the base is, and a second later it slides no
    # more (a null push at 1.5 s: slip_after counts from 2 s); not told, it fails
    path = turning_lemniscate(turns=0.0)
    told = Run(path, Contact(0.15), follower(0.3), 30.0, push=(1.5, (0.0, 0.0)),
               traction_at=(1.0, 0.15))
    assert told.last.state == 'done' and told.goal_error <= 0.01
    assert told.slip_after[1] / told.slip_after[0] < 0.02, told.slip_after
    blind = Run(path, Contact(0.15), follower(0.3), 30.0)
    assert blind.last.state == 'failed' and blind.last.reason == 'cross_track_error'
