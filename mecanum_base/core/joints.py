"""
Our four wheel joints in a sensor_msgs/JointState: found by name. Pure Python, no ROS.

No frames here, only names: the wheel order is 1 front-right, 2 front-left, 3 rear-left,
4 rear-right (wheel_joint_names lists the joints in it). The driver's feedback path and the
calibrator pick the joints with the same function, so the two agree on what a good message is.
"""


def joint_indices(names, joint_names):
    """
    Find our joints in a JointState's names: (indices in wheel order, None) or (None, why).

    Other joints beside ours are ignored; a missing or repeated one is refused.
    """
    where = {n: i for i, n in enumerate(names)}
    missing = [n for n in joint_names if n not in where]
    if missing or len(where) != len(names):
        return None, 'missing joints %s' % missing if missing else 'repeated joint names'
    return tuple(where[n] for n in joint_names), None
