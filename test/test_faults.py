"""Faults: kill -9 the planner mid-plan, kill -9 the winch simulator mid-profile, and restart them.

Both nodes run as separate processes (console scripts); this process observes
``/winch_sim/tracking``, ``/winch_sim/joint_states`` and the planner's latched
report. The winch simulator runs at ``time_scale`` = :data:`TIME_SCALE`, so a
600-s plan flies in about 6 s of wall time.

* Planner killed (SIGKILL) while a slow plan (5 tension arcs) is being computed:
  the winch simulator, which already holds the previous profile, flies it to its
  release and then holds a safe state (drum at rest, no tension, no new flight);
  a restarted planner publishes again after its next plan, and the winch takes it.
* Winch simulator killed mid-flight and restarted: it picks up the latched
  profile and plan report; it must not report a release it did not execute.
"""

import json
import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter
from ros_helpers import LatchedCollector, RosSession, call_service, console_process
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from msg_adapters.plan_report import from_diagnostic_array as report_values
from msg_adapters.tracking import from_diagnostic_array as tracking_values
from tether_planner.nodes.parameters import latched_qos, stream_qos

pytestmark = pytest.mark.ros

TIME_SCALE = 100.0  # simulated s per wall s
#: Slower for the restart test: the flight (15 s wall) outlasts a slow restart of the winch
# process, so the : restarted winch meets a profile still in flight, not one that ended meanwhile.
RESTART_TIME_SCALE = 40.0
T_FINAL = 600.0  # s
PLANNER = ("planner_node", "tether_planner.nodes.planner_node", "/tether_planner/plan", Trigger)
WINCH = (
    "winch_sim_node",
    "tether_planner.nodes.winch_sim_node",
    "/winch_sim/get_parameters",
    GetParameters,
)
WINCH_ARGS = ["--ros-args", "-p", f"time_scale:={TIME_SCALE}"]
PLANNER_ARGS = ["--ros-args", "-p", f"t_final:={T_FINAL}", "-p", "profile_rate:=0.1"]
WAIT = 60.0
MID_PLAN_S = 0.25  # wall s after the request: the 5-arc plan (about 0.8 s here) is still running
TRACKING_QOS = latched_qos(depth=50)
JOINT_STATE_QOS = stream_qos(depth=200)
HOLD_SAMPLES = 10  # joint states checked once the winch holds after release
REST_SPEED = 1e-3  # m/s: the drum is at rest
EJECTION_LEAD_S = 2.0  # s between setting ejection_time and the ejection
HOLD_DRIFT = 1e-3  # m: the brake settles asymptotically; a held drum creeps by less than this


def tracking_of(collector, predicate, timeout=WAIT):
    return tracking_values(
        collector.wait(predicate=lambda m: predicate(tracking_values(m)), timeout=timeout)
    )


def plan_now(client, attempts: int = 1) -> str:
    """Call ~/plan; returns the plan id.

    After a restart the killed server's endpoints linger in discovery until their
    lease expires, so a request can leave before the new server is matched and be
    lost: ``attempts`` retries with a shorter timeout, bounded by WAIT in total.
    """
    for attempt in range(attempts):
        try:
            response = call_service(
                client, Trigger, "/tether_planner/plan", timeout=WAIT / attempts
            )
        except TimeoutError:
            if attempt == attempts - 1:
                raise
            continue
        assert response.success, response.message
        return json.loads(response.message)["plan_id"]


