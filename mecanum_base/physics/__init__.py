"""
The simulated base's physics, ROS-free.

The paper's model, the body models, the ESC loops, the simulated base, the fleet and its
process, the checks across parameters. Imports core.
"""
