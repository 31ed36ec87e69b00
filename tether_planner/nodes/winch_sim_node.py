"""ROS 2 node ``winch_sim``: a simulated winch that flies the planner's winch profile.

Interface (docs/interfaces.md is the contract; docs/winch_sim.md the user's guide):

* subscribes (RELIABLE + TRANSIENT_LOCAL, depth 1) to the winch profile
  (trajectory_msgs/JointTrajectory) and the plan report
  (diagnostic_msgs/DiagnosticArray); the ejection's v0 and theta0 come from the
  report (keys ``v0_m_s``, ``theta0_rad``), matched to the profile by equal
  header.stamp, joint name (hardware_id) and the profile's duration, ejection
  rate and release length; each report starts at most one flight;
* follows the profile on the truth model of tether_planner.winch_dynamics in
  simulated time, ``time_scale`` simulated seconds per clock second,
  integrating one chunk of ``time_scale / update_rate`` simulated seconds per
  update;
* publishes ``~/joint_states`` (sensor_msgs/JointState) every update and
  ``~/tracking`` (diagnostic_msgs/DiagnosticArray, latched) at
  ``tracking_rate`` and at once on every start, release, stop or rejection.

The node is thin: validation, sampling, the replace/stop logic and the physics
are the core's (tether_planner.trajectory_follower, .winch_dynamics); messages
are built by msg_adapters.
"""

from __future__ import annotations

import functools
import sys
import threading
import traceback
from dataclasses import dataclass, replace

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from msg_adapters.joint_state import to_joint_state
from msg_adapters.plan_report import STATUS_NAME as PLAN_STATUS_NAME
from msg_adapters.plan_report import from_diagnostic_array as plan_report_values
from msg_adapters.time import seconds_to_ns, time_to_ns
from msg_adapters.tracking import to_diagnostic_array
from msg_adapters.winch_profile import profile_from_serialized, read_joint_trajectory_head
from tether_planner.errors import NumericalFailure, ProfileRejected
from tether_planner.nodes.parameters import (
    LATCHED_QOS,
    STREAM_QOS,
    WINCH_DEFAULT_JOINT,
    WINCH_JOINT_SPEC,
    ParameterLayer,
    WinchSimSettings,
    winch_sim_parameters,
    winch_sim_settings,
)
from tether_planner.nodes.rclpy_compat import NamedParameterReasons, guard_parameter_services
from tether_planner.nodes.spin import run_node
from tether_planner.trajectory_follower import (
    STATUS_FLYING,
    Follower,
    PlannedValues,
    check_not_ended,
    check_not_published_before_start,
    check_not_started_late,
    check_profile_size,
    validate_profile,
)
from tether_planner.winch_profile import WinchProfile

NODE_NAME = "winch_sim"
DEFAULT_JOINT = WINCH_DEFAULT_JOINT
NS_PER_S = 1_000_000_000
MAX_REPORT_BYTES = 1 << 20
"""Largest serialized plan report taken (bytes); the planner's is about 5 kB."""
UPDATE_BUDGET = 0.5
"""Wall time an update may spend catching the simulation up, as a fraction of the update
period: it then hands the lock over, so a stop waits at most one integration chunk."""

#: ``input_status`` of ~/tracking: the last input was taken, refused, or does not match its
#: partner.
INPUT_OK = "ok"
INPUT_REJECTED = "rejected"
INPUT_MISMATCH = "mismatch"


@dataclass(frozen=True)
class _Pending:
    """An accepted profile waiting for its plan report or its start time."""

    profile: WinchProfile
    stamp_ns: int  # header.stamp (ns); 0 = start when matched


@dataclass(frozen=True)
class _Clock:
    """Simulation time sim_t corresponds to clock time clock_ns; sim time advances at scale."""

    clock_ns: int
    sim_t: float
    scale: float

    def sim_time(self, now_ns: int) -> float:
        return self.sim_t + (now_ns - self.clock_ns) / NS_PER_S * self.scale

    def clock_time_ns(self, sim_t: float) -> int:
        return self.clock_ns + seconds_to_ns((sim_t - self.sim_t) / self.scale)


