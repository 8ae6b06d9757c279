"""
The installed launch files (share/mecanum_base/launch), read as `ros2 launch` reads them.

The launch packages are not on PyPI, so these tests do not run the files: they parse the
installed XML and check what launch would do with it. Every tag and attribute is one the
launch_ros XML front end knows; every executable, file and parameter named exists in the
installed package; every $(var x) is a declared argument; every node is in the namespace;
and each <param> value comes out of launch's typing (below) as the type the node declares,
for the defaults and for a namespaced robot.
"""

import filecmp
import os
import re
import time
import xml.etree.ElementTree as ElementTree

from geometry_msgs.msg import Twist
from mecanum_base.core import params
from mecanum_base.core.frames import with_prefix
from mecanum_base.tools.harness import CONFIG, LIB_DIR, SHARE_DIR
from nav_msgs.msg import Odometry
import pytest
from rosgraph_msgs.msg import Clock
import yaml

REPO = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))
LAUNCH_DIR = os.path.join(SHARE_DIR, 'launch')
FILES = {'sim.launch.xml': ('mecanum_sim', 'mecanum_driver'),
         'driver.launch.xml': ('mecanum_driver',)}
ARGS = {'sim.launch.xml': {'namespace', 'use_sim_time', 'params_file', 'real_time_factor',
                           'calibration_file', 'follow', 'pose_topic'},
        'driver.launch.xml': {'namespace', 'use_sim_time', 'params_file', 'calibration_file',
                              'follow', 'pose_topic'}}
ROLE = {'mecanum_driver': params.DRIVER, 'mecanum_sim': params.SIM,
        'mecanum_follow': params.FOLLOW}
# What the launch_ros XML front end reads of each tag (anything else is a typo launch
# refuses, or worse ignores).
ATTRIBUTES = {'arg': {'name', 'default', 'description'},
              'node': {'pkg', 'exec', 'name', 'namespace', 'output', 'if'},
              'param': {'name', 'value', 'from'}}
CASES = [{}, {'namespace': 'robot1'},
         {'namespace': '/robot1', 'use_sim_time': 'false', 'real_time_factor': '2'},
         {'namespace': 'robot1', 'follow': 'true', 'pose_topic': 'ground_truth'}]


def load(name):
    """Parse an installed launch file; returns its root element."""
    return ElementTree.parse(os.path.join(LAUNCH_DIR, name)).getroot()


def substitute(text, values):
    """
    Perform the substitutions of one attribute as launch's front end does.

    Those these files use: $(var x), $(find-pkg-share pkg), $(equals a b) and
    $(if condition then else), nested, with arguments quoted ('...') or not.
    """
    out, rest = _template(text, values, stop='')
    assert rest == '', 'unparsed %r in %r' % (rest, text)
    return out


def _template(text, values, stop):
    """Read text up to a character of stop (outside substitutions); returns (value, rest)."""
    out = ''
    while text and text[0] not in stop:
        if text.startswith('$('):
            value, text = _substitution(text[2:], values)
            out += value
        elif text[0] == "'" and stop:
            end = text.index("'", 1)
            # launch's parser reads an empty quoted argument '' as the text '[]' (so the
            # files never compare with '')
            inner, rest = _template(text[1:end], values, stop='') if end > 1 else ('[]', '')
            out, text = out + inner, text[end + 1:]
        else:
            out, text = out + text[0], text[1:]
    return out, text


def _substitution(text, values):
    """Perform one $(...) whose '$(' was read; returns (value, the text after its ')')."""
    kind = re.match(r'[a-z-]+', text).group(0)
    text, args = text[len(kind):], []
    while not text.startswith(')'):
        assert text.startswith(' '), 'unterminated substitution'
        arg, text = _template(text[1:], values, stop=' )')
        args.append(arg)
    text = text[1:]
    if kind == 'var':
        (name,) = args
        assert name in values, '$(var %s) has no <arg> declared before it' % name
        return values[name], text
    if kind == 'find-pkg-share':
        assert args == ['mecanum_base'], args
        return SHARE_DIR, text
    if kind == 'equals':
        left, right = args
        return str(left == right).lower(), text
    if kind == 'if':
        condition, then, otherwise = args
        assert condition in ('true', 'false'), condition
        return (then if condition == 'true' else otherwise), text
    raise AssertionError('a substitution these tests do not know: $(%s ...)' % kind)


