"""
The odometry calibration, ROS-free.

The least-squares fit, the live routine (stepped by the time given), the report. Imports
core.
"""
