"""
Launch-free process harness: real node processes, a real test node, real topics.

The nodes are the installed executables (<prefix>/lib/mecanum_base/<name>, where
`ros2 run` finds them), started with --ros-args and the installed config; the caller talks
to them from an rclpy node spun in a background thread. The package's integration tests
and benchmarks use it, and so can a robot's own tests of its set-up.
"""

import math
import os
import signal
import subprocess
import tempfile
import threading
import time

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

# Where `ros2 run` and `ros2 launch` find them: the ament index (AMENT_PREFIX_PATH), so a pip
# install and a colcon workspace alike.
PREFIX = get_package_prefix('mecanum_base')
LIB_DIR = os.path.join(PREFIX, 'lib', 'mecanum_base')
SHARE_DIR = get_package_share_directory('mecanum_base')
CONFIG = os.path.join(SHARE_DIR, 'config', 'mecanum_base.yaml')


def ros_env():
    """Return the environment of every ROS process of a test run: this machine, one domain."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    return env


def _param_arg(name, value):
    if isinstance(value, bool):
        text = 'true' if value else 'false'
    elif isinstance(value, (list, tuple)):
        text = '[' + ','.join(_param_text(v) for v in value) + ']'
    else:
        text = _param_text(value)
    return ['-p', '%s:=%s' % (name, text)]


def _param_text(v):
    if isinstance(v, float) and not math.isfinite(v):
        return {'nan': '.nan', 'inf': '.inf', '-inf': '-.inf'}[str(v)]
    return repr(v) if isinstance(v, float) else str(v)


class NodeProcess:
    """One installed executable running as a process of its own."""

    def __init__(self, executable, namespace='', params=None, extra_args=(), config=True):
        self.executable = executable
        self.log = tempfile.NamedTemporaryFile(
            prefix=executable + '-', suffix='.log', delete=False)
        args = [os.path.join(LIB_DIR, executable), '--ros-args']
        if config:
            args += ['--params-file', CONFIG]
        if namespace:
            args += ['-r', '__ns:=' + namespace]
        for name, value in (params or {}).items():
            args += _param_arg(name, value)
        args += list(extra_args)
        self.args = args
        self._interrupted = False
        self.proc = subprocess.Popen(args, stdout=self.log, stderr=subprocess.STDOUT,
                                     env=ros_env(), stdin=subprocess.DEVNULL)

    @property
    def pid(self):
        """Process id."""
        return self.proc.pid

    def output(self):
        """Everything the process has printed so far."""
        with open(self.log.name, errors='replace') as f:
            return f.read()

    def alive(self):
        """Whether the process still runs."""
        return self.proc.poll() is None

    def interrupt(self):
        """SIGINT, as Ctrl-C, once; stop() then waits for the end."""
        if self.proc.poll() is None and not self._interrupted:
            self.proc.send_signal(signal.SIGINT)
            self._interrupted = True

    def stop(self, timeout=10.0):
        """SIGINT, as Ctrl-C; SIGKILL if it does not end in time. Returns the exit code."""
        if self.proc.poll() is None:
            self.interrupt()
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        return self.proc.returncode


class Collector:
    """Messages received on one topic, kept in order, with their arrival times."""

    def __init__(self):
        self.messages = []
        self.times = []
        self.cond = threading.Condition()

    def __call__(self, msg):
        with self.cond:
            self.messages.append(msg)
            self.times.append(time.monotonic())
            self.cond.notify_all()

    def __len__(self):
        with self.cond:
            return len(self.messages)

    @property
    def last(self):
        """Return the newest message, or None."""
        with self.cond:
            return self.messages[-1] if self.messages else None

    def clear(self):
        """Forget what came so far."""
        with self.cond:
            self.messages.clear()
            self.times.clear()

    def wait_for(self, predicate=lambda m: True, timeout=10.0):
        """Return the first message held or to come that satisfies predicate, or None."""
        deadline = time.monotonic() + timeout
        seen = 0
        with self.cond:
            while True:
                for m in self.messages[seen:]:
                    if predicate(m):
                        return m
                seen = len(self.messages)
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.cond.wait(left)

    def wait_count(self, n, timeout=10.0):
        """Wait until n messages have come; returns whether they did."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while len(self.messages) < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cond.wait(left)
            return True