def arguments(root, given):
    """Give the declared arguments' values, in order (a default may use those before it)."""
    values = {}
    for arg in root.iter('arg'):
        name = arg.get('name')
        values[name] = given[name] if name in given else substitute(arg.get('default'), values)
    return values


def param_value(raw, values):
    """
    Give the value launch gives a <param name= value=>, as launch_xml and launch_ros type it.

    The XML front end reads the attribute as YAML first (an empty one stays empty); a string
    with substitutions is then substituted and read as YAML again, where anything but a
    bool, number, string or uniform list (an empty value is None) is refused.
    """
    first = yaml.safe_load(raw) if raw else raw
    if not isinstance(first, str) or '$(' not in first:
        return first
    value = yaml.safe_load(substitute(first, values))
    assert isinstance(value, (bool, int, float, str)), \
        'launch refuses the value %r of %r' % (value, raw)
    return value


def nodes(root, values):
    """Map each executable of a file to (node element, {parameter: value}, [files])."""
    out = {}
    for node in root.iter('node'):
        if node.get('if') is not None:  # launch's condition: true/false (any case), 1/0
            condition = substitute(node.get('if'), values).strip().lower()
            assert condition in ('true', 'false', '1', '0'), condition
            if condition in ('false', '0'):
                continue
        values_here, files = {}, []
        for p in node.iter('param'):
            if p.get('from') is not None:
                files.append(substitute(p.get('from'), values))
            else:
                values_here[p.get('name')] = param_value(p.get('value'), values)
        out[node.get('exec')] = (node, values_here, files)
    return out


def test_the_launch_files_are_installed():
    for name in FILES:
        installed = os.path.join(LAUNCH_DIR, name)
        assert os.path.isfile(installed), installed
        assert filecmp.cmp(installed, os.path.join(REPO, 'launch', name), shallow=False)
    # and the Python one, fleet.launch.py (test_fleet.py); loading it may leave bytecode
    installed = set(os.listdir(LAUNCH_DIR)) - {'__pycache__'}
    assert sorted(installed) == sorted(list(FILES) + ['fleet.launch.py'])


@pytest.mark.parametrize('name', sorted(FILES))
def test_only_tags_and_attributes_launch_knows(name):
    root = load(name)
    assert root.tag == 'launch'
    assert {child.tag for child in root} <= {'arg', 'node'}
    for element in root.iter():
        if element.tag == 'launch':
            continue
        assert element.tag in ATTRIBUTES, element.tag
        assert set(element.attrib) <= ATTRIBUTES[element.tag], (element.tag, element.attrib)
        if element.tag == 'node':
            assert {child.tag for child in element} <= {'param'}
        if element.tag == 'param':
            assert (element.get('from') is None) != (element.get('value') is None)


@pytest.mark.parametrize('name', sorted(FILES))
def test_arguments_are_declared_described_and_defaulted(name):
    root = load(name)
    declared = [arg.get('name') for arg in root.iter('arg')]
    assert len(declared) == len(set(declared))
    assert ARGS[name] <= set(declared)
    for arg in root.iter('arg'):
        assert arg.get('description', '').strip(), arg.get('name')
        assert arg.get('default') is not None, arg.get('name')  # runs with no arguments
    values = arguments(root, {})
    assert values['namespace'] == ''
    assert os.path.samefile(values['params_file'], CONFIG)
    # every attribute of the file: each $(var x) names an argument (substitute asserts it)
    for element in root.iter():
        for text in element.attrib.values():
            substitute(text, values)


