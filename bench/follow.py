"""
Path following on the slippery and the default floor: lap time and true cross-track error.

Run:  bash bench/run follow.py [--parts ...]   (or, in the venv: python bench/follow.py)

Real processes (mecanum_sim, roller_contact, owning the clock at --speed times real time,
mecanum_driver, mecanum_follow); the errors are the distance of the true pose (ground_truth)
from the path. Each part writes its own section of bench/results_follow.md (the others
stay as they were):

- table: on mu 0.3 and mu 0.8, the figure-eight (Gerono's lemniscate, 2 m x 1 m) and a
  square of right-angle corners, with pose feedback from ground_truth (a motion capture)
  and from odom, three ways (mecanum_base.tools.follow_demo.MODES): (i) the traction-aware
  follower, (ii) the same follower on a constant-speed timed path with the same planned lap
  time, (iii) open loop (feedforward only).
- turning: the figure-eight whose yaw turns from 0 to 2 pi along it (turning while
  driving), mu 0.3 and 0.8, closed loop and open loop; with the figure-eight at mu 0.3:
  closed loop against open loop on the smooth paths.
- polygon: a hexagon (120 degree corners) at mu 0.3, corner_tolerance 0 (a stop at each
  vertex) and 0.05 m (blended); the share of the physics steps in which a wheel slid.
- replan: the figure-eight at mu 0.3 sent once, and its rest re-sent every 0.5 s (from the
  pose nearest the base, as a navigation stack does).
- load: the figure-eight at mu 0.3 at real time while two busy processes take both cores,
  --runs times: the worst run.
"""

import argparse
import math
import os
import re
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from mecanum_base.core.params import BY_NAME  # noqa: E402
from mecanum_base.tools import follow_demo  # noqa: E402
from mecanum_base.tools.harness import NodeProcess  # noqa: E402
import rclpy  # noqa: E402
from report import header  # noqa: E402

PARTS = ('table', 'turning', 'polygon', 'replan', 'load')


def _start(executable, namespace, params):
    return NodeProcess(executable, namespace=namespace, params=params)


def _pick(results, **kw):
    return next(r for r in results if all(getattr(r, k) == v for k, v in kw.items()))


def _ratio(a, b):
    """Word a / b; 'more than 1000x' where b is below 0.01 mm (no slip at all)."""
    return '%.1fx' % (a / b) if b > 1e-5 else 'more than 1000x (below 0.01 mm: no slip)'


def _verdicts(checks):
    return ['| %s | %s | %s |' % (what, value, 'met' if ok else 'NOT met')
            for what, value, ok in checks]


def targets(results):
    """Check the table's targets on the figure-eight at mu 0.3; return lines of verdicts."""
    i = _pick(results, path='figure-eight', mode='i', feedback='ground_truth', mu=0.3)
    ii = _pick(results, path='figure-eight', mode='ii', feedback='ground_truth', mu=0.3)
    io = _pick(results, path='figure-eight', mode='i', feedback='odom', mu=0.3)
    iio = _pick(results, path='figure-eight', mode='ii', feedback='odom', mu=0.3)
    return _verdicts([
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
         iio.final_odom_error >= 5 * io.final_odom_error)])


def table(results):
    """Return the runs as text lines: the comparison's columns, yaw, slip, the final state."""
    out = [follow_demo.table([])[0] + ' %8s %7s %s' % ('yaw deg', 'slip %', 'state')]
    for r in results:
        out.append(follow_demo.table([r])[1] + ' %8.2f %7.2f %s' % (
            math.degrees(r.yaw_max), 100 * r.slip, r.state))
    return out


class Bench:
    """Runs cases one after another, each in a namespace of its own."""

    def __init__(self, speed):
        self.speed, self.n = speed, 0

    def run(self, mu, path, mode='i', feedback='ground_truth', label=None, speed=None,
            every=None, **follower):
        case = next(follow_demo.cases(mu, (feedback,), (path,), (mode,)))
        if label is not None:
            case = (label,) + case[1:]
        self.n += 1
        r = follow_demo.run_case(case, mu, speed or self.speed, _start,
                                 '/bench_follow_%d' % self.n, every, follower)
        print(table([r])[1], flush=True)
        return r


