"""scripts/draw_wheels.py runs and writes the wheel figure the README shows."""

import os
import subprocess
import sys

import pytest

# the script runs as a process
pytestmark = pytest.mark.integration

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
SCRIPT = os.path.join(ROOT, 'scripts', 'draw_wheels.py')


def test_draws_a_png(tmp_path):
    pytest.importorskip('matplotlib')
    out = tmp_path / 'wheels.png'
    done = subprocess.run([sys.executable, SCRIPT, '--output', str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    data = out.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    width, height = int.from_bytes(data[16:20], 'big'), int.from_bytes(data[20:24], 'big')
    assert width >= 600 and height >= 500, (width, height)  # readable, not a stub


def test_the_committed_figure_is_there():
    assert os.path.getsize(os.path.join(ROOT, 'docs', 'wheels.png')) > 10000
