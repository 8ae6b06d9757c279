"""
The rclpy glue.

Parameters from the schema, the runtime (executors, spinning in slices, signals), reporting
(bad input, diagnostics, the graph). Imports the layers below and rclpy.
"""
