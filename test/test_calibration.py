"""
The least-squares fit of the calibrated kinematics (mecanum_base.calibration.fit).

On runs made here: a routine of straight, sideways, rotation and square segments, the
wheels' angles from the true factors' inverse kinematics, the reference from the true
factors' forward kinematics integrated as the driver's odometry does.
"""

import math

from mecanum_base.calibration import fit as calibration
from mecanum_base.calibration.fit import CalibrationError, fit, Run
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import Odometry
import numpy as np
import pytest

R, A, B = 0.05, 0.2, 0.15
TRUE = ([1.03, 0.97, 1.02, 0.985], 0.93, 1.04)
RATE = 100.0  # Hz, the sim's feedback_rate
ROUTINE = [  # (name, seconds, twist vx, vy, wz)
    ('straight', 3.0, (0.2, 0.0, 0.0)), ('straight', 3.0, (-0.2, 0.0, 0.0)),
    ('sideways', 3.0, (0.0, 0.2, 0.0)), ('sideways', 3.0, (0.0, -0.2, 0.0)),
    ('rotation', 4.0, (0.0, 0.0, 0.6)), ('rotation', 4.0, (0.0, 0.0, -0.6)),
    ('square', 2.0, (0.2, 0.0, 0.0)), ('square', 2.0, (0.0, 0.2, 0.0)),
    ('square', 2.0, (-0.2, 0.0, 0.0)), ('square', 2.0, (0.0, -0.2, 0.0)),
]


def make_run(true=TRUE, routine=ROUTINE, ramp=0.3, start_pose=(0.4, -0.2, 2.5)):
    """Wheel angles and reference of a run, sampled at RATE: (t_ns, q, ref_t_ns, ref)."""
    kin = MecanumKinematics(R, A, B, *true)
    odo = Odometry()
    odo.x, odo.y, odo.yaw = start_pose
    q = np.zeros(4)
    ts, qs, poses = [0], [q.copy()], [start_pose]
    n = 0
    for _, seconds, twist in routine:
        steps = int(round(seconds * RATE))
        for i in range(steps):
            # speed ramps up and down within each segment (the ESCs and limits do)
            t = (i + 0.5) / RATE
            level = min(1.0, t / ramp, (seconds - t) / ramp)
            dq = kin.inverse(*(np.multiply(twist, level))) / RATE
            q = q + dq
            odo.integrate(*kin.forward(dq))
            n += 1
            ts.append(n * 10_000_000)
            qs.append(q.copy())
            poses.append((odo.x, odo.y, odo.yaw))
    return np.array(ts), np.array(qs), np.array(ts), np.array(poses)


def segments(routine=ROUTINE):
    out, t = [], 0
    for name, seconds, _ in routine:
        end = t + int(round(seconds * RATE)) * 10_000_000
        out.append((name, t, end))
        t = end
    return out


def test_recovers_known_factors_exactly_from_noise_free_data():
    run = Run(*make_run())
    result = fit(run, R, A, B)
    # Noise-free: the residual is zero at the true factors, so Gauss-Newton ends there, to
    # the rounding of the windows' sums (about 1e-16 per interval, 50 intervals a window).
    np.testing.assert_allclose(result.factors, TRUE[0] + [TRUE[1], TRUE[2]], rtol=0,
                               atol=1e-10)
    assert result.rms_after < 1e-12 and result.rms_before > 1e-3


def test_factors_at_one_fit_one():
    run = Run(*make_run(true=([1.0] * 4, 1.0, 1.0)))
    np.testing.assert_allclose(fit(run, R, A, B).factors, np.ones(6), rtol=0, atol=1e-10)


def test_error_table_before_and_after():
    run = Run(*make_run())
    result = fit(run, R, A, B)
    nominal = MecanumKinematics(R, A, B)
    fitted = MecanumKinematics(R, A, B, *TRUE)
    before = calibration.segment_errors(run, nominal, segments())
    after = calibration.segment_errors(run, fitted, segments())
    assert [row[0] for row in before] == [name for name, _, _ in ROUTINE]
    assert all(e1 < 1e-9 and abs(a1) < 1e-9 for _, _, _, e1, a1 in after)
    assert max(e0 for _, _, _, e0, _ in before) > 0.005  # 3 % off: mm per 0.6 m
    table = calibration.error_table(before, after)
    assert 'before mm' in table and len(table.splitlines()) == len(ROUTINE) + 1
    assert result.rms_after < result.rms_before


