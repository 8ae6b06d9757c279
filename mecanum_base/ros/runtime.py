"""
rclpy glue for running a node: the executor, spinning in slices, signals, main().

Every executable of the package (and bench/relay.py) runs through main_for or spin, so
they all spin alike and stop alike.
"""

import os
import signal

import rclpy
from rclpy.clock import ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

try:  # rclpy >= 7 (Jazzy); about half the CPU per message of the SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
except ImportError:  # pragma: no cover
    EventsExecutor = None


# How long one spin of the executor lasts [s]: how long a signal may wait to be seen. Ten
# returns to Python a second are lost in a node's own CPU (an idle driver: 1.9 % of a core
# with 1 s slices, 1.8 % with these, on a loaded machine).
SLICE = 0.1


def timer_every(node, timer, period_ns, callback, **kwargs):
    """
    Return a timer of node calling callback every period_ns: timer, its period changed in place.

    None: a new one (kwargs to create_timer: clock=). In place, not re-created: the tick
    already due still comes, where a timer re-created at every change of a storm of
    parameter sets would never fire.
    """
    period_ns = int(period_ns)
    if timer is None:
        return node.create_timer(period_ns * 1e-9, callback, **kwargs)
    if timer.timer_period_ns != period_ns:
        timer.timer_period_ns = period_ns
    return timer


def make_executor(node=None):
    """
    Return the executor the node spins in.

    The EventsExecutor unless MECANUM_BASE_EXECUTOR=single (bench/latency.py compares both),
    this rclpy has none, or the node runs on sim time (use_sim_time) with a timer of the
    ROS clock: this rclpy's EventsExecutor now and then runs such a timer twice at one step
    of /clock and then skips its next period, so a stream of wheel commands on sim time
    would not keep its period (the driver has none on sim time: it polls at each /clock).
    """
    sim_time = node is not None and node.get_parameter('use_sim_time').value and any(
        t.clock.clock_type == ClockType.ROS_TIME for t in node.timers)
    if EventsExecutor is None or sim_time or \
            os.environ.get('MECANUM_BASE_EXECUTOR') == 'single':
        return SingleThreadedExecutor()
    return EventsExecutor()


def spin(node, done=None):
    """
    Spin until Ctrl-C or SIGTERM (or until the future done completes), then clean up.

    The executor is spun in slices of SLICE: in this rclpy the EventsExecutor's untimed
    spin() holds a core at 100 % and does not see SIGINT, and a timed one sees a signal only
    when its slice ends (Python runs the handler then), so a stop waits up to a slice. The
    signals only end the loop;
    the node is destroyed and rclpy shut down after it, so no callback runs on a context
    that is gone (rclpy's own handler shuts the context down under a running callback).
    After a signal ended it, SIGINT and SIGTERM are ignored: the process is stopping, and
    its clean-up (the driver's zero command) runs once and to its end, however many more
    come (a signal left to its default action would end the process by it, code -2).
    """
    executor = make_executor(node)
    executor.add_node(node)
    stop = Future() if done is None else done
    signalled = []

    def on_signal(signum, frame):
        signalled.append(signum)
        if not stop.done():
            stop.set_result(signum)

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        while rclpy.ok() and not stop.done():
            executor.spin_until_future_complete(stop, timeout_sec=SLICE)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_IGN if signalled else handler)
        executor.remove_node(node)
        executor.shutdown()


def _exit_quietly(signum, frame):
    """End the process now, quietly: a signal while it starts up."""
    os._exit(0)


def main_for(node_class):
    """
    Make a console-script main() that runs one node of node_class.

    On SIGINT or SIGTERM the node is destroyed (the driver's destroy_node sends its zero
    wheel command and waits for its delivery, at most a second) and the process exits with
    code 0; more signals while it stops are ignored. While it starts up a signal ends the
    process at once, quietly, code 0. A node that cannot go on ends itself: it sets its
    `exit_code` and completes its Future `ended` (the sim whose physics process died: 1); it
    is destroyed as on a signal, and the process exits with that code.
    """
    def main(args=None):
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, _exit_quietly)
        try:
            node = node_class()
        except KeyboardInterrupt:  # Ctrl-C while starting up: no traceback, exit 0
            rclpy.try_shutdown()
            return
        spin(node, getattr(node, 'ended', None))
        node.destroy_node()
        rclpy.try_shutdown()
        return getattr(node, 'exit_code', 0)
    return main
