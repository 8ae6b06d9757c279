"""
Speed of the physics written once (each law over arrays): today's code against BASELINE's.

Run:  bash bench/run physics.py     (or, in the venv: python bench/physics.py)

BASELINE is the commit before each law was written once (the ESC step, the pose step and
the body steps each written out for the single base and again for the fleet); its package
is taken from git at run time (`git archive`, into a temporary folder, not kept in the
repository), and each measurement runs in a process of its own on one tree or the other,
the two interleaved round by round (each first in turn), same run. No ROS:

- one base: SimulatedBase on the demo path (mecanum_base.tools.demo.PATH, each segment's
  twist a step of the setpoints), 1 kHz, feedback 100 Hz, each dynamics_model (and
  roller_contact on the demo's slippery floor, mu 0.3): physics steps per wall second;
- a fleet: physics.fleet.Fleet of N roller_contact bases on the demo path: physics steps
  per robot per wall second.

Each figure is physics steps per second of the process's CPU time (the other work on a shared
machine weighs less on it than on the wall clock), the best of ROUNDS rounds; the ratio is
today's over BASELINE's.
Results go to bench/results_physics.md.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from sim import DEMO_MODELS  # noqa: E402 - bench/sim.py's (on the tree under test)
BASELINE = '91e8a72'
ROUNDS = 4
SECONDS = 1.5     # CPU time per measurement [s]
RATES = {'physics_rate': 1000.0, 'feedback_rate': 100.0}
LATER = {'imu_rate': 0.0}   # features the baseline lacks, off where the tree has them
FLEET_SIZES = (5, 20, 50)
CASES = [('one base, ' + label, 'single', params) for label, params in DEMO_MODELS] + [
    ('fleet of %d, roller_contact' % n, 'fleet', {'dynamics_model': 'roller_contact', 'n': n})
    for n in FLEET_SIZES]


def worker(kind, params, seconds):
    """
    Measure one case on the package first on sys.path; print its rate as JSON.

    The loops are bench/sim.py's demo_path and bench/fleet.py's physics, imported here on
    the tree under test (PYTHONPATH), timed on this process's CPU time: the other work on a
    shared machine weighs less on it than on the wall clock.
    """
    from mecanum_base.physics.simulated_base import NAMES
    # what the baseline has not (the IMU, since 1ec19e5): off, so both trees do the same work
    later = {name: value for name, value in LATER.items() if name in NAMES}
    if kind == 'single':
        from sim import demo_path
        params = dict(RATES, **later, **params)
        demo_path(0.0, time.process_time, **params)   # a first pass: imports, caches
        rate = demo_path(seconds, time.process_time, **params)[0]
    else:
        from fleet import physics
        params = dict(RATES, **later, **params)
        n = params.pop('n')
        physics(n, 0.0, clock=time.process_time, params=params)
        rate = physics(n, seconds, clock=time.process_time, params=params)
    print(json.dumps(rate))


def measure(tree, kind, params, seconds):
    """Run one measurement in a process of its own on the package in `tree`."""
    env = dict(os.environ, PYTHONPATH=tree + os.pathsep + os.environ.get('PYTHONPATH', ''))
    out = subprocess.run(
        [sys.executable, os.path.abspath(__file__), '--worker', kind, json.dumps(params),
         '--seconds', str(seconds)], env=env, cwd=tree, capture_output=True,
        text=True)
    if out.returncode:
        raise RuntimeError('the worker failed: %s' % out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


def baseline_tree(folder):
    """Write BASELINE's package into folder (git archive); return the folder."""
    archive = subprocess.run(['git', '-C', REPO, 'archive', BASELINE, 'mecanum_base'],
                             check=True, capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', folder], input=archive, check=True)
    return folder


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--worker', nargs=2, metavar=('KIND', 'PARAMS'))
    parser.add_argument('--seconds', type=float, default=SECONDS)
    parser.add_argument('--rounds', type=int, default=ROUNDS)
    parser.add_argument('--only', help='run the cases whose label contains this')
    parser.add_argument('--out', default=os.path.join(REPO, 'bench', 'results_physics.md'))
    args = parser.parse_args()
    if args.worker:
        worker(args.worker[0], json.loads(args.worker[1]), args.seconds)
        return
    sys.path.insert(0, os.path.join(REPO, 'bench'))
    from report import header
    cases = [c for c in CASES if not args.only or args.only in c[0]]
    best = {(label, who): 0.0 for label, _, _ in cases for who in ('old', 'new')}
    with tempfile.TemporaryDirectory() as folder:
        trees = {'old': baseline_tree(folder), 'new': REPO}
        for k in range(args.rounds):
            for label, kind, params in cases:
                for who in (('old', 'new') if k % 2 == 0 else ('new', 'old')):
                    rate = measure(trees[who], kind, params, args.seconds)
                    best[label, who] = max(best[label, who], rate)
                print('round %d: %s: %.0f -> %.0f steps/s (%.3fx)' % (
                    k + 1, label, best[label, 'old'], best[label, 'new'],
                    best[label, 'new'] / best[label, 'old']), flush=True)
    lines = header('The physics written once, against the code before (%s)' % BASELINE,
                   'bash bench/run physics.py') + [
        '',
        "Each law (the ESC step, the SE(2) pose step, each body model's step) written once "
        'over arrays with the robot axis, for the single base and the fleet alike, against '
        'the code of commit %s (each law written out for the single base and again for the '
        'fleet), taken from git at run time. 1 kHz, feedback %g Hz, the demo path '
        "(mecanum_base.tools.demo.PATH) from rest, again and again (bench/sim.py's demo_path, "
        "bench/fleet.py's physics); each measurement %.1f s of the process's CPU time in a "
        'process of its own, the two trees interleaved (each first in '
        'turn); the IMU (which the baseline has not) off; the best of %d rounds, same run:' % (
            BASELINE, RATES['feedback_rate'], args.seconds, args.rounds),
        '',
        '| case | %s: physics steps/s (per robot) | today: physics steps/s (per robot) '
        '| today / %s |' % (BASELINE, BASELINE),
        '|---|---|---|---|',
    ]
    ratios = []
    for label, _, _ in cases:
        old, new = best[label, 'old'], best[label, 'new']
        ratios.append(new / old)
        lines.append('| %s | %.0f | %.0f | %.3fx |' % (label, old, new, new / old))
    lines += ['', 'Lowest ratio: %.3fx (the target: >= 0.95x).' % min(ratios), '']
    with open(args.out, 'w') as f:
        f.write('\n'.join(lines))
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