def test_degrades_gracefully_with_encoder_ticks():
    """Quantized wheel angles: the error is bounded by the ticks through the sensitivity."""
    ticks = 1024
    t, q, rt, ref = make_run()
    quantum = 2 * math.pi / ticks
    q = np.round(q / quantum) * quantum
    run = Run(t, q, rt, ref)
    result = fit(run, R, A, B)
    error = result.factors - (TRUE[0] + [TRUE[1], TRUE[2]])
    # Bound. Rounding moves each angle by at most quantum/2, so a window's increments by at
    # most one quantum per wheel; through G J+ S that moves a window's (dx, dy, k dyaw) by
    # at most r/4 * 4 * max(s) * max(G) * quantum in each component (the three rows of J+
    # each sum |entries| to r (k dyaw: r/k * k)); the heading inside a window moves by as
    # much again, second order in the window's travel (< 0.1 m / k < 1), so x 2. A residual
    # perturbation dr moves the least-squares solution by (J^T J)^-1 J^T dr, whose i-th
    # component is at most sqrt((J^T J)^-1_ii) |dr|_2.
    per_component = 2 * R * 1.04 * 1.04 * quantum
    dr = per_component * math.sqrt(3 * result.windows)
    bound = np.sqrt(np.diag(result.covariance_unit)) * dr
    assert np.all(np.abs(error) <= bound), (error, bound)
    assert np.max(np.abs(error)) < 0.01  # and the fit still removes most of a 3 % error


def test_degrades_gracefully_with_reference_noise():
    """Gaussian noise on the reference pose: within 5 standard deviations of the model's."""
    sigma = 0.0005  # m, motion capture; sigma / k on yaw
    t, q, rt, ref = make_run()
    rng = np.random.default_rng(1)
    ref = ref + rng.normal(0.0, 1.0, ref.shape) * [sigma, sigma, sigma / (A + B)]
    run = Run(t, q, rt, ref)
    result = fit(run, R, A, B)
    error = result.factors - (TRUE[0] + [TRUE[1], TRUE[2]])
    # A window's residual is the difference of its two end poses' noise, rotated by the
    # start's heading (and the start's heading noise times the window's travel d < 0.1 m):
    # each component std <= sqrt(2) sigma (1 + d / k). Neighbouring windows share an end,
    # so the residual noise covariance is tridiagonal, largest eigenvalue <= 2x its diagonal;
    # the solution's covariance is then <= 2 * 2 sigma^2 (1 + d/k)^2 (J^T J)^-1.
    std = 2.0 * sigma * (1.0 + 0.1 / (A + B)) * np.sqrt(np.diag(result.covariance_unit))
    assert np.all(np.abs(error) <= 5.0 * std), (error, std)


def _refused(match, *run, **kwargs):
    with pytest.raises(CalibrationError, match=match):
        fit(Run(*run, **kwargs), R, A, B)


def test_refuses_too_short():
    _refused('too short', *make_run(routine=ROUTINE[4:5]))
    t, q, rt, ref = make_run()
    _refused('too short', t, q, rt[:300], ref[:300])  # the reference covers 3 s of it


def test_refuses_no_rotation():
    _refused('no rotation', *make_run(routine=ROUTINE[:4] + ROUTINE[6:]))


def test_refuses_no_sideways_motion():
    _refused('no sideways', *make_run(routine=[r for r in ROUTINE if r[2][1] == 0.0]))


def test_refuses_no_reference():
    t, q, _, _ = make_run()
    _refused('no reference', t, q, [], np.zeros((0, 3)))
    _refused('no wheel_states', [], np.zeros((0, 4)), t, np.zeros((len(t), 3)))


def test_refuses_a_reference_that_never_moves():
    t, q, rt, ref = make_run()
    _refused('never moves', t, q, rt, np.tile([1.0, 2.0, 0.3], (len(rt), 1)))


def test_refuses_non_finite_data():
    t, q, rt, ref = make_run()
    q[5, 2] = math.nan
    _refused('NaN', t, q, rt, ref)


