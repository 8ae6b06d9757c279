"""
The floor for bench/latency.py: a bare rclpy relay.

A subscription on `relay_in` that republishes each std_msgs/Float64MultiArray on
`relay_out`, spun exactly as the package's nodes are (mecanum_base.ros.runtime.spin), so
the difference between it and the driver is the driver's own work.
"""

from mecanum_base.ros.runtime import main_for
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray


class Relay(Node):
    """Republish relay_in on relay_out."""

    def __init__(self):
        super().__init__('bench_relay')
        self.pub = self.create_publisher(Float64MultiArray, 'relay_out', 10)
        self.create_subscription(Float64MultiArray, 'relay_in', self.pub.publish, 10)


main = main_for(Relay)


if __name__ == '__main__':
    main()
