"""Helpers for message fields, duck-typed (no rclpy): the pose of a reference message."""

from mecanum_base.core.odometry import yaw_of_quaternion

ODOMETRY = 'nav_msgs/msg/Odometry'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'


def reference_pose(msg_type, msg):
    """(x, y, yaw) of a reference message: nav_msgs/Odometry or geometry_msgs/PoseStamped."""
    pose = msg.pose.pose if msg_type == ODOMETRY else msg.pose
    q = pose.orientation
    return pose.position.x, pose.position.y, yaw_of_quaternion(q.x, q.y, q.z, q.w)
