"""
The installed layout, both ways a user installs: pip (a wheel) and colcon.

`ros2 run <pkg> <exe>` finds <prefix> as the entry of AMENT_PREFIX_PATH that holds
share/ament_index/resource_index/packages/<pkg>, and execs <prefix>/lib/<pkg>/<exe>.
These tests resolve the executable the same way and run it.
"""

import filecmp
import os
import shutil
import signal
import subprocess
import sys

from mecanum_base.tools.harness import ros_env
import pytest

PKG = 'mecanum_base'
REPO = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))
EXECUTABLES = ('mecanum_driver', 'mecanum_sim')


def check_layout(prefix):
    """Assert the ROS layout under prefix."""
    for exe in EXECUTABLES:
        path = os.path.join(prefix, 'lib', PKG, exe)
        assert os.path.isfile(path), path
        assert os.access(path, os.X_OK), path
    marker = os.path.join(prefix, 'share', 'ament_index', 'resource_index', 'packages', PKG)
    assert os.path.isfile(marker), marker
    share = os.path.join(prefix, 'share', PKG)
    assert filecmp.cmp(os.path.join(share, 'package.xml'), os.path.join(REPO, 'package.xml'),
                       shallow=False)
    assert filecmp.cmp(os.path.join(share, 'config', 'mecanum_base.yaml'),
                       os.path.join(REPO, 'config', 'mecanum_base.yaml'), shallow=False)
    for name in ('sim.launch.xml', 'driver.launch.xml'):  # where `ros2 launch` looks
        assert filecmp.cmp(os.path.join(share, 'launch', name),
                           os.path.join(REPO, 'launch', name), shallow=False)


def resolve_like_ros2_run(package, executable, env):
    """Return <prefix>/lib/<package>/<executable> as `ros2 run` finds it, or None."""
    for prefix in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        marker = os.path.join(prefix, 'share', 'ament_index', 'resource_index', 'packages',
                              package)
        if prefix and os.path.isfile(marker):
            path = os.path.join(prefix, 'lib', package, executable)
            return path if os.access(path, os.X_OK) else None
    return None


def run_and_stop(test_node, path, env, namespace):
    """Start the executable, see its node on the graph, SIGINT it; returns its output."""
    proc = subprocess.Popen([path, '--ros-args', '-r', '__ns:=' + namespace], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)
    try:
        up = test_node.wait_for_publishers(namespace + '/wheel_commands', timeout=20.0)
        assert up, 'the node did not come up'
        answers = test_node.get_parameters(namespace + '/mecanum_driver', ['wheel_radius'])
        assert answers == {'wheel_radius': 0.05}, answers
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    text = out.decode(errors='replace')
    assert proc.returncode == 0, text
    assert 'Traceback' not in text, text
    return text


def test_pip_layout():
    check_layout(sys.prefix)


def test_pip_launchers_exec_the_console_scripts():
    for exe in EXECUTABLES:
        with open(os.path.join(sys.prefix, 'lib', PKG, exe)) as f:
            text = f.read()
        assert 'exec' in text and os.path.isfile(os.path.join(sys.prefix, 'bin', exe))


def test_ament_index_finds_the_pip_install(monkeypatch):
    paths = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    if sys.prefix not in paths:  # as sourcing the environment (scripts/env.sh) does
        monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join([sys.prefix] + paths))
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    assert os.path.samefile(get_package_prefix(PKG), sys.prefix)
    assert os.path.isfile(os.path.join(get_package_share_directory(PKG), 'package.xml'))


def test_ros2_run_resolution_runs_the_driver(test_node, namespace):
    env = ros_env()
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [sys.prefix] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p])
    path = resolve_like_ros2_run(PKG, 'mecanum_driver', env)
    assert path == os.path.join(sys.prefix, 'lib', PKG, 'mecanum_driver')
    # run from elsewhere, with a PATH that does not know the venv: the launcher must not care
    env['PATH'] = '/usr/bin:/bin'
    run_and_stop(test_node, path, env, namespace)


def _colcon():
    exe = shutil.which('colcon') or os.path.join(os.path.dirname(sys.executable), 'colcon')
    return exe if os.access(exe, os.X_OK) else None


@pytest.mark.skipif(_colcon() is None,
                    reason='colcon is not installed (pip install colcon-common-extensions)')
def test_colcon_build_layout_and_run(tmp_path, test_node, namespace):
    src = tmp_path / 'src' / PKG
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        '.git', '.venv*', 'build', 'install', 'log', '__pycache__', '*.egg-info',
        '.hypothesis', '.pytest_cache', 'results'))
    build = subprocess.run(
        [_colcon(), '--log-base', str(tmp_path / 'log'), 'build', '--base-paths', 'src',
         '--build-base', 'build', '--install-base', 'install'],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=300)
    assert build.returncode == 0, build.stdout.decode(errors='replace')
    prefix = tmp_path / 'install' / PKG  # colcon's default isolated layout
    check_layout(str(prefix))
    site = [str(p) for p in prefix.glob('lib/python3*/site-packages')]
    assert len(site) == 1
    env = ros_env()
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(prefix)] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p])
    env['PYTHONPATH'] = os.pathsep.join(site + [env.get('PYTHONPATH', '')])
    path = resolve_like_ros2_run(PKG, 'mecanum_driver', env)
    assert path == str(prefix / 'lib' / PKG / 'mecanum_driver')
    where = subprocess.run(
        [sys.executable, '-c', 'import mecanum_base; print(mecanum_base.__file__)'],
        env=env, cwd=tmp_path, stdout=subprocess.PIPE, check=True)
    assert where.stdout.decode().startswith(site[0])
    # the harness and the demo find the installed files there too (the ament index)
    found = subprocess.run(
        [sys.executable, '-c', 'from mecanum_base.tools import demo, harness\n'
         'print(harness.LIB_DIR); print(harness.CONFIG); print(demo.config_file())'],
        env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    assert found.returncode == 0, found.stdout.decode(errors='replace')
    lib_dir, config, demo_config = found.stdout.decode().split()
    assert lib_dir == str(prefix / 'lib' / PKG)
    assert config == demo_config == str(prefix / 'share' / PKG / 'config' / 'mecanum_base.yaml')
    run_and_stop(test_node, path, env, namespace)