def part_table(bench, opts):
    results = []
    for mu in opts.mu:
        for case in follow_demo.cases(mu):
            bench.n += 1
            r = follow_demo.run_case(case, mu, bench.speed, _start, '/bench_follow_%d' % bench.n)
            results.append(r)
            print(table([r])[1], flush=True)
    lines = ['Lap: from the path sent to the follower within goal_tolerance (open loop: '
             "none, `-`); plan: the schedule's own duration; rms / max: the true pose's "
             'distance from the path over the lap; odom: odometry against the truth at the '
             'end; yaw: the largest true yaw error; slip: the mean share of the physics steps '
             'in which a wheel slid. (ii) is timed at a constant speed for the same planned '
             'lap as (i), by the same tracking law and gains without the reference smoothing '
             '(a follower that knows nothing of traction); where a constant speed is past even '
             'mu 10 (the right angles) the follower slows it, so its lap is longer there. One '
             'run each: they vary from run to run with the load of the machine (the latency '
             'of the pipeline of three processes).', '', '```'] + table(results) + ['```']
    if 0.3 in opts.mu:
        lines += ['', 'Targets (figure-eight, mu 0.3):', '', '| target | measured | |',
                  '|---|---|---|'] + targets(results)
    return lines


def part_turning(bench, opts):
    runs = {}
    for mu in (0.3, 0.8):
        for mode in ('i', 'iii'):
            runs[mu, mode] = bench.run(mu, 'turning', mode)
    for mode in ('i', 'iii'):
        runs['eight', mode] = bench.run(0.3, 'figure-eight', mode)
    c = runs[0.3, 'i']
    checks = [
        ('turning while driving, mu 0.3: RMS <= 10 mm', '%.2f mm' % (c.cross_rms * 1e3),
         c.cross_rms <= 0.010),
        ('turning while driving, mu 0.3: max <= 30 mm', '%.2f mm' % (c.cross_max * 1e3),
         c.cross_max <= 0.030),
        ('turning while driving, mu 0.3: yaw within 2 deg', '%.2f deg' % math.degrees(
            c.yaw_max), c.yaw_max <= math.radians(2.0)),
        ('turning while driving, mu 0.3: done', c.state, c.state == 'done'),
        ('turning while driving, mu 0.8: done', runs[0.8, 'i'].state,
         runs[0.8, 'i'].state == 'done')]
    for key, what in (((0.3, 'i'), 'turning, mu 0.3'), ((0.8, 'i'), 'turning, mu 0.8'),
                      (('eight', 'i'), 'figure-eight, mu 0.3')):
        closed, open_ = runs[key], runs[key[0], 'iii']
        checks.append(('closed loop RMS <= open loop RMS (%s)' % what, '%.2f mm vs %.2f mm' % (
            closed.cross_rms * 1e3, open_.cross_rms * 1e3), closed.cross_rms <= open_.cross_rms))
    return ['Ground-truth feedback; (i) closed loop, (iii) open loop (gains 0).', '', '```'] + \
        table(list(runs.values())) + ['```', '', '| target | measured | |', '|---|---|---|'] + \
        _verdicts(checks)


def part_polygon(bench, opts):
    from mecanum_base.follow.timing import plan
    stop = bench.run(0.3, 'hexagon', label='hexagon, corner_tolerance 0, mu 0.3',
                     corner_tolerance=0.0)
    blend = bench.run(0.3, 'hexagon', label='hexagon, corner_tolerance 0.05, mu 0.3',
                      corner_tolerance=0.05)
    pts = follow_demo.hexagon()
    sched = follow_demo.default_schedule(pts, 0.3)
    sides = sum(plan(pts[i:i + 2], sched.timing.bounds, BY_NAME['path_resolution'].default)
                .duration for i in range(len(pts) - 1))
    checks = [('corner_tolerance 0: slip share < 2 %', '%.2f %%' % (100 * stop.slip),
               stop.slip < 0.02),
              ('corner_tolerance 0.05: slip share < 2 %', '%.2f %%' % (100 * blend.slip),
               blend.slip < 0.02),
              ('corner_tolerance 0: planned >= the sides rest to rest', '%.2f s >= %.2f s' % (
                  stop.planned, sides), stop.planned >= sides * (1 - 1e-9)),
              ('both done', '%s, %s' % (stop.state, blend.state),
               stop.state == blend.state == 'done')]
    return ['The planned time of corner_tolerance 0 includes a rest of twice '
            'reference_smoothing at each vertex (so that the smoothed reference comes to rest '
            'there too); the plan column of both is the default planning (tolerance 0).', '',
            '```'] + table([stop, blend]) + \
        ['```', '', '| target | measured | |', '|---|---|---|'] + _verdicts(checks)