def summary_message(report) -> str:
    """One-line human summary of a FlightReport for the tracking status."""
    if report.release is not None:
        planned = f" (planned {report.planned.delta_e:.6g})" if report.planned else ""
        return (
            f"{report.status} ({report.release_reason}) at t={report.release.time:.1f} s: "
            f"Delta E {report.release.delta_e:.6g} J/kg{planned}"
        )
    if report.status == STATUS_FLYING:
        return f"flying t={report.plan_time:.1f} of {report.duration:.1f} s"
    return report.status


def guarded(what: str):
    """Outermost guard of a callback: no exception from a message (or a bug) ends the node.

    rclpy's executor re-raises a callback's exception out of ``spin()``, which ends the
    process (and the flight). The guard logs it with its traceback and keeps the node
    alive; for an input callback (``what`` names the input) the reason also goes to
    ``last_rejection`` on ~/tracking. Reporting it publishes, which fails only when the
    node is shutting down (rclpy's RCLError, a RuntimeError): that is logged too.
    """

    def decorate(callback):
        @functools.wraps(callback)
        def wrapper(self, *args):
            try:
                return callback(self, *args)
            except Exception as exc:  # noqa: BLE001 -- the node's outermost guard: it outlives any one message
                reason = f"internal error handling the {what}: {type(exc).__name__}: {exc}"
                self.get_logger().error(
                    f"{reason}\n{traceback.format_exc()}", throttle_duration_sec=5.0
                )
            if what == "update":
                return None
            try:
                self._reject(reason)
            except RuntimeError as inner:
                self.get_logger().error(f"could not report it on ~/tracking: {inner!r}")
            return None

        return wrapper

    return decorate


