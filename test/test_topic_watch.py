"""TopicWatch, the pure part of the graph checks: rules, counts, throttled lines."""

from mecanum_base.core.topic_watch import NS_PER_S, Rule, TopicWatch

TWIST = 'geometry_msgs/msg/Twist'
STAMPED = 'geometry_msgs/msg/TwistStamped'


def watch():
    return TopicWatch([
        Rule('cmd_vel', '/r1/cmd_vel', expected_type=TWIST, hint='set use_stamped_cmd_vel'),
        Rule('wheel_commands', '/r1/wheel_commands', max_publishers=1, hint='another driver?'),
    ])


def test_nothing_wrong_nothing_said():
    w = watch()
    assert w.update(0, {'cmd_vel': [TWIST, TWIST], 'wheel_commands': ['std_msgs/msg/F']}) == []
    assert w.problems == {} and w.message == 'ok'
    assert w.values == {'cmd_vel.publishers': 2, 'cmd_vel.wrong_type_publishers': 0,
                        'wheel_commands.publishers': 1, 'topic_problems': 0,
                        'topic_problems_seen': 0}
    assert w.update(1, {}) == []  # no publishers at all is not a problem either
    assert w.values['cmd_vel.publishers'] == 0


def test_the_wrong_type_is_named_with_the_hint():
    w = watch()
    (line,) = w.update(0, {'cmd_vel': [TWIST, STAMPED]})
    assert line == ('warn', '/r1/cmd_vel: 1 publisher of %s, but this node takes %s: DDS does '
                    'not connect them, nothing they send arrives; set use_stamped_cmd_vel'
                    % (STAMPED, TWIST))
    assert w.values['cmd_vel.wrong_type_publishers'] == 1
    assert w.values['topic_problems'] == 1
    assert w.message == line[1]


def test_too_many_writers():
    w = watch()
    (line,) = w.update(0, {'wheel_commands': ['x', 'x', 'x']})
    assert line == ('warn', '/r1/wheel_commands: 3 publishers, expected at most 1: their '
                    'messages interleave; another driver?')
    assert w.values['wheel_commands.publishers'] == 3


def test_warnings_are_throttled_repeated_and_cleared():
    w = watch()
    two = {'wheel_commands': ['x', 'x']}
    assert len(w.update(0, two)) == 1
    for t in range(1, 10):  # the same problem, once a second: said once per period
        assert w.update(t * NS_PER_S, two) == []
    assert len(w.update(10 * NS_PER_S, two)) == 1
    assert w.detections == 1
    # it changes: said at once, counted again
    assert len(w.update(11 * NS_PER_S, {'wheel_commands': ['x', 'x', 'x']})) == 1
    assert w.detections == 2
    # it goes: one info line, status ok
    assert w.update(12 * NS_PER_S, {'wheel_commands': ['x']}) == [
        ('info', '/r1/wheel_commands: fixed, 1 publisher now')]
    assert w.problems == {} and w.message == 'ok'
    assert w.values['topic_problems_seen'] == 2
    # and comes back: said at once
    assert len(w.update(12 * NS_PER_S + 1, two)) == 1


def test_two_problems_in_one_message():
    w = watch()
    lines = w.update(0, {'cmd_vel': [STAMPED], 'wheel_commands': ['x', 'x']})
    assert [level for level, _ in lines] == ['warn', 'warn']
    assert w.message == '; '.join(text for _, text in lines)
    assert w.values['topic_problems'] == 2
