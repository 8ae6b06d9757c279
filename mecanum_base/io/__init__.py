"""Files and wire formats, ROS-free: recordings, messages, parameter files."""  # noqa: A005
# mecanum_base.io: rosbag2 MCAP recordings, the sim's feedback as serialized messages, parameter
# files, message-field helpers. Imports core. (A005: a subpackage, imported by its full name, does
# not shadow the standard library's io.)
