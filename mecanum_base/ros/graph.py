"""What the ROS graph says of a topic: the pose source's message type. ROS glue."""

from geometry_msgs.msg import PoseStamped
from mecanum_base.io.messages import ODOMETRY, POSE_STAMPED
from nav_msgs.msg import Odometry

POSE_TYPES = {ODOMETRY: Odometry, POSE_STAMPED: PoseStamped}


def pose_source(node, topic):
    """
    Return (type name or None, every type on it) of a pose topic in node's graph.

    The type is the first of its publishers' that is a pose (nav_msgs/Odometry,
    geometry_msgs/PoseStamped: POSE_TYPES gives the message class); None while no publisher
    of one is known.
    """
    types = dict(node.get_topic_names_and_types()).get(topic, [])
    known = [t for t in types if t in POSE_TYPES]
    return (known[0] if known else None), types
