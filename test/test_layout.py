"""
The package's folders are its layers, and imports run only downward.

core <- physics, follow, calibration, io <- ros <- nodes <- tools: each folder may import the
folders in its row of ALLOWED and nothing above (a module-level import and one inside a
function alike; a lazy import is still an arrow). Only ros/, nodes/ and tools/ import rclpy or
a ROS message package. Read statically (ast), so a new arrow against the layers fails here
before anything runs.
"""

import ast
import os

import pytest

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
PACKAGE = os.path.join(ROOT, 'mecanum_base')

# What each layer may import from the package, besides itself.
ALLOWED = {
    'core': set(),
    'physics': {'core'},
    'follow': {'core', 'physics'},
    'calibration': {'core'},
    'io': {'core'},
    'ros': {'core', 'physics', 'follow', 'calibration', 'io'},
    'nodes': {'core', 'physics', 'follow', 'calibration', 'io', 'ros'},
    'tools': {'core', 'physics', 'follow', 'calibration', 'io', 'ros', 'nodes'},
}
ROS_LAYERS = {'ros', 'nodes', 'tools'}
# The top modules that mean ROS: rclpy, its clients, and the message and service packages.
# (ament_index_python, the index of installed files, is not: io/bag.py finds .msg files by it.)
ROS_MODULES = {'rclpy', 'rosidl_runtime_py', 'launch', 'launch_ros'}


def is_ros(module):
    """Whether a top-level module name is ROS (rclpy or a generated interface package)."""
    return module in ROS_MODULES or module.endswith(('_msgs', '_srvs', '_interfaces'))


def modules():
    """List (layer, path) of every module of the package's folders."""
    found = []
    for layer in sorted(os.listdir(PACKAGE)):
        folder = os.path.join(PACKAGE, layer)
        if os.path.isfile(os.path.join(folder, '__init__.py')):
            found += [(layer, os.path.join(folder, f)) for f in sorted(os.listdir(folder))
                      if f.endswith('.py')]
    return found


def imports(path):
    """List (line, imported module) of every import in a file, lazy ones included."""
    out = []
    for node in ast.walk(ast.parse(open(path).read(), path)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, '%s:%d: a relative import; write it in full' % (
                path, node.lineno)
            if node.module == 'mecanum_base':  # from mecanum_base import core
                out += [(node.lineno, 'mecanum_base.' + a.name) for a in node.names]
            else:
                out.append((node.lineno, node.module))
    return out


def arrows_against(layer, path):
    """Return the imports of a module that go against the layers, as readable lines."""
    wrong = []
    for line, module in imports(path):
        parts = module.split('.')
        where = '%s:%d imports %s' % (os.path.relpath(path, ROOT), line, module)
        if parts[0] == 'mecanum_base':
            target = parts[1] if len(parts) > 1 else None
            if target is None or target not in ALLOWED:
                wrong.append(where + ': not a layer (import from a folder)')
            elif target != layer and target not in ALLOWED[layer]:
                wrong.append(where + ': %s may import only %s' % (
                    layer, ', '.join(sorted(ALLOWED[layer])) or 'numpy'))
        elif is_ros(parts[0]) and layer not in ROS_LAYERS:
            wrong.append(where + ': only ros/, nodes/ and tools/ import ROS')
    return wrong


def test_every_module_is_in_a_layer():
    assert sorted(f for f in os.listdir(PACKAGE) if f.endswith('.py')) == ['__init__.py']
    layers = {layer for layer, _ in modules()}
    assert layers == set(ALLOWED), 'a folder that is not a layer: %s' % sorted(
        layers ^ set(ALLOWED))


@pytest.mark.parametrize('layer,path', modules(),
                         ids=[os.path.relpath(p, PACKAGE) for _, p in modules()])
def test_imports_run_only_downward(layer, path):
    assert not arrows_against(layer, path), '\n'.join(arrows_against(layer, path))


def test_the_check_fails_on_an_arrow_against_the_layers(tmp_path):
    # core importing physics, lazily; physics importing rclpy; io importing the nodes.
    cases = {'core': 'def f():\n    from mecanum_base.physics.paper import mass_matrix\n',
             'physics': 'import rclpy\n',
             'io': 'from mecanum_base import nodes\n',
             'calibration': 'from mecanum_base.io.bag import read\n'}
    for layer, text in cases.items():
        path = tmp_path / ('%s_bad.py' % layer)
        path.write_text(text)
        assert len(arrows_against(layer, str(path))) == 1, (layer, text)
    good = tmp_path / 'good.py'
    good.write_text('import numpy\nfrom mecanum_base.core.kinematics import MecanumKinematics\n')
    assert arrows_against('physics', str(good)) == []
