"""
Frame ids of the odometry, of /tf and of the simulated ground truth (REP 105).

Pure Python. Both nodes name their frames `<prefix>odom` and `<prefix>base_link` from the
parameters `tf_frame_prefix`, `odom_frame_id` and `base_frame_id`. The prefix is a frame
namespace, as diff_drive_controller's `tf_frame_prefix`: `robot1`, `/robot1` and `robot1/`
all give `robot1/odom` (a tf2 frame id never starts with '/'); an empty prefix leaves the ids
as they are. So a launch file can pass its ROS namespace as the prefix.
"""


def with_prefix(prefix, frame_id):
    """Return frame_id under the tf frame prefix: ('robot1', 'odom') -> 'robot1/odom'."""
    prefix = prefix.lstrip('/')
    if prefix and not prefix.endswith('/'):
        prefix += '/'
    return prefix + frame_id


def frame_ids(p):
    """Return (odom frame, base frame) of a node's parameters {name: value}."""
    prefix = p['tf_frame_prefix']
    return with_prefix(prefix, p['odom_frame_id']), with_prefix(prefix, p['base_frame_id'])
