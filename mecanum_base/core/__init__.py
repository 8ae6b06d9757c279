"""
The pure core, ROS-free: what the driver computes.

Kinematics, odometry, limits, the command and feedback paths, joints, frames, stamps, the
clock and topic watches, the parameter schema. Imports numpy only.
"""