@pytest.mark.parametrize('name', sorted(FILES))
def test_every_executable_file_and_parameter_exists(name):
    root = load(name)
    for given in CASES:
        values = arguments(root, given)
        found = nodes(root, values)
        following = ('mecanum_follow',) if values.get('follow') == 'true' else ()
        assert sorted(found) == sorted(FILES[name] + following)
        for exe, (node, values_here, files) in found.items():
            assert node.get('pkg') == 'mecanum_base'
            path = os.path.join(LIB_DIR, exe)
            assert os.path.isfile(path) and os.access(path, os.X_OK), path
            assert node.get('name') == exe  # the node names the README and tools use
            for f in files:
                assert os.path.isfile(f), f
            schema = {p.name: p for p in params.for_node(ROLE[exe])}
            for pname, value in values_here.items():
                if pname == 'use_sim_time':
                    assert isinstance(value, bool)
                    continue
                assert pname in schema, '%s declares no parameter %s' % (exe, pname)
                default = schema[pname].default
                if isinstance(default, float):  # the nodes take an integer for a double
                    assert isinstance(value, (int, float)) and not isinstance(value, bool)
                else:
                    assert type(value) is type(default), (pname, value)
                assert schema[pname].validate(value) is None, (pname, value)


@pytest.mark.parametrize('name', sorted(FILES))
@pytest.mark.parametrize('given, ns, odom', [
    ({}, '', 'odom'), ({'namespace': 'robot1'}, 'robot1', 'robot1/odom'),
    ({'namespace': '/robot1'}, 'robot1', 'robot1/odom'),
    ({'namespace': 'robot1', 'tf_frame_prefix': 'base7'}, 'robot1', 'base7/odom'),
])
def test_nodes_get_the_namespace_and_its_frames(name, given, ns, odom):
    root = load(name)
    values = arguments(root, given)
    for exe, (node, values_here, _) in nodes(root, dict(values, follow='true')).items():
        assert substitute(node.get('namespace'), values).strip('/') == ns, exe
        if exe != 'mecanum_follow':  # the follower takes its frames from its pose source
            assert with_prefix(values_here['tf_frame_prefix'], 'odom') == odom, exe


@pytest.mark.parametrize('use_sim_time', [True, False])
def test_sim_time_the_sim_owns_the_clock_and_the_driver_follows(use_sim_time):
    """use_sim_time:=true: the sim publishes /clock at real_time_factor, the driver follows."""
    root = load('sim.launch.xml')
    text = 'true' if use_sim_time else 'false'
    values = arguments(root, {'use_sim_time': text, 'real_time_factor': '3.5'})
    found = nodes(root, values)
    sim, driver = found['mecanum_sim'][1], found['mecanum_driver'][1]
    assert sim['publish_clock'] is use_sim_time
    assert sim['use_sim_time'] is False  # the source of /clock follows no clock
    assert sim['real_time_factor'] == 3.5
    assert driver['use_sim_time'] is use_sim_time
    assert 'mecanum_follow' not in found  # follow:=false, the default
    follower = nodes(root, dict(values, follow='true'))['mecanum_follow'][1]
    assert follower['use_sim_time'] is use_sim_time
    assert arguments(root, {})['use_sim_time'] == 'true'  # a simulator's default
    driver_alone = nodes(load('driver.launch.xml'), arguments(load('driver.launch.xml'), {}))
    assert driver_alone['mecanum_driver'][1]['use_sim_time'] is False  # a robot's default


@pytest.mark.parametrize('name', sorted(FILES))
def test_the_calibration_file_is_the_drivers_and_comes_after_the_params_file(name, tmp_path):
    root = load(name)
    calibration = str(tmp_path / 'calibration.yaml')
    for given, driver_files in (({}, [CONFIG, CONFIG]),  # none: the main file, again
                                ({'calibration_file': calibration}, [CONFIG, calibration])):
        values = arguments(root, given)
        assert arguments(root, {})['calibration_file'] == ''
        found = nodes(root, values)
        assert found['mecanum_driver'][2] == driver_files
        if 'mecanum_sim' in found:
            assert found['mecanum_sim'][2] == [CONFIG]  # the sim has no calibration