def test_planner_killed_mid_plan_winch_holds_then_restarted_planner_publishes():
    with RosSession() as ros:
        probe = ros.node("fault_probe")
        tracking = LatchedCollector(probe, DiagnosticArray, "/winch_sim/tracking", TRACKING_QOS)
        reports = LatchedCollector(probe, DiagnosticArray, "/tether_planner/plan_report")
        with console_process(*WINCH, args=WINCH_ARGS):
            with console_process(*PLANNER, args=PLANNER_ARGS) as planner:
                first = plan_now(probe)
                tracking_of(tracking, lambda v: v["plan_id"] == first and v["status"] == "flying")
                slow = SetParameters.Request(
                    parameters=[Parameter("tension_arcs", value=5).to_parameter_msg()]
                )
                assert (
                    call_service(probe, SetParameters, "/tether_planner/set_parameters", slow)
                    .results[0]
                    .successful
                )
                client = probe.create_client(Trigger, "/tether_planner/plan")
                answered = threading.Event()
                client.call_async(Trigger.Request()).add_done_callback(lambda _: answered.set())
                assert not answered.wait(MID_PLAN_S), "the slow plan finished before the kill"
                planner.kill()
                planner.wait(10.0)
            assert not answered.is_set()

            # The winch holds the profile it has: it flies it to release, then brakes and holds.
            done = tracking_of(
                tracking, lambda v: v["plan_id"] == first and v["status"] != "flying"
            )
            assert done["status"] == "released" and done["release_executed"] is True, done
            held = LatchedCollector(probe, JointState, "/winch_sim/joint_states", JOINT_STATE_QOS)
            held.wait(
                count=HOLD_SAMPLES,
                predicate=lambda m: abs(m.velocity[0]) < REST_SPEED,
                timeout=WAIT,
            )
            resting = [m for m in held.messages if abs(m.velocity[0]) < REST_SPEED][-HOLD_SAMPLES:]
            assert all(m.effort[0] == 0.0 for m in resting), [m.effort[0] for m in resting]
            positions = [m.position[0] for m in resting]
            assert max(positions) - min(positions) < HOLD_DRIFT, (
                f"the drum moved while holding: {positions}"
            )
            latest = tracking_values(tracking.messages[-1])
            assert (
                latest["plan_id"] == first and latest["status"] == "released"
            )  # no flight without a planner

            # A restarted planner publishes after its next plan, and the winch takes it.
            with console_process(*PLANNER, args=PLANNER_ARGS):
                second = plan_now(probe, attempts=4)
                assert second != first
                reports.wait(
                    predicate=lambda m: report_values(m).get("plan_id") == second, timeout=WAIT
                )
                tracking_of(tracking, lambda v: v["plan_id"] == second and v["status"] == "flying")


@pytest.mark.parametrize(
    "planned_ejection", [True, False], ids=["ejection_time", "start_on_receipt"]
)
def test_winch_restarted_mid_profile_does_not_report_a_release_it_did_not_execute(
    planned_ejection,
):
    """Both stamps: a planned ejection time, and header.stamp 0 (start when received)."""
    restart_args = ["--ros-args", "-p", f"time_scale:={RESTART_TIME_SCALE}"]
    with RosSession() as ros:
        probe = ros.node("fault_probe")
        tracking = LatchedCollector(probe, DiagnosticArray, "/winch_sim/tracking", TRACKING_QOS)
        with console_process(*PLANNER, args=PLANNER_ARGS):
            with console_process(*WINCH, args=restart_args) as winch:
                if planned_ejection:
                    # A planned ejection (s since the epoch) just ahead, so
                    # the profile arrives before it.
                    soon = SetParameters.Request(
                        parameters=[
                            Parameter(
                                "ejection_time", value=time.time() + EJECTION_LEAD_S
                            ).to_parameter_msg()
                        ]
                    )
                    assert (
                        call_service(probe, SetParameters, "/tether_planner/set_parameters", soon)
                        .results[0]
                        .successful
                    )
                first = plan_now(probe)
                tracking_of(
                    tracking,
                    lambda v: (
                        v["plan_id"] == first
                        and v["status"] == "flying"
                        and v["plan_time_s"] > 0.3 * T_FINAL
                    ),
                )
                winch.kill()
                winch.wait(10.0)
            seen_before_restart = len(tracking.messages)
            with console_process(*WINCH, args=restart_args):
                # The restarted winch picks up the latched profile and
                # report of the plan in flight...
                tracking.wait(count=seen_before_restart + 1, timeout=WAIT)
                # Either it ends that flight somehow, or it refuses the
                # profile (also "not executed").
                end = tracking_of(
                    tracking,
                    lambda v: (
                        v["plan_id"] == first
                        and v["status"] not in ("idle", "flying")
                        or bool(v["last_rejection"])
                    ),
                )
                # ... and must not claim it executed the release of a flight it was not running.
                assert end["release_executed"] is False and end["status"] != "released", end