class TestNode:
    """An rclpy node of the test process, spun in a background thread."""

    __test__ = False  # not a pytest class

    def __init__(self, name='mecanum_test', executor=None):
        self.node = Node(name)
        self.executor = executor if executor is not None else SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self._stop and rclpy.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except InvalidHandle:
                # A subscription or client the test destroyed while this thread built its
                # wait set (rclpy does not guard that): the next spin builds it anew. Not
                # caught, it ended this thread, and every later call of the test timed out.
                continue

    def close(self):
        """Stop spinning and destroy the node."""
        self._stop = True
        self.thread.join(5.0)
        self.executor.remove_node(self.node)
        self.node.destroy_node()

    def publisher(self, msg_type, topic, depth=10):
        """Create a publisher on topic."""
        return self.node.create_publisher(msg_type, topic, QoSProfile(depth=depth))

    def collect(self, msg_type, topic, depth=100):
        """Create a Collector subscribed to topic."""
        c = Collector()
        self.node.create_subscription(msg_type, topic, c, QoSProfile(depth=depth))
        return c

    def wait_for_subscribers(self, publisher, n=1, timeout=15.0):
        """Wait until the publisher has matched n subscriptions; returns whether it did."""
        return wait_until(lambda: publisher.get_subscription_count() >= n, timeout)

    def wait_for_publishers(self, topic, n=1, timeout=15.0):
        """Wait until n publishers are on topic; returns whether they are."""
        return wait_until(lambda: self.node.count_publishers(topic) >= n, timeout)

    def call(self, srv_type, name, request, timeout=10.0, attempt=2.0):
        """
        Call a service and return its response (None on time-out).

        A request sent before the server has matched the new client's response reader gets
        no response (rmw: "failed to send response (timeout)"), so a request unanswered
        after `attempt` seconds is sent again: only for idempotent services (parameters,
        reset_odometry).
        """
        deadline = time.monotonic() + timeout
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                return None
            while True:
                future = client.call_async(request)
                done = threading.Event()
                future.add_done_callback(lambda f: done.set())
                left = deadline - time.monotonic()
                done.wait(max(0.0, min(attempt, left)))
                if future.done():
                    return future.result()
                client.remove_pending_request(future)
                if time.monotonic() >= deadline:
                    return None
        finally:
            self.node.destroy_client(client)

    def set_parameters(self, node_name, params, timeout=10.0):
        """Set parameters of another node; returns the list of SetParametersResult."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in params.items()])
        response = self.call(SetParameters, node_name + '/set_parameters', request, timeout)
        return None if response is None else list(response.results)

    def get_parameters(self, node_name, names, timeout=10.0):
        """Values of another node's parameters, {name: value}."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        response = self.call(GetParameters, node_name + '/get_parameters',
                             GetParameters.Request(names=list(names)), timeout)
        if response is None:
            return None
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}


def wait_until(predicate, timeout=10.0, period=0.02):
    """Poll predicate until it is true or timeout passes; returns its last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(period)


def diagnostics(collector, name, predicate=lambda v: True, timeout=5.0):
    """
    Return the values of the named node's first status satisfying predicate, or None.

    collector holds /diagnostics messages; values are {key: float, or str if not a number},
    plus '_level' and '_message' of the status.
    """
    def values(msg):
        for s in msg.status:
            if s.name == name:
                out = {kv.key: _number(kv.value) for kv in s.values}
                out['_level'], out['_message'] = s.level, s.message
                return out
        return None

    found = collector.wait_for(lambda m: values(m) is not None and predicate(values(m)),
                               timeout)
    return None if found is None else values(found)


def _number(text):
    try:
        return float(text)
    except ValueError:
        return text