def test_refuses_a_reference_that_does_not_follow_the_wheels():
    t, q, rt, ref = make_run()
    rng = np.random.default_rng(0)
    with pytest.raises(CalibrationError):
        fit(Run(t, q, rt, ref[rng.permutation(len(ref))]), R, A, B)


def test_wheel_positions_by_name_and_mismatched_joints():
    joints = ['fr', 'fl', 'rl', 'rr']
    assert calibration.wheel_positions(['rr', 'x', 'fl', 'fr', 'rl'], [4, 9, 2, 1, 3],
                                       joints) == [1.0, 2.0, 3.0, 4.0]
    with pytest.raises(CalibrationError, match='missing'):
        calibration.wheel_positions(['a', 'b', 'c', 'd'], [1, 2, 3, 4], joints)
    with pytest.raises(CalibrationError, match='repeated'):
        calibration.wheel_positions(joints + ['fr'], [1, 2, 3, 4, 5], joints)
    with pytest.raises(CalibrationError, match='positions'):
        calibration.wheel_positions(joints, [], joints)


def test_interpolated_reference_at_other_instants():
    """Motion capture at 120 Hz, wheels at 100 Hz: interpolated, the fit still holds."""
    t, q, rt, ref = make_run()
    # a reference sampled at its own instants: every third sample, shifted by 1 ms
    fine_t = rt[::3] + 1_000_000
    fine = np.column_stack([np.interp(fine_t, rt, ref[:, i]) for i in range(3)])
    result = fit(Run(t, q, fine_t, fine), R, A, B)
    # Linear interpolation of a path whose speed and heading change: the error is second
    # order in the 30 ms spacing; it still removes the 3 % to a fraction of a percent.
    assert np.max(np.abs(result.factors - (TRUE[0] + [TRUE[1], TRUE[2]]))) < 0.005


def test_segments_from_commands():
    s = 1_000_000_000
    segs = calibration.segments_from_commands(
        [0, s, 2 * s, 3 * s, 4 * s], [(0.2, 0, 0), (0.2, 0, 0), (0, 0, 0), (0, 0.1, 0.3),
                                      (0, 0, 0.5)], 6 * s)
    assert segs == [('straight', 0, 2 * s), ('combined', 3 * s, 4 * s),
                    ('rotation', 4 * s, 6 * s)]


def test_parameter_file_is_the_drivers():
    yaml = pytest.importorskip('yaml')
    from mecanum_base.core import params
    result = fit(Run(*make_run()), R, A, B)
    doc = yaml.safe_load(calibration.parameter_file(result, 'a test'))
    values = doc['/**']['ros__parameters']
    assert params.validate(values) == {}
    assert values['wheel_radius_scale'] == list(result.wheel_radius_scale)  # repr round-trips
    assert values['lateral_scale'] == result.lateral_scale


def test_windows_do_not_span_gaps_in_the_wheel_data():
    """Lost wheel_states: a second without feedback inside a segment change costs nothing."""
    t, q, rt, ref = make_run()
    keep = np.ones(len(t), bool)
    # lose 1 s of wheel samples across the start of the first rotation (at 12 s), and one
    # sample here and there (kept: the driver integrates those intervals too)
    keep[(t > 11_500_000_000) & (t < 12_500_000_000)] = False
    keep[[300, 301, 1700]] = False
    run = Run(t[keep], q[keep], rt, ref)
    assert run.gaps == 1
    assert all(b > a for a, b in run.windows)
    result = fit(run, R, A, B)
    np.testing.assert_allclose(result.factors, TRUE[0] + [TRUE[1], TRUE[2]], rtol=0,
                               atol=1e-10)


def test_windows_do_not_span_gaps_in_the_reference():
    """
    Lost reference poses (a recorder under load): no window spans the gap, the fit holds.

    Interpolated across 1 s of a turning path, the reference would be off by centimetres
    (a chord for an arc), which the fit would take for wrong factors.
    """
    t, q, rt, ref = make_run()
    keep = np.ones(len(rt), bool)
    keep[(rt > 11_500_000_000) & (rt < 12_500_000_000)] = False  # across a rotation's start
    run = Run(t, q, rt[keep], ref[keep])
    assert run.gaps == 1
    assert not any(run.t_ns[a] < 12_000_000_000 < run.t_ns[b] for a, b in run.windows)
    result = fit(run, R, A, B)
    np.testing.assert_allclose(result.factors, TRUE[0] + [TRUE[1], TRUE[2]], rtol=0,
                               atol=1e-10)


