"""
fleet_process.FleetProcess: a Fleet stepped in a worker process gives what it gives here.

Each case steps a FleetProcess and a Fleet of the same bases side by side and compares every
period's time, feedback, poses and twists with ==, bit for bit. What is asked of the
process (setpoints, new values) goes to the worker with the credit the node grants as it
starts taking a batch, and takes effect as that credit's batch starts: asked before the
node takes the first period of batch j (periods j*B+1 ... j*B+B, B the batch), from batch
j + ahead on. The reference Fleet is asked at that period: the schedule is deterministic,
however fast the worker runs.
"""

import os
import signal

from mecanum_base.physics.fleet import Fleet
from mecanum_base.physics.fleet_process import FleetProcess, WorkerError
import numpy as np
import pytest

# the worker is a process
pytestmark = pytest.mark.integration

MODELS = [{'dynamics_model': 'paper'},
          {'dynamics_model': 'rigid_body', 'actual_wheel_radius_scale': [1.01, 1, 1, 0.99]},
          {'dynamics_model': 'roller_contact', 'friction_coefficient': 0.3,
           'encoder_ticks_per_rev': 2048, 'feedback_noise_std': 0.02, 'noise_seed': 3}]
BATCH, AHEAD = 4, 2


def assert_same_period(ours, ref):
    assert ours.time == ref.time
    for a, b in zip(ours.feedback(), ref.feedback()):
        assert np.array_equal(a, b)
    assert np.array_equal(ours.poses(), ref.poses())
    assert np.array_equal(ours.twists(), ref.twists())


@pytest.fixture
def worker():
    made = []

    def make(robots, **kwargs):
        made.append(FleetProcess(Fleet([dict(p) for p in robots]), **kwargs))
        return made[-1]
    yield make
    for w in made:
        w.close()


@pytest.mark.parametrize('robots', [MODELS[:1], MODELS[1:2], MODELS[2:],
                                    MODELS * 3 + MODELS[1:2] * 8],
                         ids=['paper', 'rigid_body', 'roller_contact', 'mixed fleet of 17'])
def test_the_worker_steps_what_the_fleet_steps_with_what_it_is_asked(worker, robots):
    ours = worker(robots, batch=BATCH, ahead=AHEAD)
    ref = Fleet([dict(p) for p in robots])
    rng = np.random.default_rng(len(robots))
    asks = {}  # period of the reference -> what to ask it then
    for k in range(1, 30 * BATCH + 1):
        if (k - 1) % BATCH == 0 and k > 1:  # taking the first period of batch j
            j = (k - 1) // BATCH
            if j % 3 == 1:
                i = int(rng.integers(len(robots)))
                w = rng.uniform(-12.0, 12.0, 4)
                ours.set_setpoint(i, w)
                asks.setdefault((j + AHEAD) * BATCH + 1, []).append(('setpoint', i, w))
            if j == 10:
                ours.configure(0, esc_kp=0.2, max_wheel_torque=0.8)
                asks.setdefault((j + AHEAD) * BATCH + 1, []).append(
                    ('configure', 0, {'esc_kp': 0.2, 'max_wheel_torque': 0.8}))
            if j == 20:
                ours.stop(len(robots) - 1)
                asks.setdefault((j + AHEAD) * BATCH + 1, []).append(
                    ('setpoint', len(robots) - 1, np.zeros(4)))
        for name, i, value in asks.pop(k, []):
            if name == 'setpoint':
                ref.set_setpoint(i, value)
            else:
                ref.configure(i, **value)
        ours.advance()
        ref.advance()
        assert_same_period(ours, ref)
    assert np.array_equal(ours.counts().saturated_steps, ref.counts().saturated_steps)
    assert np.array_equal(ours.counts().slip_steps, ref.counts().slip_steps)


def test_slip_peaks_are_the_largest_since_the_last_take(worker):
    robots = [dict(MODELS[2], feedback_noise_std=0.0)]
    ours = worker(robots, batch=BATCH, ahead=AHEAD)
    ref = Fleet([dict(p) for p in robots])
    w = 30.0 * np.array([1.0, 1.0, -1.0, -1.0])  # the null mode: every contact scrubs
    ours.set_setpoint(0, w)
    peaks = np.zeros(4)
    for k in range(1, 12 * BATCH + 1):
        if k == AHEAD * BATCH + 1:
            ref.set_setpoint(0, w)
        ours.advance()
        ref.advance()
        if k % BATCH == 0:  # the worker takes its peaks after each batch
            peaks = np.maximum(peaks, ref.take_slip_peaks())
        if k == 6 * BATCH:
            got = ours.take_slip_peaks()
            assert np.array_equal(got, peaks) and got.min() > 0.0
            peaks = np.zeros(4)
    assert np.array_equal(ours.take_slip_peaks(), peaks)
    assert ours.counts().slip_steps.min() > 0


def test_take_back_returns_the_fleet_after_the_periods_still_queued(worker):
    robots = MODELS
    ours = worker(robots, batch=BATCH, ahead=AHEAD)
    ref = Fleet([dict(p) for p in robots])
    for fleet in (ours, ref):
        fleet.set_setpoint(1, [5.0, 4.0, 5.0, 4.0])
    for _ in range(BATCH + 1):
        ours.advance()
    ours.configure(2, esc_ki=3.0)  # asked after the last credit: goes with the return
    fleet = ours.take_back()
    queued = ours.queued()
    assert fleet.time == pytest.approx(ours.time + queued * ours.h * ours.period_steps)
    while ours.queued():
        ours.advance()
    assert fleet.time == ours.time
    # the reference: the setpoint from batch AHEAD on (it was asked as batch 0 was taken)
    ref = Fleet([dict(p) for p in robots])
    for _ in range(AHEAD * BATCH):
        ref.advance()
        ref.feedback()  # each period's, as the worker takes it (the noise is drawn there)
    ref.set_setpoint(1, [5.0, 4.0, 5.0, 4.0])
    while ref.time < fleet.time - 1e-9:
        ref.advance()
        ref.feedback()
    ref.configure(2, esc_ki=3.0)
    for _ in range(20):
        fleet.advance()
        ref.advance()
        assert_same_period(fleet, ref)


@pytest.mark.parametrize('fault', ['fails', 'is killed'])
def test_a_worker_that_fails_or_dies_is_an_error_not_a_hang(worker, fault):
    ours = worker(MODELS[:1], batch=BATCH, ahead=AHEAD)
    ours.advance()
    if fault == 'fails':  # the node gets the worker's traceback
        ours.configure(0, dynamics_model='no such model')
    else:
        os.kill(ours._process.pid, signal.SIGKILL)
    with pytest.raises(WorkerError, match='failed' if fault == 'fails' else 'died'):
        for _ in range(10 * BATCH):
            ours.advance()


def test_the_worker_ends_by_itself_when_its_node_lets_go(worker):
    ours = worker(MODELS[:1], batch=BATCH, ahead=AHEAD)
    ours.advance()
    ours._conn.close()  # what the node's exit does, however it exits
    ours._process.join(10.0)
    assert ours._process.exitcode == 0  # it returned on the EOF (close() would kill it)
