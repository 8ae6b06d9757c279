"""
One thin module per executable.

mecanum_driver, mecanum_sim, mecanum_follow, mecanum_calibrate (and its live node). Imports
everything below.
"""
