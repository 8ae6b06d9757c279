"""pytest fixtures and the two lanes of the suite (scripts/test --fast, and everything)."""

import itertools
import multiprocessing.process
import os
import sys

import pytest


def _own_domain():
    """
    Give this run a ROS domain of its own, and each parallel worker one of its own beside it.

    The run's base is ROS_DOMAIN_ID as given (scripts/test sets one), else one of this
    process's; pytest-xdist's worker gwN takes base + N. The controller writes the base down
    before it starts the workers, so every worker counts from the same one.
    """
    base = os.environ.get('MECANUM_DOMAIN_BASE') or os.environ.get('ROS_DOMAIN_ID')
    base = int(base) if base else os.getpid() % 100 + 1
    os.environ['MECANUM_DOMAIN_BASE'] = str(base)
    worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
    domain = base + int(worker[2:])
    return str(1 + (domain - 1) % 101)  # 1-101: the domains whose ports Linux leaves free


# Before rclpy starts: DDS stays on loopback, and this run (this worker) has a domain of its own.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = _own_domain()

_namespaces = itertools.count()

# The lanes ---------------------------------------------------------------------------------
#
# A test that starts a process or needs the ROS graph is marked `integration`: by hand
# (@pytest.mark.integration, or a module's pytestmark), or by asking for one of the fixtures
# below. `scripts/test --fast` runs the others (-m 'not integration'). Any test not marked
# that starts a process, or makes an rclpy context or node, fails, in either lane.

INTEGRATION_FIXTURES = frozenset({'rclpy_context', 'test_node', 'launch'})
_PROCESS_EVENTS = frozenset({'subprocess.Popen', 'os.fork', 'os.forkpty', 'os.posix_spawn',
                             'os.spawn', 'os.exec', 'os.system', 'pty.spawn'})
_unit = None  # the test not marked integration that runs now, if one does
_broken = {}  # its nodeid -> what it did


def _refuse(what):
    if _unit is not None:
        _broken.setdefault(_unit, what)
        raise RuntimeError('%s in a test not marked integration: mark it '
                           '@pytest.mark.integration (scripts/test --fast runs no processes)'
                           % what)


def _audit(event, args):
    if _unit is not None and event in _PROCESS_EVENTS:
        _refuse('a process started (%s)' % event)


sys.addaudithook(_audit)
_process_start = multiprocessing.process.BaseProcess.start


def _guarded_start(self):
    _refuse('a multiprocessing process started')
    return _process_start(self)


multiprocessing.process.BaseProcess.start = _guarded_start


