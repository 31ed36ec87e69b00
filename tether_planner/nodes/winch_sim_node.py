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

import sys
import threading
from dataclasses import dataclass, replace

from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from msg_adapters.joint_state import to_joint_state
from msg_adapters.plan_report import STATUS_NAME as PLAN_STATUS_NAME
from msg_adapters.plan_report import from_diagnostic_array as plan_report_values
from msg_adapters.time import seconds_to_ns, time_to_ns
from msg_adapters.tracking import to_diagnostic_array
from msg_adapters.winch_profile import from_joint_trajectory
from tether_planner.nodes.spin import run_node
from tether_planner.nodes.planner_node import ParameterSpec, guard_parameter_services
from tether_planner.trajectory_follower import (STATUS_FLYING, Follower, PlannedValues, ProfileRejected,
                                                Tolerances, check_not_ended, check_not_published_before_start,
                                                check_not_started_late,
                                                validate_profile)
from tether_planner.winch_dynamics import PARAMETER_RANGES, WinchParameters
from tether_planner.winch_profile import WinchProfile

NODE_NAME = "winch_sim"
DEFAULT_JOINT = "tether_winch"
NS_PER_S = 1_000_000_000

#: Node parameter -> WinchParameters field.
PHYSICS = {
    "tether_stiffness": ("stiffness", "tether stiffness k while taut [N/m]"),
    "tether_damping": ("damping", "tether damping c while taut [N s/m]"),
    "drum_inertia": ("drum_inertia", "drum and motor inertia J [kg m^2]"),
    "drum_radius": ("drum_radius", "drum radius R_d [m]"),
    "motor_torque_limit": ("torque_limit", "motor torque limit [N m]"),
    "motor_speed_limit": ("speed_limit", "motor (drum) speed limit [rad/s]"),
    "tension_kp": ("tension_kp", "tension loop proportional gain [N/N]"),
    "tension_ki": ("tension_ki", "tension loop integral gain [1/s]"),
    "follow_bandwidth": ("follow_bandwidth", "free-arc follow loop and hold brake bandwidth [rad/s]"),
}


JOINT_SPEC = ParameterSpec("joint_name", DEFAULT_JOINT, "name of the winch joint", read_only=True)


def parameter_specs(joint_name: str) -> tuple:
    """The node's parameters; the tolerance names contain the joint name (ros2_control style)."""
    defaults = WinchParameters()
    physics = tuple(ParameterSpec(name, float(getattr(defaults, field)), text, PARAMETER_RANGES[field])
                    for name, (field, text) in PHYSICS.items())
    return physics + (
        ParameterSpec("time_scale", 1.0, "simulated seconds per clock second [s/s]; 1 = real time", (0.01, 1e4)),
        ParameterSpec("update_rate", 50.0, "simulation update and joint_states rate [Hz, clock time]",
                      (1.0, 1000.0), read_only=True),
        ParameterSpec("tracking_rate", 1.0, "~/tracking publication rate [Hz, clock time]", (0.1, 100.0),
                      read_only=True),
        JOINT_SPEC,
        ParameterSpec("profile_topic", "/tether_planner/winch_profile", "winch profile topic (JointTrajectory)",
                      read_only=True),
        ParameterSpec("plan_report_topic", "/tether_planner/plan_report", "plan report topic (DiagnosticArray)",
                      read_only=True),
        ParameterSpec(f"constraints.{joint_name}.trajectory", 0.0,
                      "largest tether length error during the flight [m]; 0 = not enforced; "
                      "a violation stops the flight", (0.0, 1e9)),
        ParameterSpec(f"constraints.{joint_name}.goal", 0.0,
                      "largest tether length error at release [m]; 0 = not enforced; a violation is flagged",
                      (0.0, 1e9)),
    )


def winch_parameters(values: dict) -> WinchParameters:
    """WinchParameters from the node's parameter values (raises ValueError naming the field)."""
    return WinchParameters(**{field: values[name] for name, (field, _) in PHYSICS.items()})


def tolerances(values: dict, joint_name: str) -> Tolerances:
    """Tolerances from the node's parameter values."""
    return Tolerances(trajectory=values[f"constraints.{joint_name}.trajectory"],
                      goal=values[f"constraints.{joint_name}.goal"])


