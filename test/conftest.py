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

Test tiers (markers; ``make test`` runs them all):

* ``ros``: starts ROS 2 nodes (set by the modules themselves, ``pytestmark``);
* ``reliability``: the fuzz, load, fault, size and network tests of docs/reliability.md
  (:data:`RELIABILITY_MODULES`);
* ``slow``: a test that takes more than about a second here (:data:`SLOW_TESTS`, a user
  of a :data:`SLOW_FIXTURES` fixture, or ``@pytest.mark.slow`` on the test).

The unit tier is everything else: ``make unit``, i.e.
``pytest test -m "not ros and not slow and not reliability"``.
"""

import fcntl
import os
import tempfile

import pytest
from hypothesis import settings

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

# CI runs on a fresh clone with no example database: the same examples every run
# keeps a submission's result reproducible (local runs keep exploring new ones).
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

#: Domain ids handed out here: 1..101 (0 is the default everyone else uses).
_DOMAIN_ID_MIN = 1
_DOMAIN_ID_MAX = 101


def _session_domain_id():
    """Return the ROS domain id for this session, setting it in os.environ."""
    existing = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if existing:
        try:
            value = int(existing)
        except ValueError:
            raise pytest.UsageError(f"ROS_DOMAIN_ID={existing!r} is not an integer") from None
        if not 0 <= value <= 232:
            raise pytest.UsageError(f"ROS_DOMAIN_ID={value} is outside 0..232")
        return value
    span = _DOMAIN_ID_MAX - _DOMAIN_ID_MIN + 1
    first = os.getpid() % span
    for k in range(span):
        value = _DOMAIN_ID_MIN + (first + k) % span
        if _lock_domain(value):
            os.environ["ROS_DOMAIN_ID"] = str(value)
            return value
    raise pytest.UsageError(
        f"every ROS domain id {_DOMAIN_ID_MIN}..{_DOMAIN_ID_MAX} is locked by "
        "another test session; set ROS_DOMAIN_ID explicitly"
    )


_domain_locks = []
"""Open lock files of this session (kept open: closing one releases its lock)."""


def _lock_domain(value):
    """Lock domain id ``value`` for this process; False if another session holds it."""
    path = os.path.join(tempfile.gettempdir(), f"tether_planner_ros_domain_{value}.lock")
    handle = open(path, "a")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return False
    _domain_locks.append(handle)
    return True


ROS_DOMAIN_ID = _session_domain_id()


#: Modules of the reliability tier (docs/reliability.md).
RELIABILITY_MODULES = frozenset(
    {
        "test_fuzz_core",
        "test_fuzz_cli",
        "test_fuzz_node_params",
        "test_concurrency",
        "test_faults",
        "test_profile_size",
        "test_loopback",
        "test_hostile_inputs",
    }
)

#: Tests measured at more than about 1 s each on the 2-core machine (module::function,
#: every parametrization), kept out of the unit tier. test/test_tiers.py checks the names.
SLOW_TESTS = frozenset(
    {
        "test_hill_arc::test_long_tension_arcs_match_solve_ivp",
        "test_hill_arc::test_extremes_match_dense_solve_ivp_with_brentq",
        "test_hill_arc::test_issue_case_sampled_estimate_was_off",
        "test_hot_path_equivalence::test_free_arc_max_separation_matches_dense_sampling",
        "test_tension_arc::test_matches_ode_for_random_states",
        "test_tension_arc::test_peak_reel_in_radius_eq30_matches_numerical_peak",
        "test_tension_arc::test_period_eq19_matches_measured_perishuttle_passages",
        "test_tension_arc::test_arc_spanning_fifty_periods",
        "test_compiled::test_aot_and_jit_plans_agree",
        "test_compiled::test_nodes_use_the_gil_releasing_jit_kernels",
        "test_compiled::test_unexported_kernel_switches_to_jit",
        "test_compiled::test_ieee_division_in_the_extension",
        "test_winch_dynamics::test_generous_limits_follow_the_profile_and_match_the_hill_delta_e",
        "test_winch_dynamics::test_speed_limit_below_peak_reel_in_saturates_and_loses_energy",
        "test_pmp::test_switching_quantity_is_the_switch_time_derivative",
        "test_pmp::test_analytic_tension_arc_costates_match_adjoint_integration",
        "test_cli_optimize::test_figures_writes_four_pngs_and_the_csvs",
        "test_optimizer::test_side_conditions_hold_at_the_result",
        "test_carlson::test_rf_matches_scipy",
        "test_hill_plan::test_hill_auto_starts_from_every_structure",
    }
)

#: Fixtures that take more than a few seconds (the structure search's auto plans): every
#: test using one is slow.
SLOW_FIXTURES = frozenset({"auto_plans"})


def pytest_configure(config):
    config.addinivalue_line("markers", "ros: needs rclpy (starts ROS 2 nodes on localhost)")
    config.addinivalue_line(
        "markers", "reliability: fuzz, load, fault, size and network tests (docs/reliability.md)"
    )
    config.addinivalue_line(
        "markers", "slow: takes more than about a second; not in the unit tier"
    )


def pytest_collection_modifyitems(config, items):
    """Mark the reliability and slow tiers (see the module docstring)."""
    for item in items:
        module = item.path.stem
        if module in RELIABILITY_MODULES:
            item.add_marker(pytest.mark.reliability)
        name = f"{module}::{getattr(item, 'originalname', item.name)}"
        if name in SLOW_TESTS or SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


def pytest_report_header(config):
    return (
        f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE="
        f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}"
    )


@pytest.fixture(scope="session")
def ros_domain_id():
    """ROS domain id (int) shared by every node this test session starts.

    Pass it to ``rclpy.init(context=ctx, domain_id=ros_domain_id)``;
    subprocesses get it through the inherited ``ROS_DOMAIN_ID``.
    """
    return ROS_DOMAIN_ID
