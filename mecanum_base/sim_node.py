"""mecanum_sim: wheel speed commands -> ESCs + a dynamic model -> wheel feedback."""

import math
import time

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .frames import frame_ids
from .params import SIM
from .ros_common import BadInput, diagnostic_status, sole_publisher, started
from .ros_params import declare_schema
from .ros_runtime import main_for
from .simulated_base import NAMES, SimulatedBase
from .stamps import set_stamp

_CHUNK = 0.02  # longest a tick computes before the executor gets to run [wall s]


class MecanumSim(Node):
    """The simulated base: thin glue around SimulatedBase, its time and its topics."""

    def __init__(self):
        super().__init__('mecanum_sim')
        self.bad = BadInput(self.get_logger(), ('command_length', 'nan_command'))
        self.sim = self.timer = None
        self.last_command = None       # sim time of the last good command
        self.watchdog_trips = 0
        self.p = declare_schema(self, SIM, self._configure)
        self.own_time = self.p['publish_clock']
        # Owning time, the sim paces itself on the wall; otherwise it follows the node clock.
        self.pace_clock = Clock(clock_type=ClockType.STEADY_TIME) if self.own_time \
            else self.get_clock()
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', 10) if self.own_time \
            else None
        self.create_subscription(Float64MultiArray, 'wheel_commands', self._on_command, 10)
        self.states_pub = self.create_publisher(JointState, 'wheel_states', 10)
        self.truth_pub = self.create_publisher(Odometry, 'ground_truth', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._configure()
        self._diag_mark = (time.monotonic(), self.sim.time, self.sim.saturated_steps)
        self._slip_mark = self.sim.slip_steps.copy()
        self.create_timer(1.0, self._publish_diagnostics, clock=self.pace_clock)
        self.topic_watch = started(self, 'time from %s' % (
            'its own /clock at real_time_factor %g' % self.p['real_time_factor']
            if self.own_time else 'the node clock'), [
            sole_publisher('wheel_states', 'mecanum_sim or wheel feedback node'),
            sole_publisher('wheel_commands', 'mecanum_driver')]
            + ([sole_publisher('/clock', 'simulation owning the time')] if self.own_time
               else []))

    def _configure(self):
        p = self.p = {name: self.get_parameter(name).value for name in self.p}
        model = {name: p[name] for name in NAMES}
        if self.sim is None:
            self.sim = SimulatedBase(**model)
        else:
            self.sim.configure(**model)
        self._states = JointState(name=list(p['wheel_joint_names']))
        self._truth = Odometry()
        self._truth.header.frame_id, self._truth.child_frame_id = frame_ids(p)
        self.rate = p['real_time_factor'] if self.own_time else 1.0
        self._anchor()
        period = self.sim.period_steps * self.sim.h
        # A slow real_time_factor (1e-12 is accepted) makes the period long past what a timer
        # holds; _tick steps what is due by the clock, so waking every 0.1 s at least is free.
        period = min(period / self.rate, 0.1) if self.rate > 0.0 else 0.001
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(period, self._tick, clock=self.pace_clock)

    def _anchor(self):
        """Tie the simulated time to the pacing clock from now on."""
        self._anchor_ns = self.pace_clock.now().nanoseconds
        self._anchor_sim = self.sim.time

    # Commands --------------------------------------------------------------------------

    def _on_command(self, msg):
        w = list(msg.data)
        if len(w) != 4:
            self.bad('command_length', 'wheel_commands with %d values, not 4' % len(w))
        elif not all(math.isfinite(x) for x in w):
            self.bad('nan_command', 'wheel_commands with a NaN or infinite value %r' % (w,))
        else:
            self.sim.set_setpoint(w)
            self.last_command = self.sim.time

    # Time and physics ------------------------------------------------------------------

    def _tick(self):
        sim, start = self.sim, time.monotonic()
        as_fast_as_possible = self.rate == 0.0
        elapsed = (self.pace_clock.now().nanoseconds - self._anchor_ns) * 1e-9
        target = math.inf if as_fast_as_possible else self._anchor_sim + elapsed * self.rate
        if not as_fast_as_possible and abs(target - sim.time) > 1.0:
            self._anchor()  # over a second behind, or the clock jumped: carry on from here
            return
        period = sim.period_steps * sim.h
        while (sim.time + period <= target + 1e-9 and time.monotonic() - start < _CHUNK
               and self.context.ok()):  # Ctrl-C may end the context during the loop
            self._watchdog()
            sim.advance()
            self._publish_feedback()

    def _watchdog(self):
        timeout = self.p['command_timeout']
        if (timeout > 0.0 and self.last_command is not None
                and self.sim.time - self.last_command > timeout):
            self.sim.set_setpoint([0.0] * 4)  # the ESC failsafe
            self.last_command = None
            self.watchdog_trips += 1
            self.get_logger().info('no wheel_commands for %g s: setpoints to zero' % timeout)

    def _stamp(self):
        """Return the simulated time as a stamp: /clock's when owning time, else the node's."""
        if self.own_time:
            ns = round(self.sim.time * 1e9)
        else:
            ns = self._anchor_ns + round((self.sim.time - self._anchor_sim) * 1e9)
        return set_stamp(TimeMsg(), ns)

    def _publish_feedback(self):
        sim, stamp = self.sim, self._stamp()
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=stamp))
        states, truth = self._states, self._truth  # reused: building an Odometry is slow
        positions, velocities, efforts = sim.feedback()
        states.position, states.velocity = positions.tolist(), velocities.tolist()
        states.effort, states.header.stamp = efforts.tolist(), stamp
        self.states_pub.publish(states)
        truth.header.stamp, pose, twist = stamp, truth.pose.pose, truth.twist.twist
        pose.position.x, pose.position.y = sim.pose.x, sim.pose.y
        q = pose.orientation
        q.x, q.y, q.z, q.w = sim.pose.quaternion
        twist.linear.x, twist.linear.y, twist.angular.z = sim.twist.tolist()
        self.truth_pub.publish(truth)

    # Diagnostics -----------------------------------------------------------------------

    def _publish_diagnostics(self):
        sim, now = self.sim, time.monotonic()
        wall0, sim0, sat0 = self._diag_mark
        self._diag_mark = (now, sim.time, sim.saturated_steps)
        steps = max(1.0, (sim.time - sim0) / sim.h)
        values = {
            'sim_time': sim.time,
            'real_time_factor': (sim.time - sim0) / max(now - wall0, 1e-9),
            'saturated_fraction': (sim.saturated_steps - sat0) / steps,
            'saturated_steps': sim.saturated_steps,
            'command_age': -1.0 if self.last_command is None else sim.time - self.last_command,
            'watchdog_trips': self.watchdog_trips,
            'bad_input_count': self.bad.total,
        }
        values.update(('bad_input.' + k, v) for k, v in sorted(self.bad.counts.items()))
        values.update(self._slip_values(steps))
        level = DiagnosticStatus.WARN if self.bad.total else DiagnosticStatus.OK
        message = '%d bad inputs ignored' % self.bad.total if self.bad.total else 'ok'
        if values['saturated_fraction'] > 0.0:
            message += ', wheel torque saturated'
        if any(self.sim.slip_steps != self._slip_mark):
            message += ', wheels slipping'
        self._slip_mark = self.sim.slip_steps.copy()
        msg = DiagnosticArray(status=[diagnostic_status(
            self.get_fully_qualified_name(), level, message, values)])
        msg.header.stamp = self._stamp()
        self.diag_pub.publish(msg)

    def _slip_values(self, steps):
        """
        Report per wheel the slip speed along the roller axis and the share of steps slipping.

        <joint>.slip_speed is the largest |slip| since the last report [m/s] (paper: the
        null mode's rim speed now; rigid_body: 0); <joint>.slip_fraction the share of the
        physics steps since then in which that contact slid at its friction limit.
        """
        sim = self.sim
        now = np.abs(sim.slip_speed)
        peak, sim.slip_peak = np.maximum(sim.slip_peak, now), np.zeros(4)
        fraction = (sim.slip_steps - self._slip_mark) / steps
        values = {'dynamics_model': sim.p['dynamics_model']}
        for name, speed, share in zip(self.p['wheel_joint_names'], peak.tolist(),
                                      fraction.tolist()):
            values[name + '.slip_speed'] = speed
            values[name + '.slip_fraction'] = share
        return values


main = main_for(MecanumSim)

if __name__ == '__main__':
    main()