class WinchSimNode(NamedParameterReasons, Node):
    """The ``winch_sim`` node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._started_ns = self.get_clock().now().nanoseconds
        # The joint name first: the tolerance parameters are named after it.
        joint = WINCH_JOINT_SPEC
        self.declare_parameter(joint.name, joint.default, joint.descriptor())
        self._joint = self.get_parameter(joint.name).value
        # One lock for the follower and the input state: the inputs and the control loop run
        # in separate callback groups (a big profile is parsed while the loop keeps running).
        self._lock = threading.RLock()
        self._param_layer = ParameterLayer(
            self, winch_sim_parameters(self._joint), winch_sim_settings, self._after_set_parameters
        )
        settings = self._param_layer.snapshot
        self._follower = Follower(settings.winch, settings.chunk, settings.tolerances)
        self._period = 1.0 / settings.update_rate
        self._sim_clock = None
        self._pending = None
        self._planned = None  # (stamp_ns, PlannedValues) of the latest unused plan report
        self._scheduled = None  # (_Pending, PlannedValues) accepted, start time in the future
        self._last_rejection = ""
        self._input_status = INPUT_OK
        self._reported_mismatch = None  # the (profile, report) pair whose mismatch was reported
        guard_parameter_services(self)

        control = MutuallyExclusiveCallbackGroup()
        inputs = MutuallyExclusiveCallbackGroup()
        self._joint_pub = self.create_publisher(JointState, "~/joint_states", STREAM_QOS)
        self._tracking_pub = self.create_publisher(DiagnosticArray, "~/tracking", LATCHED_QOS)
        # raw=True: the serialized bytes. rclpy's conversion to message objects of a 200000-point
        # trajectory takes seconds, holding the GIL, before any callback could look at its size.
        self.create_subscription(
            JointTrajectory,
            settings.profile_topic,
            self._on_profile,
            LATCHED_QOS,
            callback_group=inputs,
            raw=True,
        )
        self.create_subscription(
            DiagnosticArray,
            settings.plan_report_topic,
            self._on_report,
            LATCHED_QOS,
            callback_group=inputs,
            raw=True,
        )
        self.create_timer(self._period, self._on_update, callback_group=control)
        self.create_timer(
            1.0 / settings.tracking_rate, self._on_tracking_timer, callback_group=control
        )
        self._publish_tracking()
        self.get_logger().info(
            f"ready: following {settings.profile_topic} at time scale {settings.time_scale:g}"
        )

    # ---- parameters -----------------------------------------------------------------

    def settings(self) -> WinchSimSettings:
        """The typed snapshot of the current parameters (as PlannerNode.settings)."""
        return self._param_layer.snapshot

    def _after_set_parameters(
        self, previous: WinchSimSettings, settings: WinchSimSettings, changed
    ) -> None:
        with self._lock:
            now = self._now_ns()
            if self._sim_clock is not None:
                # Re-anchor so the simulated time is continuous across a time-scale change.
                self._sim_clock = _Clock(now, self._sim_clock.sim_time(now), settings.time_scale)
            self._follower.chunk = settings.chunk
            self._follower.params = settings.winch
            self._follower.tolerances = settings.tolerances
        text = ", ".join(f"{k}={v!r}" for k, v in changed.items())
        self.get_logger().info(
            f"parameters set ({text}); winch physics apply from the next profile"
        )

    # ---- inputs ---------------------------------------------------------------------

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _reject(self, reason: str, status: str = INPUT_REJECTED) -> None:
        with self._lock:
            self._last_rejection = reason
            self._input_status = status
        self.get_logger().error(f"{reason}; the current profile continues")
        self._publish_tracking()

    @guarded("winch profile")
    def _on_profile(self, data: bytes) -> None:
        try:
            head = read_joint_trajectory_head(data)
        except ValueError as exc:
            self._reject(f"winch profile rejected: {exc}")
            return
        names = head.joint_names
        if names and self._joint not in names:
            self._reject(
                f"winch profile rejected: unknown joint: joint_names {names} "
                f"do not contain {self._joint!r}"
            )
            return
        if head.points <= 1:
            self._stop(f"{'an empty' if not head.points else 'a one-point (hold)'} profile")
            return
        try:
            check_profile_size(head.points)
            # The reduced mass is the plan report's; 1 kg only serves the validation here.
            profile = validate_profile(
                profile_from_serialized(head, 1.0, self._joint), self._follower.params
            )
            if head.stamp_ns:
                now = self._now_ns() / NS_PER_S
                check_not_ended(
                    head.stamp_ns / NS_PER_S, profile.duration, now, self.settings().time_scale
                )
                check_not_started_late(head.stamp_ns / NS_PER_S, now)
        except ValueError as exc:  # ProfileRejected included
            self._reject(f"winch profile rejected: {exc}")
            return
        with self._lock:
            self._pending = _Pending(profile, head.stamp_ns)
            self._try_start()

    @guarded("plan report")
    def _on_report(self, data: bytes) -> None:
        if len(data) > MAX_REPORT_BYTES:
            self._reject(
                f"plan report rejected: {len(data)} bytes, more than the {MAX_REPORT_BYTES} taken"
            )
            return
        msg = deserialize_message(data, DiagnosticArray)
        ours = [s for s in msg.status if s.name == PLAN_STATUS_NAME]
        if not ours:
            self._reject(
                f"plan report rejected: no DiagnosticStatus named {PLAN_STATUS_NAME!r} "
                f"(got {[s.name for s in msg.status]})"
            )
            return
        if ours[0].hardware_id != self._joint:
            self._reject(
                f"plan report rejected: hardware_id {ours[0].hardware_id!r} "
                f"is not this winch's joint {self._joint!r}"
            )
            return
        try:
            planned = PlannedValues.from_report(plan_report_values(msg))
        except ValueError as exc:
            self._reject(f"plan report rejected: {exc}")
            return
        with self._lock:
            self._planned = (time_to_ns(msg.header.stamp), planned)
            self._try_start()

    def _try_start(self) -> None:
        """Start the pending profile when the latest report is its own (called under the lock)."""
        pending, planned = self._pending, self._planned
        if pending is None or planned is None:
            got, waiting = (
                ("plan report", "winch profile")
                if pending is None
                else ("winch profile", "plan report")
            )
            self.get_logger().info(f"{got} accepted; waiting for its {waiting}")
            return
        stamp_ns, values = planned
        if stamp_ns != pending.stamp_ns:
            reason = (
                f"plan report header.stamp {stamp_ns} ns does not match the winch profile's "
                f"{pending.stamp_ns} ns"
            )
        else:
            reason = values.mismatch(replace(pending.profile, reduced_mass=values.reduced_mass))
        if reason:
            # Both wait: the partner of either may still be on its way (a re-plan's profile and
            # report arrive separately). Reported once per pair, not at every later message.
            if self._reported_mismatch != (pending, planned):
                self._reported_mismatch = (pending, planned)
                self._reject(
                    f"plan report {values.plan_id!r} and winch profile do not match: {reason}",
                    INPUT_MISMATCH,
                )
            return
        # Each report starts one flight: a re-plan's profile may arrive before its
        # report and must not start with the previous (possibly identical) plan's.
        self._pending = self._planned = None
        if not pending.stamp_ns:
            try:
                check_not_published_before_start(values.published_time_ns, self._started_ns)
            except ProfileRejected as exc:
                self._reject(f"winch profile rejected: {exc}")
                return
        profile = replace(pending.profile, reduced_mass=values.reduced_mass)
        self._scheduled = (_Pending(profile, pending.stamp_ns), values)
        self._start_if_due()

    def _start_if_due(self) -> None:
        with self._lock:
            if self._scheduled is None:
                return
            (pending, planned), now = self._scheduled, self._now_ns()
            start_ns = pending.stamp_ns or now
            if start_ns > now:
                return
            self._scheduled = None
            try:
                replaced = self._follower.start(pending.profile, planned)
            except ValueError as exc:  # the truth model refused the plan: nothing changes
                self._reject(f"plan {planned.plan_id!r} rejected at ejection: {exc}")
                return
            # An accepted profile clears the previous rejection (it is still in the log).
            self._last_rejection, self._input_status = "", INPUT_OK
            if replaced is not None:
                self.get_logger().warning(
                    f"plan {replaced.plan_id} replaced in flight: {summary_message(replaced)}"
                )
                self._publish_tracking(replaced)
            self._sim_clock = _Clock(start_ns, 0.0, self.settings().time_scale)
        self.get_logger().info(
            f"plan {planned.plan_id}: ejected at v0={planned.v0:g} m/s, "
            f"theta0={planned.theta0:g} rad; "
            f"release in {pending.profile.duration:g} s"
        )
        self._publish_tracking()

    def _stop(self, what: str) -> None:
        with self._lock:
            self._pending = self._scheduled = None
            report = self._follower.stop()
        self.get_logger().warning(f"{what} stops the winch: {summary_message(report)}")
        self._publish_tracking()

    # ---- updates --------------------------------------------------------------------

    @guarded("update")
    def _on_update(self) -> None:
        self._start_if_due()
        with self._lock:
            clock = self._sim_clock
            if clock is None:
                self._publish_joint_state(self._now_ns())
                return
            status = self._follower.status
            try:
                chunks = self._follower.advance_to(
                    clock.sim_time(self._now_ns()), UPDATE_BUDGET * self._period
                )
            except NumericalFailure as exc:  # stop rather than take the node down
                self.get_logger().error(f"simulation failed, stopping: {exc}")
                self._follower.stop()
                chunks = []
            changed = self._follower.status != status
        # One joint state per simulated update, so a lagging update still yields every sample.
        for chunk in chunks:
            stamp_ns = clock.clock_time_ns(float(chunk.times[-1]))
            self._joint_pub.publish(
                to_joint_state(
                    self._joint,
                    stamp_ns,
                    chunk.length[-1],
                    chunk.length_rate[-1],
                    chunk.tension[-1],
                )
            )
        if changed:
            report = self._follower.report()
            log = self.get_logger().info if report.release_executed else self.get_logger().warning
            log(f"plan {report.plan_id}: {summary_message(report)}")
            self._publish_tracking()

    @guarded("tracking timer")
    def _on_tracking_timer(self) -> None:
        self._publish_tracking()

    def _publish_joint_state(self, stamp_ns: int) -> None:
        position, velocity, effort = self._follower.measured()
        self._joint_pub.publish(to_joint_state(self._joint, stamp_ns, position, velocity, effort))

    def _publish_tracking(self, report=None) -> None:
        with self._lock:
            report = self._follower.report() if report is None else report
            values = dict(
                report.to_dict(),
                time_scale=self.settings().time_scale,
                last_rejection=self._last_rejection,
                input_status=self._input_status,
            )
            if self._sim_clock is not None:
                values["ejection_stamp_ns"] = self._sim_clock.clock_ns
        message = summary_message(report)
        if values["last_rejection"]:
            message = f"{message}; last input {values['input_status']}: {values['last_rejection']}"
        self._tracking_pub.publish(
            to_diagnostic_array(values, self._joint, self._now_ns(), message)
        )


def main(args=None):
    """Console script ``winch_sim_node`` (``ros2 run tether_planner winch_sim_node``)."""
    return run_node(WinchSimNode, NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
