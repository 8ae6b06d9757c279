"""
mecanum_sim: wheel speed commands -> ESCs + a dynamic model -> wheel feedback; one base or a fleet.

One base (robots empty): its topics are the node's own (wheel_commands, wheel_states,
ground_truth, imu). A fleet (robots: [robot1, robot2, ...]): each base's topics under its name
(robot1/wheel_states), its frames with the prefix robot1/, its values `robot1.<parameter>`
where given (else the shared ones), its own status on /diagnostics; all stepped together
on one clock (fleet.Fleet), one /clock. As fast as it can (real_time_factor 0), the fleet
steps in a process of its own (fleet_process.FleetProcess) while the node publishes.
"""

import math
import os
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from mecanum_base.core.clock_watch import ClockWatch
from mecanum_base.core.frames import frame_ids, with_prefix
from mecanum_base.core.params import SIM
from mecanum_base.core.stamps import set_stamp
from mecanum_base.io.wire import ClockWire, ImuWire, JointStateWire, OdometryWire
from mecanum_base.physics.contact import GRAVITY
from mecanum_base.physics.fleet import Fleet, PER_ROBOT, SHARED
from mecanum_base.physics.fleet_process import FleetProcess, WorkerError
from mecanum_base.physics.imu import covariances
from mecanum_base.ros.parameters import declare_schema, plain
from mecanum_base.ros.reporting import BadInput, diagnostic_status, sole_publisher, started
from mecanum_base.ros.runtime import main_for
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

_CHUNK = 0.02  # longest a tick computes before the executor gets to run [wall s]
_WATCH_PERIOD = 0.05  # how often the steady watchdog looks at the node clock [wall s]
# A robot's own values: the model's, its frames, its start. The rest is the fleet's.
_OWN = PER_ROBOT + ('tf_frame_prefix', 'odom_frame_id', 'base_frame_id', 'command_timeout',
                    'wheel_joint_names')
_TIMING = SHARED + ('real_time_factor',)  # a change of these re-times the tick


# A command timeout of simulated time can end between every two commands of a sender on the
# wall clock (as fast as it can, a sim runs tens of times real time): its line at most so
# often [s of wall time], with the count (/diagnostics `watchdog_trips` counts every one).
TRIP_LOG_PERIOD = 2.0


class _Robot:
    """One base of the node: its topics, its feedback messages as bytes, what it counts."""

    def __init__(self, node, index, name):
        self.index, self.name = index, name
        self.prefix = name + '/' if name else ''
        self.bad = BadInput(node.get_logger(), ('command_length', 'nan_command'))
        self.last_command = None   # sim time of the last good command
        self.watchdog_trips = 0
        self.trip_logged = -math.inf  # wall time of the last trip logged [s] (time.monotonic)
        self.status_name = node.get_fully_qualified_name() + (': ' + name if name else '')
        node.create_subscription(Float64MultiArray, self.prefix + 'wheel_commands',
                                 self.on_command, 10)
        self.states_pub = node.create_publisher(JointState, self.prefix + 'wheel_states', 10)
        self.truth_pub = node.create_publisher(Odometry, self.prefix + 'ground_truth', 10)
        self.imu_pub = node.create_publisher(Imu, self.prefix + 'imu', 10)
        # Serialized once and refilled every period (wire): a message converted and
        # serialized by rclpy costs more than the physics of the period.
        self.states_wire = self.truth_wire = self.imu_wire = None
        self.node = node
        self.diag_mark = None
        self.slip_mark = None

    def configure(self, p):
        """Take the robot's values: its messages are laid out again when names or frames change."""
        self.p = p
        names = tuple(p['wheel_joint_names'])
        if self.states_wire is None or self.states_wire.names != names:
            self.states_wire = JointStateWire(names)
        frames = frame_ids(p)
        if self.truth_wire is None or \
                (self.truth_wire.frame_id, self.truth_wire.child_frame_id) != frames:
            self.truth_wire = OdometryWire(*frames)
        gyro, accel = covariances(p, 1.0 / p['physics_rate'])
        imu = (with_prefix(p['tf_frame_prefix'], 'imu_link'), tuple(gyro), tuple(accel),
               p['imu_orientation'], accel[0] / GRAVITY ** 2)
        if self.imu_wire is None or self.imu_wire.key != imu:
            self.imu_wire = ImuWire(*imu)

    def on_command(self, msg):
        """Take one wheel_commands: four finite speeds, or a count of bad input."""
        w = msg.data.tolist()
        if len(w) != 4:
            self.bad('command_length', 'wheel_commands with %d values, not 4' % len(w))
        elif not all(math.isfinite(x) for x in w):
            self.bad('nan_command', 'wheel_commands with a NaN or infinite value %r' % (w,))
        else:
            fleet = self.node.fleet
            fleet.set_setpoint(self.index, w)
            self.last_command = fleet.time