def test_the_driver_takes_the_calibration_file_values(launch, test_node, namespace, tmp_path):
    """The driver started as driver.launch.xml starts it with a calibration: its values win."""
    calibration = tmp_path / 'calibration.yaml'
    calibration.write_text('/**:\n  ros__parameters:\n'
                           '    wheel_radius_scale: [1.01, 0.99, 1.0, 1.02]\n'
                           '    lateral_scale: 0.9\n')
    root = load('driver.launch.xml')
    values = arguments(root, {'namespace': namespace, 'calibration_file': str(calibration)})
    node, values_here, files = nodes(root, values)['mecanum_driver']
    args = []
    for f in files:
        args += ['--params-file', f]
    driver = launch('mecanum_driver', namespace=namespace, params=values_here, config=False,
                    extra_args=args)
    got = test_node.get_parameters(namespace + '/mecanum_driver', [
        'wheel_radius_scale', 'lateral_scale', 'wheel_radius'], timeout=20.0)
    assert got is not None, driver.output()
    assert list(got['wheel_radius_scale']) == [1.01, 0.99, 1.0, 1.02]
    assert got['lateral_scale'] == 0.9 and got['wheel_radius'] == 0.05


def test_the_docs_name_every_argument_and_say_launch_needs_ros():
    with open(os.path.join(REPO, 'docs', 'launch.md')) as f:
        docs = f.read()
    for name in FILES:
        assert name in docs
        for arg in load(name).iter('arg'):
            assert '`%s`' % arg.get('name') in docs, arg.get('name')
    with open(os.path.join(REPO, 'README.md')) as f:
        readme = f.read()
    assert '(docs/launch.md)' in readme and 'needs a ROS 2 install' in readme


def test_sim_launch_brings_up_a_base_under_the_namespace(launch, test_node, namespace,
                                                         tf_message):
    """
    What `ros2 launch mecanum_base sim.launch.xml namespace:=<ns>` starts, started here.

    Each node as the file says: its executable, namespace, parameter file and parameters
    (as launch types them). Then the topics are under the namespace, the frames carry it,
    and the time is the sim's.
    """
    root = load('sim.launch.xml')
    values = arguments(root, {'namespace': namespace})
    started = {}
    for exe, (node, values_here, files) in nodes(root, values).items():
        assert {os.path.realpath(f) for f in files} == {os.path.realpath(CONFIG)}
        started[exe] = launch(exe, namespace=substitute(node.get('namespace'), values),
                              params=values_here)
    frames = (namespace.lstrip('/') + '/odom', namespace.lstrip('/') + '/base_link')
    odom = test_node.collect(Odometry, namespace + '/odom', depth=1000)
    truth = test_node.collect(Odometry, namespace + '/ground_truth', depth=1000)
    clock = test_node.collect(Clock, '/clock', depth=1000)
    tf = test_node.collect(tf_message, '/tf', depth=1000)
    pub = test_node.publisher(Twist, namespace + '/cmd_vel')
    assert test_node.wait_for_subscribers(pub), started['mecanum_driver'].output()
    cmd = Twist()
    cmd.linear.x = 0.2
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        pub.publish(cmd)
        time.sleep(0.05)
    logs = [p.output() for p in started.values()]
    assert all(p.alive() for p in started.values()), logs
    moved = odom.wait_for(lambda m: m.pose.pose.position.x > 0.01)
    assert moved is not None, logs
    assert (moved.header.frame_id, moved.child_frame_id) == frames
    gt = truth.wait_for(lambda m: m.pose.pose.position.x > 0.01)
    assert gt is not None and (gt.header.frame_id, gt.child_frame_id) == frames
    assert tf.wait_for(lambda m: any((t.header.frame_id, t.child_frame_id) == frames
                                     for t in m.transforms)) is not None, logs
    # the sim's time: it publishes /clock, the driver follows it
    assert clock.wait_count(1), logs
    assert test_node.get_parameters(namespace + '/mecanum_driver', ['use_sim_time']) == {
        'use_sim_time': True}
    assert test_node.get_parameters(namespace + '/mecanum_sim', [
        'publish_clock', 'use_sim_time', 'tf_frame_prefix']) == {
        'publish_clock': True, 'use_sim_time': False, 'tf_frame_prefix': namespace + '/'}
