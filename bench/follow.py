"""
Path following on the slippery and the default floor: lap time and true cross-track error.

Run:  bash bench/run follow.py     (or, in the venv: python bench/follow.py)

In one run, on mu 0.3 and mu 0.8 (roller_contact), the figure-eight (Gerono's lemniscate,
2 m x 1 m) and a square of right-angle corners, with pose feedback from ground_truth (a
motion capture) and from odom, three ways (mecanum_base.tools.follow_demo.MODES): (i) the
traction-aware follower, (ii) the same follower on a constant-speed timed path with the same
planned lap time, (iii) open loop (feedforward only). Real processes (mecanum_sim owning the
clock at --speed times real time, mecanum_driver, mecanum_follow); the errors are the
distance of the true pose (ground_truth) from the path. Results go to bench/results_follow.md.
"""

import argparse
import math
import os

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from mecanum_base.tools import follow_demo  # noqa: E402
from mecanum_base.tools.harness import NodeProcess  # noqa: E402
import rclpy  # noqa: E402
from report import header  # noqa: E402


def _start(executable, namespace, params):
    return NodeProcess(executable, namespace=namespace, params=params)


def _pick(results, **kw):
    return next(r for r in results if all(getattr(r, k) == v for k, v in kw.items()))


def _ratio(a, b):
    """Word a / b; 'more than 1000x' where b is below 0.01 mm (no slip at all)."""
    return '%.1fx' % (a / b) if b > 1e-5 else 'more than 1000x (below 0.01 mm: no slip)'


def targets(results):
    """Check the targets on the figure-eight at mu 0.3; return lines of the verdicts."""
    out = []
    i = _pick(results, path='figure-eight', mode='i', feedback='ground_truth', mu=0.3)
    ii = _pick(results, path='figure-eight', mode='ii', feedback='ground_truth', mu=0.3)
    io = _pick(results, path='figure-eight', mode='i', feedback='odom', mu=0.3)
    iio = _pick(results, path='figure-eight', mode='ii', feedback='odom', mu=0.3)
    checks = [
        ('cross-track RMS <= 5 mm (ground_truth feedback)', '%.2f mm' % (i.cross_rms * 1e3),
         i.cross_rms <= 0.005),
        ('cross-track max <= 15 mm', '%.2f mm' % (i.cross_max * 1e3), i.cross_max <= 0.015),
        ('lap time within 1.15x of the planned one', '%.2f s / %.2f s = %.3f' % (
            i.lap, i.planned, i.lap / i.planned), i.lap / i.planned <= 1.15),
        ('max error >= 5x lower than (ii) at the same lap time',
         '%.2f mm vs %.2f mm: %s' % (i.cross_max * 1e3, ii.cross_max * 1e3,
                                     _ratio(ii.cross_max, i.cross_max)),
         ii.cross_max >= 5 * i.cross_max),
        ('odom feedback: final odometry error >= 5x lower than (ii)', '%.2f mm vs %.2f mm: '
         '%s' % (io.final_odom_error * 1e3, iio.final_odom_error * 1e3,
                 _ratio(iio.final_odom_error, io.final_odom_error)),
         iio.final_odom_error >= 5 * io.final_odom_error),
    ]
    for what, value, ok in checks:
        out.append('| %s | %s | %s |' % (what, value, 'met' if ok else 'NOT met'))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--speed', type=float, default=3.0,
                    help='simulated seconds per wall second (default 3)')
    ap.add_argument('--mu', type=float, nargs='+', default=[0.3, 0.8])
    ap.add_argument('--output', default=os.path.join(REPO, 'bench', 'results_follow.md'))
    ap.add_argument('--plot', metavar='FILE.png', help='also draw the mu 0.3 runs')
    opts = ap.parse_args()
    rclpy.init()
    results = []
    try:
        n = 0
        for mu in opts.mu:
            for case in follow_demo.cases(mu):
                n += 1
                r = follow_demo.run_case(case, mu, opts.speed, _start, '/bench_follow_%d' % n)
                results.append(r)
                print(follow_demo.table([r])[1], flush=True)
    finally:
        rclpy.try_shutdown()
    lines = header('Path following: lap time and true cross-track error',
                   'bash bench/run follow.py --speed %g' % opts.speed)
    lines += ['', 'Lap: from the path sent to the follower within goal_tolerance (open loop: '
              "none, `-`); plan: the schedule's own duration; rms / max: the true pose's "
              'distance from the path over the lap; odom: odometry against the truth at the '
              'end. (ii) is timed at a constant speed for the same planned lap as (i), by the '
              'same tracking law and gains without the reference smoothing (a follower that knows '
              'nothing of traction); where a constant speed is past even mu 10 (the right '
              'angles) the follower slows it, so its lap is longer there. One run each: they '
              'vary from run to run with the load of the machine (the latency of the pipeline '
              'of three processes).', '',
              '```']
    lines += follow_demo.table(results)
    lines += ['```', '', '## Targets (figure-eight, mu 0.3)', '', '| target | measured | |',
              '|---|---|---|']
    if 0.3 in opts.mu:
        lines += targets(results)
    with open(opts.output, 'w') as f:
        f.write('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    if opts.plot:
        follow_demo.plot([r for r in results if math.isclose(r.mu, 0.3)], opts.plot)


if __name__ == '__main__':
    main()