class MecanumSim(Node):
    """The simulated bases: thin glue around fleet.Fleet, its time and its topics."""

    def __init__(self):
        super().__init__('mecanum_sim')
        self.fleet = self.timer = None
        self.timing = None
        self.ended, self.exit_code = Future(), 0  # completed when the node cannot go on
        self.p = declare_schema(self, SIM, self._configure, self._scopes)
        self.own_time = self.p['publish_clock']
        # Owning time, the sim paces itself on the wall; otherwise it follows the node clock.
        self.pace_clock = Clock(clock_type=ClockType.STEADY_TIME) if self.own_time \
            else self.get_clock()
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        # what a tick left due (its chunk of wall time spent), taken on the wall clock
        self._catch_up = self.create_timer(0.001, self._tick, clock=self.steady)
        self._catch_up.cancel()
        self.clock_wire = ClockWire()
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', 10) if self.own_time \
            else None
        self.robots = [_Robot(self, i, name)
                       for i, name in enumerate(self.p['robots'] or [''])]
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.clock_watch = ClockWatch(0)
        self.clock_stopped = False
        self._configure()
        self._diag_wall = time.monotonic()
        self._diag_sim = self.fleet.time
        counts = self.fleet.counts()
        for r in self.robots:
            r.diag_mark = int(counts.saturated_steps[r.index])
            r.slip_mark = counts.slip_steps[r.index].copy()
        # Diagnostics and the clock watch run on the wall's steady clock: they go on when
        # the node clock stops (use_sim_time, and no /clock moves it).
        self.create_timer(1.0, self._publish_diagnostics, clock=self.steady)
        if not self.own_time:
            self.create_timer(_WATCH_PERIOD, self._watch_clock, clock=self.steady)
        rules = []
        for r in self.robots:
            rules += [sole_publisher(r.prefix + 'wheel_states',
                                     'mecanum_sim or wheel feedback node'),
                      sole_publisher(r.prefix + 'wheel_commands', 'mecanum_driver')]
        if self.own_time:  # a second simulation owning the time: /clock steps back and forth
            rules.append(sole_publisher('/clock', 'simulation owning the time'))
        fleet = ', a fleet of %d (%s)' % (len(self.robots), ', '.join(self.p['robots'])) \
            if self.p['robots'] else ''
        self.topic_watch = started(self, 'time from %s%s' % (
            'its own /clock at real_time_factor %g' % self.p['real_time_factor']
            if self.own_time else 'the node clock', fleet), rules,
            self._stamp_ns)  # every status of the sim on its simulated time

    @staticmethod
    def _scopes(values):
        """Each robot's own values, `<robot>.<parameter>` (ros/parameters.py: declare_schema)."""
        return {name: _OWN for name in values['robots']}

    # Parameters ------------------------------------------------------------------------

    def _robot_values(self, p, name):
        """Return one robot's values: its own where set (not None), else the shared ones."""
        out = dict(p)
        if name:
            out['tf_frame_prefix'] = name  # its frames: robot1/odom, robot1/base_link
            for key in _OWN:
                own = p.get(name + '.' + key)
                if own is not None:
                    out[key] = own
        return out

    def _configure(self):
        """
        Take the parameters: only what changed is applied.

        A set that changes no value changes nothing. A model value (a gain, a limit)
        reconfigures the running model of the bases it is for, in place: their state, the
        time and the tick go on. The tick is re-timed only when its period changes
        (physics_rate, feedback_rate, real_time_factor), and the time re-anchored only then.
        """
        p = {name: plain(self.get_parameter(name).value) for name in self.p}
        p['robots'] = p['robots'] or []
        self.p = p
        per_robot = [self._robot_values(p, r.name) for r in self.robots]
        if self.fleet is None:
            self.fleet = Fleet([{k: v[k] for k in PER_ROBOT + SHARED} for v in per_robot])
        else:
            for r, values in zip(self.robots, per_robot):
                self.fleet.configure(r.index, **{k: values[k] for k in PER_ROBOT + SHARED})
        for r, values in zip(self.robots, per_robot):
            r.configure(values)
        self.clock_watch.configure(round(min(v['command_timeout'] for v in per_robot) * 1e9))
        timing = tuple(p[k] for k in _TIMING)
        if timing != self.timing:
            self.timing = timing
            self._retime()

    def _retime(self):
        """(Re)create the tick for the feedback period and tie the time to the pacing clock."""
        self.rate = self.p['real_time_factor'] if self.own_time else 1.0
        self._place_fleet()
        self._anchor()
        period = self.fleet.period_steps * self.fleet.h
        # A slow real_time_factor (1e-12 is accepted) makes the period long past what a timer
        # holds; _tick steps what is due by the clock, so waking every 0.1 s at least is free.
        period = min(period / self.rate, 0.1) if self.rate > 0.0 else 0.001
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(period, self._tick, clock=self.pace_clock)

    def _place_fleet(self):
        """
        As fast as it can (real_time_factor 0, owning the time), the fleet steps in a process.

        Its own process (fleet_process.FleetProcess), on a machine of more than one core:
        there the physics of the next periods and the publishing of the last overlap. Paced
        (or on one core), it steps here, where a period's work is a small part of its time.
        Moving it back, the periods the process has sent are published first.
        """
        apart = self.own_time and self.rate == 0.0 and (os.cpu_count() or 1) > 1
        process = self.fleet.separate
        if apart and not process:
            self.fleet = FleetProcess(self.fleet)
        elif process and not apart:
            worker = self.fleet
            try:
                fleet = worker.take_back()
            except WorkerError as e:
                return self._physics_died(e)
            while worker.queued():
                worker.advance()
                self._publish_feedback()
            self.fleet = fleet

    def destroy_node(self):
        """End the physics process, if the fleet steps in one; destroy the node."""
        if self.fleet is not None:
            self.fleet.close()
        super().destroy_node()

    def _anchor(self):
        """Tie the simulated time to the pacing clock from now on."""
        self._anchor_ns = self.pace_clock.now().nanoseconds
        self._anchor_sim = self.fleet.time

    # Time and physics ------------------------------------------------------------------

    def _tick(self):
        try:
            self._step()
        except WorkerError as e:
            self._physics_died(e)

    def _physics_died(self, error):
        """
        End the node: its physics process is gone (killed, or failed), one FATAL line, code 1.

        The bases' state went with the process; carrying on from the last period published
        would start them again from a state the process had moved on from. Its drivers'
        watchdogs stop their wheels: the /clock stops, and a command times out on the wall.
        """
        if self.ended.done():
            return
        self.timer.cancel()
        self._catch_up.cancel()
        lines = str(error).splitlines()
        for line in lines[1:]:  # the worker's own traceback, if it failed (not killed)
            self.get_logger().error(line)
        self.get_logger().fatal('%s: mecanum_sim stops, exit code 1 (the bases stop with it; '
                                'their drivers time their commands out on the wall clock)'
                                % lines[0].rstrip(':'))
        self.exit_code = 1
        self.ended.set_result(1)

    def _step(self):
        fleet, start, clock = self.fleet, time.monotonic(), time.monotonic
        as_fast_as_possible = self.rate == 0.0
        elapsed = (self.pace_clock.now().nanoseconds - self._anchor_ns) * 1e-9
        target = math.inf if as_fast_as_possible else self._anchor_sim + elapsed * self.rate
        if not as_fast_as_possible and abs(target - fleet.time) > 1.0:
            self._anchor()  # over a second behind, or the clock jumped: carry on from here
            return
        period = fleet.period_steps * fleet.h
        ok, n = self.context.ok, 0
        while fleet.time + period <= target + 1e-9 and clock() - start < _CHUNK:
            n += 1
            if n % 16 == 0 and not ok():  # Ctrl-C may end the context during the loop
                return
            self._watchdog()
            fleet.advance()
            self._publish_feedback()
        # Periods still due after a chunk: the rest soon, on the wall. A clock that then
        # stands still (the last /clock of a run) fires the tick no more.
        if not as_fast_as_possible and fleet.time + period <= target + 1e-9:
            self._catch_up.reset()
        else:
            self._catch_up.cancel()

    def _watchdog(self):
        now = self.fleet.time
        for r in self.robots:
            timeout = r.p['command_timeout']
            if (r.last_command is not None and timeout > 0.0
                    and now - r.last_command > timeout):
                self._trip(r, 'no wheel_commands for %g s: setpoints to zero' % timeout)

    def _trip(self, robot, why=None):
        """Trip the ESC failsafe of one base: setpoints to zero, counted (and logged, with why)."""
        self.fleet.stop(robot.index)
        robot.last_command = None
        robot.watchdog_trips += 1
        now = time.monotonic()  # logged at most every TRIP_LOG_PERIOD of wall time, per base
        if why is not None and now - robot.trip_logged >= TRIP_LOG_PERIOD:
            robot.trip_logged = now
            self.get_logger().info('%s%s (watchdog_trips: %d so far)' % (
                robot.prefix, why, robot.watchdog_trips))

    def _watch_clock(self):
        """
        Run the command timeout on the wall: the node clock stopped while wheels are commanded.

        Under use_sim_time with no /clock moving it (its source died, or never started), the
        tick does not run and no timeout counted in it ends: after command_timeout of wall
        time without the clock moving, every commanded base's setpoints go to zero. Logged
        once; /diagnostics says ERROR 'clock stopped' until the clock moves again. A clock
        that stands still while nothing is commanded (before the first /clock) is no fault.
        """
        steady = self.steady.now().nanoseconds
        stopped = self.clock_watch.update(self.get_clock().now().nanoseconds, steady)
        commanded = [r for r in self.robots if r.last_command is not None]
        if stopped and commanded:
            if not self.clock_stopped:
                self.get_logger().error(
                    'the clock stopped: no /clock for %.2f s of wall time; setpoints of the '
                    'commanded bases to zero' % self.clock_watch.stalled_for(steady))
            self.clock_stopped = True
            for r in commanded:
                self._trip(r)  # logged once, above
        elif self.clock_stopped and not stopped:
            self.get_logger().info('the clock moves again')
            self.clock_stopped = False

    def _stamp_ns(self, t=None):
        """
        Return a simulated time as a stamp [ns]: /clock's when owning it, else the node's.

        t: the simulated time [s] (default: the fleet's now).
        """
        t = self.fleet.time if t is None else t
        if self.own_time:
            return round(t * 1e9)
        return self._anchor_ns + round((t - self._anchor_sim) * 1e9)

    def _publish_feedback(self):
        """
        Publish the period's feedback, every message as its bytes (wire), one stamp.

        First the IMU readings of the period, each at the end of its interval.
        """
        fleet, ns = self.fleet, self._stamp_ns()
        if self.clock_pub is not None:
            self.clock_pub.publish(self.clock_wire.message(ns))
        readings = fleet.take_imu()
        if len(readings):
            robots = self.robots
            for i, t, gyro, accel, yaw, var in zip(
                    readings.robot.tolist(), readings.time.tolist(),
                    readings.angular_velocity.tolist(),
                    readings.linear_acceleration.tolist(), readings.yaw.tolist(),
                    readings.yaw_variance.tolist()):
                r = robots[i]
                r.imu_pub.publish(r.imu_wire.message(self._stamp_ns(t), gyro, accel, yaw, var))
        positions, velocities, efforts = (a.tolist() for a in fleet.feedback())
        poses, twists = fleet.poses().tolist(), fleet.twists().tolist()
        for r in self.robots:
            i = r.index
            r.states_pub.publish(r.states_wire.message(ns, positions[i], velocities[i],
                                                       efforts[i]))
            r.truth_pub.publish(r.truth_wire.message(ns, *poses[i], *twists[i]))

    # Diagnostics -----------------------------------------------------------------------

    def _publish_diagnostics(self):
        fleet, now = self.fleet, time.monotonic()
        sim0, wall0 = self._diag_sim, self._diag_wall
        self._diag_sim, self._diag_wall = fleet.time, now
        steps = max(1.0, (fleet.time - sim0) / fleet.h)
        rtf = (fleet.time - sim0) / max(now - wall0, 1e-9)
        counts, peaks = fleet.counts(), fleet.take_slip_peaks().tolist()
        msg = DiagnosticArray(status=[self._status(r, rtf, steps, counts, peaks[r.index])
                                      for r in self.robots])
        set_stamp(msg.header.stamp, self._stamp_ns())
        self.diag_pub.publish(msg)

    def _status(self, robot, rtf, steps, counts, peaks):
        """Build one base's status: its time, saturation, commands, bad input and slip."""
        saturated = int(counts.saturated_steps[robot.index])
        slipped = counts.slip_steps[robot.index]
        sat0, robot.diag_mark = robot.diag_mark, saturated
        values = {
            'sim_time': self.fleet.time,
            'real_time_factor': rtf,
            'saturated_fraction': (saturated - sat0) / steps,
            'saturated_steps': saturated,
            'command_age': -1.0 if robot.last_command is None
            else self.fleet.time - robot.last_command,
            'watchdog_trips': robot.watchdog_trips,
            'bad_input_count': robot.bad.total,
        }
        if not self.own_time:
            values['clock_stalled'] = self.clock_watch.stalled_for(self.steady.now().nanoseconds)
        values.update(('bad_input.' + k, v) for k, v in sorted(robot.bad.counts.items()))
        values.update(self._slip_values(robot, slipped, peaks, steps))
        level = DiagnosticStatus.WARN if robot.bad.total else DiagnosticStatus.OK
        message = '%d bad inputs ignored' % robot.bad.total if robot.bad.total else 'ok'
        if self.clock_stopped:
            level, message = DiagnosticStatus.ERROR, 'clock stopped, ' + message
        if values['saturated_fraction'] > 0.0:
            message += ', wheel torque saturated'
        if any(slipped != robot.slip_mark):
            message += ', wheels slipping'
        robot.slip_mark = slipped.copy()
        return diagnostic_status(robot.status_name, level, message, values)

    @staticmethod
    def _slip_values(robot, slipped, peaks, steps):
        """
        Report per wheel the slip speed along the roller axis and the share of steps slipping.

        <joint>.slip_speed is the largest |slip| since the last report [m/s] (paper: the
        null mode's rim speed now; rigid_body: 0); <joint>.slip_fraction the share of the
        physics steps since then in which that contact slid at its friction limit.
        """
        fraction = (slipped - robot.slip_mark) / steps
        values = {'dynamics_model': robot.p['dynamics_model']}
        for name, speed, share in zip(robot.p['wheel_joint_names'], peaks, fraction.tolist()):
            values[name + '.slip_speed'] = speed
            values[name + '.slip_fraction'] = share
        return values


main = main_for(MecanumSim)

if __name__ == '__main__':
    main()
