"""Session-wide test configuration for tether_planner.

This module runs before any test module is imported, so the environment it
sets up is in place before anything imports rclpy:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: DDS discovery stays on the
  loopback interface (never multicast to other interfaces).
* ``ROS_DOMAIN_ID``: one domain per test session so parallel runs on the same
  machine do not see each other's nodes.  An id already set in the
  environment is respected; otherwise the session takes the first id, from
  one derived from the pid onwards, whose lock file it can lock
  (``fcntl.flock`` on ``$TMPDIR/tether_planner_ros_domain_<id>.lock``, held
  until the session ends), so concurrent sessions never share a domain.

Both are written to ``os.environ`` so that subprocesses started by tests (console
scripts under ``subprocess.Popen``) inherit them. With ``CI`` set, hypothesis runs
derandomized (profile ``ci``).
"""

import fcntl
import os
import tempfile

import pytest
from hypothesis import settings

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

# CI runs on a fresh clone with no example database: the same examples every run
# keeps a submission's result reproducible (local runs keep exploring new ones).
settings.register_profile('ci', derandomize=True)
if os.environ.get('CI'):
    settings.load_profile('ci')

#: Domain ids handed out here: 1..101 (0 is the default everyone else uses).
_DOMAIN_ID_MIN = 1
_DOMAIN_ID_MAX = 101


def _session_domain_id():
    """Return the ROS domain id for this session, setting it in os.environ."""
    existing = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if existing:
        try:
            value = int(existing)
        except ValueError:
            raise pytest.UsageError(
                f'ROS_DOMAIN_ID={existing!r} is not an integer') from None
        if not 0 <= value <= 232:
            raise pytest.UsageError(
                f'ROS_DOMAIN_ID={value} is outside 0..232')
        return value
    span = _DOMAIN_ID_MAX - _DOMAIN_ID_MIN + 1
    first = os.getpid() % span
    for k in range(span):
        value = _DOMAIN_ID_MIN + (first + k) % span
        if _lock_domain(value):
            os.environ['ROS_DOMAIN_ID'] = str(value)
            return value
    raise pytest.UsageError(
        f'every ROS domain id {_DOMAIN_ID_MIN}..{_DOMAIN_ID_MAX} is locked by '
        'another test session; set ROS_DOMAIN_ID explicitly')


_domain_locks = []
"""Open lock files of this session (kept open: closing one releases its lock)."""


def _lock_domain(value):
    """Lock domain id ``value`` for this process; False if another session holds it."""
    path = os.path.join(tempfile.gettempdir(), f'tether_planner_ros_domain_{value}.lock')
    handle = open(path, 'a')
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return False
    _domain_locks.append(handle)
    return True


ROS_DOMAIN_ID = _session_domain_id()


def pytest_configure(config):
    config.addinivalue_line(
        'markers', 'ros: needs rclpy (starts ROS 2 nodes on localhost)')


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE="
            f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")


@pytest.fixture(scope='session')
def ros_domain_id():
    """ROS domain id (int) shared by every node this test session starts.

    Pass it to ``rclpy.init(context=ctx, domain_id=ros_domain_id)``;
    subprocesses get it through the inherited ``ROS_DOMAIN_ID``.
    """
    return ROS_DOMAIN_ID
