"""mecanum_base: driver and simulated base for a four-Mecanum-wheel omnidirectional robot."""
