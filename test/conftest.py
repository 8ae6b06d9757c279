"""pytest fixtures: one rclpy context per run, a test node per test, node processes."""

import itertools
import os

import pytest

# Before rclpy starts: DDS stays on loopback, and this run has a domain of its own.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))

_namespaces = itertools.count()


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
