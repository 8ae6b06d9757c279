"""
The main job, as a user runs it: the installed mecanum_demo, start to end and on Ctrl-C.

The demo starts mecanum_sim and mecanum_driver itself; the test only reads what it prints.
It drives the path three times. (a) The paper's base rolls without slip and the driver
integrates the same wheel motion exactly, so odometry and truth agree to rounding: the
summary's error is bounded well below the issue's 0.5 % of the distance. (b) On a slippery
floor the wheels slide: the error passes that bound and the slip residual rises. (c) With
acceleration limits below the traction limit nothing slides: (a)'s bound again.
"""

import os
import re
import signal
import subprocess
import time

from mecanum_base.tools.harness import LIB_DIR, ros_env, wait_until
import pytest

# the demo runs as a process
pytestmark = pytest.mark.integration

DEMO = os.path.join(LIB_DIR, 'mecanum_demo')
SEGMENTS = ('forward', 'sideways', 'rotation', 'combined')


def _processes_with(text):
    """Pids of the processes whose command line holds text."""
    pids = []
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            with open('/proc/%s/cmdline' % pid, 'rb') as f:
                if text.encode() in f.read():
                    pids.append(int(pid))
        except OSError:
            pass
    return pids


def _start(namespace, *args):
    return subprocess.Popen([DEMO, '--namespace', namespace] + list(args),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=ros_env(), stdin=subprocess.DEVNULL)


def _summaries(out):
    """(travelled m, final error mm, percent) of each run's summary line, in order."""
    return [tuple(float(g) for g in m.groups()) for m in re.finditer(
        r'travelled ([\d.]+) m; final odometry error ([\d.]+) mm \(([\d.]+) %', out)]


# What odometry and truth differ by without slip: the driver takes one arc per feedback
# interval T (10 ms), the sim composes 1 ms steps, which differ only while the twist
# changes, by at most T^2/2 sum(|v| |dwz| + |wz| |dv|); over this path's five changes
# (|v| <= 0.3 m/s, |wz| <= 0.8 rad/s) that sum is under 1 m/s, so 0.05 mm. 1 mm leaves room
# for feedback dropped under load: the bound grows as T^2, so 1 mm is intervals of 45 ms,
# four lost messages in a row.
NO_SLIP_MM = 1.0


def test_demo_drives_the_path_three_times_and_prints_odometry_against_truth(
        tmp_path, namespace):
    plot = tmp_path / 'path.png'
    # At 3x, not 10x: the demo times the path and the driver limits it on clocks that come
    # in bursts faster than real time, and a burst's lag (seconds of wall x speed) both
    # lengthens a segment and turns into a setpoint step (demo.LIMITS).
    demo = _start(namespace, '--speed', '3', '--plot', str(plot))
    out, _ = demo.communicate(timeout=240)
    assert demo.returncode == 0, out
    rows = [line for line in out.splitlines() if re.match(r'\s*\d+\.\d\s+[a-z]+\s', line)]
    assert {r.split()[1] for r in rows} >= set(SEGMENTS), out
    runs = _summaries(out)
    assert len(runs) == 3, out
    # The path: 1.2 m forward, 1.2 m sideways, 0 m turning on the spot, and an arc of
    # 6 s at 0.25 m/s = 1.5 m; the ramps of the ESC loops (and in (c) of the limits)
    # shorten each a little, a slide on the slippery floor more.
    for travelled, _, _ in runs:
        assert 3.0 < travelled < 4.0, out
    (_, paper_mm, paper_pct), (_, slide_mm, _), (_, limited_mm, _) = runs
    assert paper_pct < 0.5 and paper_mm < NO_SLIP_MM, out
    assert limited_mm < NO_SLIP_MM, out
    table = {m.group(1): float(m.group(2)) for m in re.finditer(
        r'^\((\w)\) .*\s([\d.]+) rad/s$', out, re.MULTILINE)}
    assert set(table) == {'a', 'b', 'c'}, out
    # Rolling without slip, the wheel speeds lie in the range of J: no residual but rounding.
    assert table['a'] < 1e-3, out
    # The slippery floor: the error passes the no-slip bound, the residual shows it.
    assert slide_mm > NO_SLIP_MM and table['b'] > 0.05, out
    # (c) holds the error to the no-slip bound. Its residual is zero at real time; faster,
    # a command the driver sends late (its clock comes in bursts on a loaded machine) is a
    # setpoint step the ESCs turn into a short slide (demo.LIMITS): far below (b)'s.
    assert table['c'] < table['b'] / 3, out
    with open(plot, 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'
    assert not _processes_with(namespace), 'the demo left its nodes running'


def test_demo_drives_one_run_on_the_model_asked_for(namespace):
    demo = _start(namespace, '--speed', '10', '--dynamics', 'rigid_body')
    out, _ = demo.communicate(timeout=120)
    assert demo.returncode == 0, out
    runs = _summaries(out)
    assert len(runs) == 1 and 'rigid_body' in out, out
    assert runs[0][1] < NO_SLIP_MM, out  # rigid_body rolls without slip too
    assert not _processes_with(namespace), 'the demo left its nodes running'


def test_demo_stops_cleanly_on_ctrl_c(namespace):
    demo = _start(namespace, '--speed', '1')
    lines = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # wait for the first report: everything runs
        line = demo.stdout.readline()
        lines.append(line)
        if re.match(r'\s*\d+\.\d\s+forward', line):
            break
    assert wait_until(lambda: len(_processes_with(namespace)) >= 3, 10.0), ''.join(lines)
    demo.send_signal(signal.SIGINT)
    out, _ = demo.communicate(timeout=20)
    assert demo.returncode == 0, ''.join(lines) + out
    assert 'summary:' in out and 'Traceback' not in out, out
    assert wait_until(lambda: not _processes_with(namespace), 10.0), 'nodes left running'
