"""Frame ids (mecanum_base/frames.py): tf_frame_prefix, odom_frame_id, base_frame_id."""

from hypothesis import given, strategies as st
from mecanum_base.core import params
from mecanum_base.core.frames import frame_ids, with_prefix
import pytest

DEFAULTS = {p.name: p.default for p in params.SCHEMA}


def test_both_nodes_declare_the_frame_parameters():
    for role in (params.DRIVER, params.SIM):
        names = {p.name for p in params.for_node(role)}
        assert {'tf_frame_prefix', 'odom_frame_id', 'base_frame_id'} <= names, role


def test_defaults_are_the_rep_105_frames():
    assert DEFAULTS['tf_frame_prefix'] == ''
    assert frame_ids(DEFAULTS) == ('odom', 'base_link')


@pytest.mark.parametrize('prefix, expected', [
    ('', 'odom'), ('/', 'odom'),
    ('robot1', 'robot1/odom'), ('robot1/', 'robot1/odom'), ('/robot1', 'robot1/odom'),
    ('/robot1/', 'robot1/odom'), ('fleet/robot1', 'fleet/robot1/odom'),
    ('/fleet/robot1', 'fleet/robot1/odom'),
])
def test_prefix_is_a_frame_namespace(prefix, expected):
    assert with_prefix(prefix, 'odom') == expected


def test_frame_ids_of_parameters():
    p = dict(DEFAULTS, tf_frame_prefix='/robot1', odom_frame_id='wheel_odom',
             base_frame_id='base_footprint')
    assert frame_ids(p) == ('robot1/wheel_odom', 'robot1/base_footprint')


_name = st.text(st.characters(whitelist_categories=('Ll', 'Nd'), whitelist_characters='_'),
                min_size=1, max_size=8)


@given(st.lists(_name, max_size=3), _name)
def test_a_namespace_in_any_spelling_gives_one_frame(parts, frame):
    """A ROS namespace written with or without its slashes: the same frame, never '/...'."""
    ns = '/'.join(parts)
    spellings = {with_prefix(p, frame) for p in (ns, '/' + ns, ns + '/', '/' + ns + '/')}
    assert len(spellings) == 1
    (got,) = spellings
    assert not got.startswith('/') and got.endswith(frame)
    assert got == (ns + '/' + frame if ns else frame)