@dataclass(frozen=True)
class _Pending:
    """An accepted profile waiting for its plan report or its start time."""

    profile: WinchProfile
    stamp_ns: int       # header.stamp (ns); 0 = start when matched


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
        return (f"{report.status} ({report.release_reason}) at t={report.release.time:.1f} s: "
                f"Delta E {report.release.delta_e:.6g} J/kg{planned}")
    if report.status == STATUS_FLYING:
        return f"flying t={report.plan_time:.1f} of {report.duration:.1f} s"
    return report.status


class WinchSimNode(Node):
    """The ``winch_sim`` node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._started_ns = self.get_clock().now().nanoseconds
        # The joint name first: the tolerance parameters are named after it.
        self.declare_parameter(JOINT_SPEC.name, JOINT_SPEC.default, JOINT_SPEC.descriptor())
        self._joint = self.get_parameter(JOINT_SPEC.name).value
        self._specs = parameter_specs(self._joint)
        for spec in self._specs:
            if spec is not JOINT_SPEC:
                self.declare_parameter(spec.name, spec.default, spec.descriptor())
        values = {spec.name: self.get_parameter(spec.name).value for spec in self._specs}
        winch_parameters(values)  # an invalid --params-file stops the node here, with the reason
        self._values = values
        self._lock = threading.Lock()
        self._follower = Follower(winch_parameters(values), values["time_scale"] / values["update_rate"],
                                  tolerances(values, self._joint))
        self._sim_clock = None
        self._pending = None
        self._planned = None        # (stamp_ns, PlannedValues) of the latest unused plan report
        self._scheduled = None      # (_Pending, PlannedValues) accepted, start time in the future
        self._last_rejection = ""
        self.add_on_set_parameters_callback(self._on_set_parameters)
        guard_parameter_services(self)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        stream = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
        group = MutuallyExclusiveCallbackGroup()  # the follower is single-threaded
        self._joint_pub = self.create_publisher(JointState, "~/joint_states", stream)
        self._tracking_pub = self.create_publisher(DiagnosticArray, "~/tracking", latched)
        self.create_subscription(JointTrajectory, values["profile_topic"], self._on_profile, latched,
                                 callback_group=group)
        self.create_subscription(DiagnosticArray, values["plan_report_topic"], self._on_report, latched,
                                 callback_group=group)
        self.create_timer(1.0 / values["update_rate"], self._on_update, callback_group=group)
        self.create_timer(1.0 / values["tracking_rate"], self._publish_tracking, callback_group=group)
        self._publish_tracking()
        self.get_logger().info(f"ready: following {values['profile_topic']} at time scale {values['time_scale']:g}")

    # ---- parameters -----------------------------------------------------------------

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        ours = {p.name: p.value for p in parameters if p.name in self._values}
        if not ours:
            return SetParametersResult(successful=True)
        candidate = dict(self._values, **ours)
        try:
            winch_parameters(candidate)
            tolerances(candidate, self._joint)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, parameters) -> None:
        ours = {p.name: p.value for p in parameters if p.name in self._values}
        if not ours:
            return
        with self._lock:
            now = self._now_ns()
            self._values = dict(self._values, **ours)
            scale = self._values["time_scale"]
            if self._sim_clock is not None:
                # Re-anchor so the simulated time is continuous across a time-scale change.
                self._sim_clock = _Clock(now, self._sim_clock.sim_time(now), scale)
            self._follower.chunk = scale / self._values["update_rate"]
            self._follower.params = winch_parameters(self._values)
            self._follower.tolerances = tolerances(self._values, self._joint)
        self.get_logger().info(f"parameters set ({', '.join(f'{k}={v!r}' for k, v in ours.items())}); "
                               f"winch physics apply from the next profile")

    # ---- inputs ---------------------------------------------------------------------

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _reject(self, reason: str) -> None:
        self._last_rejection = reason
        self.get_logger().error(f"winch profile rejected: {reason}; the current profile continues")
        self._publish_tracking()

    def _on_profile(self, msg: JointTrajectory) -> None:
        names = list(msg.joint_names)
        if names and self._joint not in names:
            self._reject(f"unknown joint: joint_names {names} do not contain {self._joint!r}")
            return
        if len(msg.points) <= 1:
            self._stop(f"{'an empty' if not msg.points else 'a one-point (hold)'} profile")
            return
        try:
            # The reduced mass is the plan report's; 1 kg only serves the validation here.
            profile = validate_profile(from_joint_trajectory(msg, 1.0, self._joint))
            stamp_ns = time_to_ns(msg.header.stamp)
            if stamp_ns:
                check_not_ended(stamp_ns / NS_PER_S, profile.duration, self._now_ns() / NS_PER_S,
                                self._values["time_scale"])
                check_not_started_late(stamp_ns / NS_PER_S, self._now_ns() / NS_PER_S)
        except ValueError as exc:  # ProfileRejected included
            self._reject(str(exc))
            return
        self._pending = _Pending(profile, stamp_ns)
        self._try_start()

    def _on_report(self, msg: DiagnosticArray) -> None:
        ours = [s for s in msg.status if s.name == PLAN_STATUS_NAME and s.hardware_id == self._joint]
        if not ours:
            return
        try:
            planned = PlannedValues.from_report(plan_report_values(msg))
        except ValueError as exc:
            self.get_logger().error(f"plan report ignored: {exc}")
            return
        self._planned = (time_to_ns(msg.header.stamp), planned)
        self._try_start()

    def _try_start(self) -> None:
        pending, planned = self._pending, self._planned
        if pending is None:
            return
        if planned is None or planned[0] != pending.stamp_ns or not planned[1].matches(pending.profile):
            self.get_logger().info("winch profile accepted; waiting for its plan report")
            return
        # Each report starts one flight: a re-plan's profile may arrive before its
        # report and must not start with the previous (possibly identical) plan's.
        self._pending = self._planned = None
        if not pending.stamp_ns:
            try:
                check_not_published_before_start(planned[1].published_time_ns, self._started_ns)
            except ProfileRejected as exc:
                self._reject(str(exc))
                return
        profile = replace(pending.profile, reduced_mass=planned[1].reduced_mass)
        self._scheduled = (_Pending(profile, pending.stamp_ns), planned[1])
        self._start_if_due()

    def _start_if_due(self) -> None:
        if self._scheduled is None:
            return
        (pending, planned), now = self._scheduled, self._now_ns()
        start_ns = pending.stamp_ns or now
        if start_ns > now:
            return
        self._scheduled = None
        with self._lock:
            replaced = self._follower.start(pending.profile, planned)
            if replaced is not None:
                self.get_logger().warning(f"plan {replaced.plan_id} replaced in flight: "
                                          f"{summary_message(replaced)}")
                self._publish_tracking(replaced)
            self._sim_clock = _Clock(start_ns, 0.0, self._values["time_scale"])
        self.get_logger().info(f"plan {planned.plan_id}: ejected at v0={planned.v0:g} m/s, "
                               f"theta0={planned.theta0:g} rad; release in {pending.profile.duration:g} s")
        self._publish_tracking()

    def _stop(self, what: str) -> None:
        self._pending = self._scheduled = None
        report = self._follower.stop()
        self.get_logger().warning(f"{what} stops the winch: {summary_message(report)}")
        self._publish_tracking()

    # ---- updates --------------------------------------------------------------------

    def _on_update(self) -> None:
        self._start_if_due()
        with self._lock:
            clock = self._sim_clock
            if clock is None:
                self._publish_joint_state(self._now_ns())
                return
            status = self._follower.status
            try:
                chunks = self._follower.advance_to(clock.sim_time(self._now_ns()))
            except RuntimeError as exc:  # the integrator failed: stop rather than take the node down
                self.get_logger().error(f"simulation failed, stopping: {exc}")
                self._follower.stop()
                chunks = []
            changed = self._follower.status != status
        # One joint state per simulated update, so a lagging update still yields every sample.
        for chunk in chunks:
            self._joint_pub.publish(to_joint_state(self._joint, clock.clock_time_ns(float(chunk.times[-1])),
                                                   chunk.length[-1], chunk.length_rate[-1], chunk.tension[-1]))
        if changed:
            report = self._follower.report()
            log = self.get_logger().info if report.release_executed else self.get_logger().warning
            log(f"plan {report.plan_id}: {summary_message(report)}")
            self._publish_tracking()

    def _publish_joint_state(self, stamp_ns: int) -> None:
        position, velocity, effort = self._follower.measured()
        self._joint_pub.publish(to_joint_state(self._joint, stamp_ns, position, velocity, effort))

    def _publish_tracking(self, report=None) -> None:
        report = self._follower.report() if report is None else report
        values = dict(report.to_dict(), time_scale=self._values["time_scale"],
                      last_rejection=self._last_rejection)
        if self._sim_clock is not None:
            values["ejection_stamp_ns"] = self._sim_clock.clock_ns
        self._tracking_pub.publish(to_diagnostic_array(values, self._joint, self._now_ns(), summary_message(report)))


def main(args=None):
    """Console script ``winch_sim_node`` (``ros2 run tether_planner winch_sim_node``)."""
    return run_node(WinchSimNode, NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
