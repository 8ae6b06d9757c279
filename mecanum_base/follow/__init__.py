"""
Path following, ROS-free.

The path, its timing under the wheel, body and traction bounds, the tracking law; the
traction polygon. Imports core and physics.
"""