def part_replan(bench, opts):
    single = bench.run(0.3, 'figure-eight', label='figure-eight sent once, mu 0.3')
    again = bench.run(0.3, 'figure-eight', label='its rest re-sent every 0.5 s, mu 0.3',
                      every=0.5)
    ok = single.lap == single.lap and again.lap == again.lap
    checks = [("lap with re-sends <= 1.1x the single path's", '%.2f s / %.2f s = %.3f' % (
        again.lap, single.lap, again.lap / single.lap) if ok else 'not done',
        ok and again.lap <= 1.1 * single.lap),
        ('no slip with re-sends (share < 2 %)', '%.2f %%' % (100 * again.slip),
         again.slip < 0.02)]
    return ['```'] + table([single, again]) + [
        '```', '', '| target | measured | |', '|---|---|---|'] + _verdicts(checks)


def part_load(bench, opts):
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    try:
        runs = [bench.run(0.3, 'figure-eight', label='under two busy processes, run %d' % (
            i + 1), speed=1.0) for i in range(opts.runs)]
    finally:
        for p in busy:
            p.kill()
            p.wait()
    worst = max(runs, key=lambda r: r.cross_max)
    checks = [('no run beyond 30 mm (the worst of %d)' % len(runs), '%.2f mm' % (
        worst.cross_max * 1e3), all(r.cross_max <= 0.030 for r in runs)),
        ('every run done', ', '.join(r.state for r in runs),
         all(r.state == 'done' for r in runs))]
    return ['At real time (speed 1), mu 0.3, ground-truth feedback, two `while True: pass` '
            'processes beside the three nodes.', '', '```'] + table(runs) + \
        ['```', '', '| target | measured | |', '|---|---|---|'] + _verdicts(checks)


TITLES = {'table': 'The comparison', 'turning': 'Turning while driving; closed and open loop',
          'polygon': 'A polygon', 'replan': 'Replanning: the path re-sent every 0.5 s',
          'load': 'The loop under load'}


def write(path, sections, command):
    """Replace each part's section of the results file (## <title>), keep the others."""
    text = open(path).read() if os.path.exists(path) else ''
    body = {}
    for title in TITLES.values():
        m = re.search(r'^## %s\n(.*?)(?=^## |\Z)' % re.escape(title), text, re.S | re.M)
        if m:
            body[title] = m.group(1).strip('\n')
    for part, lines in sections.items():
        body[TITLES[part]] = '\n'.join(['Produced by `%s`.' % command, ''] + lines)
    out = header('Path following: lap time, true cross-track error, slip', command)
    out += ['', 'Each section is produced by a part of bench/follow.py (`--parts`), the '
            'command it names above its results.']
    for title in TITLES.values():
        if title in body:
            out += ['', '## ' + title, '', body[title]]
    with open(path, 'w') as f:
        f.write('\n'.join(out) + '\n')


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--speed', type=float, default=3.0,
                    help='simulated seconds per wall second (default 3)')
    ap.add_argument('--mu', type=float, nargs='+', default=[0.3, 0.8], help='(table)')
    ap.add_argument('--parts', nargs='+', choices=PARTS, default=list(PARTS))
    ap.add_argument('--runs', type=int, default=3, help='(load) how many runs')
    ap.add_argument('--output', default=os.path.join(REPO, 'bench', 'results_follow.md'))
    ap.add_argument('--plot', metavar='FILE.png', help='(table) also draw the mu 0.3 runs')
    opts = ap.parse_args()
    rclpy.init()
    bench = Bench(opts.speed)
    sections = {}
    command = 'bash bench/run follow.py --speed %g --parts %s' % (opts.speed,
                                                                  ' '.join(opts.parts))
    try:
        for part in opts.parts:
            sections[part] = globals()['part_' + part](bench, opts)
            write(opts.output, {part: sections[part]}, command)
    finally:
        rclpy.try_shutdown()
    print(open(opts.output).read())


if __name__ == '__main__':
    main()
