"""
Runs of the simulated base with an ideal IMU, for the slip and floor tests (no ROS).

The base (physics.simulated_base) is driven by wheel setpoints of the inverse kinematics;
its wheel feedback every 10 ms goes to a FeedbackPath, and every 5 ms an ideal IMU sample
to it as well: the body's mean yaw rate over the sample's period (the heading it turned,
over the period), and its mean inertial acceleration of base_link (the change of its
velocity in the plane, turned into the body's axes at the period's middle): as the
simulated IMU (physics/imu.py), the mean of each over the period before the stamp.
Optional white noise and constant biases per axis, seeded.
"""

from dataclasses import dataclass, field
import math

from mecanum_base.core.feedback import FeedbackPath, Sample
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.params import BY_NAME
from mecanum_base.core.slip import ImuSample
from mecanum_base.physics.simulated_base import SimulatedBase
import numpy as np

JOINTS = BY_NAME['wheel_joint_names'].default
GEOMETRY = tuple(BY_NAME[n].default for n in ('wheel_radius', 'half_track_width',
                                              'half_wheelbase'))
# The demo's path (tools/demo.py): (name, seconds, twist), after a second at rest.
PATH = (('forward', 4.0, (0.3, 0.0, 0.0)), ('sideways', 4.0, (0.0, -0.3, 0.0)),
        ('rotation', 4.0, (0.0, 0.0, 0.8)), ('combined', 6.0, (0.2, 0.15, 0.4)),
        ('stop', 1.0, (0.0, 0.0, 0.0)))
STEP_NS = 5_000_000     # the IMU's period; the wheel feedback's is two of them


@dataclass
class Run:
    """What a run gave: the odometry, the truth, and what the detector said per interval."""

    odometry: FeedbackPath
    truth: object                       # the true pose (odometry.Odometry)
    motions: list = field(default_factory=list)
    true_slip: list = field(default_factory=list)   # (t_ns, wheels' twist - true twist)
    residual_peak: float = 0.0
    worst: float = 0.0                  # the largest position error of the odometry [m]
    accel_peak: float = 0.0             # the largest true acceleration change a period

    def error(self):
        """Return (position error m, heading error rad) of the odometry at the end."""
        p, t = self.odometry.pose, self.truth
        return math.hypot(p.x - t.x, p.y - t.y), math.remainder(p.yaw - t.yaw, 2 * math.pi)


def drive(path=PATH, model='roller_contact', mu=0.3, imu=True, noise=(0.0, 0.0),
          bias=(0.0, 0.0, 0.0), seed=0, imu_pose=(0.0, 0.0, 0.0, 0.0), rest=1.0, sim=None,
          on_motion=None):
    """
    Drive the base through path; return a Run.

    noise (accelerometer, gyro): std of one sample [m/s^2, rad/s]; bias (x, y, gyro) in the
    IMU's axes; imu_pose [x, y, z, yaw] of the IMU in base_link. on_motion(motion, sim):
    called for each interval the detector judged.
    """
    sim = sim or SimulatedBase(dynamics_model=model, friction_coefficient=mu)
    kin = MecanumKinematics(*GEOMETRY)
    odom = FeedbackPath(kin, JOINTS, 500_000_000, 30.0, imu=imu, imu_pose=imu_pose)
    run = Run(odom, sim.pose)
    rng = np.random.default_rng(seed)
    px, py, _, yaw_imu = imu_pose
    c_i, s_i = math.cos(yaw_imu), math.sin(yaw_imu)
    schedule, start = [], rest
    for _, seconds, twist in path:
        schedule.append((start, twist))
        start += seconds
    steps = sim.period_steps // 2   # physics steps per IMU period
    t_ns = 0
    last = None
    last_accel = np.zeros(2)

    def world_velocity():
        """Return the IMU point's velocity in the plane (world axes), and the heading."""
        vx, vy, wz = sim.twist
        vx, vy = vx - wz * py, vy + wz * px
        c, s = math.cos(sim.pose.yaw), math.sin(sim.pose.yaw)
        return np.array([c * vx - s * vy, s * vx + c * vy]), sim.pose.yaw

    def judged():
        for m in odom.detector.motions:
            run.motions.append(m)
            if on_motion is not None:
                on_motion(m, sim)

    last = world_velocity()
    for i in range(int(round(start / (STEP_NS * 1e-9)))):
        t = i * STEP_NS * 1e-9
        twist = (0.0, 0.0, 0.0)
        for begin, tw in schedule:
            if t >= begin:
                twist = tw
        sim.set_setpoint(kin.inverse(*twist))
        sim.advance(steps)
        t_ns += STEP_NS
        turned = last[1]
        v, yaw = world_velocity()
        a_world = (v - last[0]) / (STEP_NS * 1e-9)
        mid = yaw - 0.5 * math.remainder(yaw - last[1], 2 * math.pi)
        c, s = math.cos(mid), math.sin(mid)
        a = np.array([c * a_world[0] + s * a_world[1], -s * a_world[0] + c * a_world[1]])
        run.accel_peak = max(run.accel_peak, float(np.hypot(*(a - last_accel))))
        last, last_accel = (v, yaw), a
        if imu:
            ax, ay = c_i * a[0] + s_i * a[1], -s_i * a[0] + c_i * a[1]   # into the IMU's axes
            gyro = math.remainder(yaw - turned, 2 * math.pi) / (STEP_NS * 1e-9)
            odom.imu(ImuSample(t_ns, gyro + bias[2] + rng.normal(0.0, noise[1]),
                               ax + bias[0] + rng.normal(0.0, noise[0]),
                               ay + bias[1] + rng.normal(0.0, noise[0])), t_ns)
            judged()
        if i % 2 == 1:
            q, w, u = sim.feedback()
            odom.update(Sample(t_ns, JOINTS, list(q), list(w), list(u)), t_ns)
            judged()
            run.residual_peak = max(run.residual_peak, abs(odom.slip))
            run.worst = max(run.worst, run.error()[0])
            wheels = kin.forward(w)
            run.true_slip.append((t_ns, tuple(wheels - np.asarray(sim.twist))))
    return run