def _guard_rclpy():
    """Refuse rclpy.init and new rclpy nodes while a unit test runs (if rclpy is loaded)."""
    rclpy = sys.modules.get('rclpy')
    if rclpy is None or getattr(rclpy, '_mecanum_guarded', False):
        return
    import rclpy.node
    init, node_init = rclpy.init, rclpy.node.Node.__init__

    def guarded_init(*args, **kwargs):
        _refuse('rclpy.init()')
        return init(*args, **kwargs)

    def guarded_node_init(self, *args, **kwargs):
        _refuse('an rclpy node')
        return node_init(self, *args, **kwargs)

    rclpy.init, rclpy.node.Node.__init__ = guarded_init, guarded_node_init
    rclpy._mecanum_guarded = True


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark integration every test that asks for a fixture of processes or of the ROS graph."""
    for item in items:
        if INTEGRATION_FIXTURES & set(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.integration)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Hold a test not marked integration to no processes and no ROS graph."""
    global _unit
    if item.get_closest_marker('integration') is None:
        _guard_rclpy()
        _unit = item.nodeid
    try:
        yield
    finally:
        _unit = None


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Fail a unit test that started a process, even if it caught the error."""
    outcome = yield
    report = outcome.get_result()
    what = _broken.pop(item.nodeid, None)
    if what is not None and report.passed:
        report.outcome = 'failed'
        report.longrepr = ('%s in a test not marked integration: mark it '
                           '@pytest.mark.integration' % what)


# Fixtures ----------------------------------------------------------------------------------

@pytest.fixture(scope='session')
def rclpy_context():
    """rclpy, initialised once for the whole run."""
    import rclpy
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def test_node(rclpy_context):
    """A fresh rclpy node of the test process, spinning in a thread."""
    from mecanum_base.tools.harness import TestNode
    node = TestNode('mecanum_test_%d' % next(_namespaces))
    yield node
    node.close()


@pytest.fixture
def namespace(request):
    """
    Give this test a namespace of its own, so that no two tests hear each other.

    The process id is in it too: two runs that share a domain by mistake still do not.
    """
    name = ''.join(c if c.isalnum() else '_' for c in request.node.name)[:40]
    return '/t%d_%d_%s' % (os.getpid(), next(_namespaces), name)


@pytest.fixture
def launch():
    """Start installed nodes by name, with namespace= and params=; all stop after the test."""
    from mecanum_base.tools.harness import NodeProcess
    started = []

    def start(executable, **kwargs):
        proc = NodeProcess(executable, **kwargs)
        started.append(proc)
        return proc

    yield start
    for proc in started:  # all at once, so that the stops overlap (a driver waits up to 1 s
        # for its readers to acknowledge its zero command on exit)
        proc.interrupt()
    for proc in started:
        proc.stop()


def _tf_required():
    """Whether a missing tf2_msgs fails the /tf tests: MECANUM_REQUIRE_TF=1, or in CI."""
    required = os.environ.get('MECANUM_REQUIRE_TF')
    if required is not None:
        return required == '1'
    return os.environ.get('CI', '').lower() in ('1', 'true', 'yes')


@pytest.fixture
def tf_message():
    """
    Give the TFMessage type of /tf.

    tf2_msgs is not on PyPI: scripts/env.sh builds it into the test environment
    (scripts/build_tf2_msgs). Where it still is not there, the /tf tests skip; in CI (or with
    MECANUM_REQUIRE_TF=1) they fail, so that a broken build cannot pass as skipped tests.
    """
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError as e:
        import sys
        why = ('tf2_msgs is not installed (%s): the driver publishes no /tf. scripts/env.sh '
               'builds it; see %s/tf2_msgs-build.log' % (e, sys.prefix))
        if _tf_required():
            pytest.fail(why)
        pytest.skip(why)
    return TFMessage


# A driver's fixtures (test/drivers.py has the helpers): test_driver's, test_faults' ------

@pytest.fixture(scope='module')
def node(rclpy_context):
    """One test node for the module."""
    from mecanum_base.tools.harness import TestNode
    n = TestNode('driver_test')
    yield n
    n.close()


@pytest.fixture(scope='module')
def diag(node):
    """Everything on /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    return node.collect(DiagnosticArray, '/diagnostics', 1000)


@pytest.fixture
def driver(node, namespace, launch):
    """Start drivers of this test's own, with the given parameters; stopped after it."""
    from drivers import Driver
    started = []

    def start(stamped=False, extra_args=(), **params):
        d = Driver(node, namespace, params, stamped=stamped, start=launch,
                   extra_args=extra_args)
        started.append(d)
        return d
    yield start
    for d in started:  # then launch stops them, with no one to wait for
        d.unsubscribe()


@pytest.fixture
def clocked(node, namespace, driver):
    """
    Start a driver on the test's own /clock: (driver, SimClock), the clock at 100 s.

    The driver's stream starts with the first /clock it hears (its timers are of ROS time,
    0 until then): that first tick says the clock has come.
    """
    from drivers import D, NS_PER_S, SimClock
    from mecanum_base.tools.harness import wait_until

    def start(**params):
        d = driver(use_sim_time=True, extra_args=['-r', '/clock:=%s/clock' % namespace],
                   **params)
        clock = SimClock(node, namespace)
        assert node.wait_for_subscribers(clock.pub)
        assert wait_until(lambda: clock.set_to(clock.t_ns) or len(d.wheels) > 0, 10.0), \
            d.proc.output()
        # the ticks of the clock's first values: none is due once they are sent
        n = len(d.wheels)
        clock.advance(round(NS_PER_S / params.get('command_rate', D['command_rate'])))
        assert d.wheels.wait_count(n + 1)
        return d, clock
    return start
