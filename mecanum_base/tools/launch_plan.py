"""
What launch/fleet.launch.py starts, as plain data: the fleet sim and one driver per base.

Pure Python; no frames of its own (each driver's tf_frame_prefix is its base's name, as the
fleet sim names that base's frames). The launch file turns each Start into a launch_ros
Node with its parameter files (`parameter_files`); the tests check the plan here and that
the file maps it one to one.
"""

from collections import namedtuple
import re

Start = namedtuple('Start', 'executable namespace params')
Start.__doc__ = """One node: its executable, ROS namespace and parameters ({name: value})."""

_SPLIT = re.compile(r'[\s,\[\]\'"]+')


def robot_names(count, robots=''):
    """
    Return the names of the bases: `robots` if given, else robot1 ... robot<count>.

    Both as launch gives them, strings: count '3'; robots 'a,b', 'a b' or '[a, b]'.
    """
    names = [n for n in _SPLIT.split(str(robots)) if n]
    if names:
        return names
    n = int(str(count).strip())
    if n < 1:
        raise ValueError('count must be at least 1, not %d' % n)
    return ['robot%d' % i for i in range(1, n + 1)]


def _bool(text):
    value = str(text).strip().lower()
    if value not in ('true', 'false'):
        raise ValueError('use_sim_time must be true or false, not %r' % text)
    return value == 'true'


def fleet_plan(count='2', robots='', use_sim_time='true', real_time_factor='1.0'):
    """
    Return the Starts of a fleet: one mecanum_sim for all the bases, a mecanum_driver each.

    The sim runs in the root namespace with `robots`, so base robot1's topics are
    /robot1/wheel_states...; each driver in the namespace of its base. With use_sim_time
    the sim owns the time (publish_clock, following no clock itself) and the drivers follow
    its one /clock; without, all run on the wall clock.
    """
    names = robot_names(count, robots)
    sim_time = _bool(use_sim_time)
    sim = Start('mecanum_sim', '', {
        'robots': names, 'use_sim_time': False, 'publish_clock': sim_time,
        'real_time_factor': float(real_time_factor)})
    drivers = [Start('mecanum_driver', name, {'use_sim_time': sim_time,
                                              'tf_frame_prefix': name})
               for name in names]
    return [sim] + drivers


def parameter_files(start, params_file, calibration_file=''):
    """
    Return the parameter files of one Start, in the order they load (the later ones win).

    Every node takes params_file; a driver then its calibration_file (the file
    mecanum_calibrate writes), where one is given: as the XML launch files load them.
    """
    files = [params_file]
    if start.executable == 'mecanum_driver' and str(calibration_file).strip():
        files.append(calibration_file)
    return files