# Slip, and what the kinematics cannot explain -------------------------------------------

def speeds_of(t, q):
    """Give the wheel speeds of a run as the feedback does: each interval's, at its end."""
    w = np.diff(q, axis=0) / (np.diff(t)[:, None] * 1e-9)
    return np.vstack([w[:1], w])


def test_windows_where_the_wheels_slip_are_left_out_and_counted():
    """Slide at the start of two segments: the wheels spin on, the reference does not move."""
    t, q, rt, ref = make_run()
    w = speeds_of(t, q)
    slid = np.zeros(len(t), bool)
    for start_s in (6.0, 12.0):  # the first sideways and rotation segments' starts
        slid |= (t >= start_s * 1e9) & (t < (start_s + 0.2) * 1e9)
    # the sliding wheels turn 40 % faster in the null mode (1, 1, -1, -1), not moving the body
    null = np.array([1.0, 1.0, -1.0, -1.0])
    extra = np.where(slid[:, None], 0.4 * np.abs(w).max() * null, 0.0)
    q = q + np.cumsum(extra / RATE, axis=0)
    w = w + extra
    run = Run(t, q, rt, ref, velocities=w)
    result = fit(run, R, A, B)
    assert result.slipping >= 2
    np.testing.assert_allclose(result.factors, TRUE[0] + [TRUE[1], TRUE[2]], rtol=0,
                               atol=1e-10)
    assert result.explained
    # the same run without its speeds: judged from the windows' positions, the same
    result = fit(Run(t, q, rt, ref), R, A, B)
    assert result.slipping >= 2 and result.explained


def test_a_run_the_kinematics_cannot_explain_is_reported_so():
    """A reference that lags the wheels by a random walk: no factors fit it, none are right."""
    t, q, rt, ref = make_run(true=([1.0] * 4, 1.0, 1.0))
    rng = np.random.default_rng(4)
    walk = np.cumsum(rng.normal(0.0, 4e-4, size=(len(ref), 3)), axis=0)
    result = fit(Run(t, q, rt, ref + walk), R, A, B)
    assert result.slipping == 0
    assert not result.explained, (result.rms_before, result.rms_after)
    assert result.rms_after > calibration.RESIDUAL_FLOOR


def test_slip_with_the_fitted_factors_not_the_starting_ones():
    """A base 3 % off on its radii puts its own part in the null mode: that is not slip."""
    run = Run(*make_run(), velocities=speeds_of(*make_run()[:2]))
    start = run.slipping(MecanumKinematics(R, A, B))
    result = fit(run, R, A, B)
    assert result.slipping == 0  # however many the nominal kinematics would have called slip
    assert start.dtype == bool and len(start) == len(run.windows)


# The live routine, with the time passed in ------------------------------------------------

def test_the_routine_steps_by_the_time_given_and_cuts_segments_on_the_wheels_timeline():
    from mecanum_base.calibration.routine import Routine, routine
    steps = routine(0.2, 0.5, 0.4, math.pi, pause=1.0)
    assert [s[0] for s in steps[:4]] == ['stop', 'straight', 'stop', 'straight']
    r = Routine(steps)
    s = 1_000_000_000
    assert r.twist(5 * s, 100) == (0.0, 0.0, 0.0)  # the first pause, from the first call
    assert r.twist(6 * s - 1, 101) == (0.0, 0.0, 0.0)
    assert r.twist(6 * s, 102) == (0.2, 0.0, 0.0)  # 1 s later: straight, 2 s of it
    assert r.twist(8 * s + 1, 103) == (0.0, 0.0, 0.0)
    assert r.segments() == [('straight', 102, 103)]
    end = 5 * s + round(r.seconds * s)
    assert r.twist(end - 1, 104) is not None and not r.done
    assert r.twist(end, 105) is None and r.done
    names = [n for n, _, _ in r.segments()]
    assert names == [n for n, _, _ in steps if n != 'stop']
    assert r.twist(end + s, 106) is None  # done stays done
