"""ROS 2 planner node ``tether_planner``: the ``~/plan`` service and the latched plan topics.

Interface (docs/interfaces.md is the contract; README.md, "ROS 2 interface", the
user's guide):

* parameters: the planning problem, masses, sampling and streaming settings,
  declared with descriptors (units, finite ranges); cross-field and choice checks
  in the on-set callback, so the node never holds an invalid set;
* service ``~/plan`` (std_srvs/srv/Trigger): plans with one snapshot of the
  parameters; the message is the plan's compact JSON or an error JSON;
* latched topics (RELIABLE, TRANSIENT_LOCAL, depth 1) ``~/winch_profile``,
  ``~/payload_path``, ``~/plan_report``, published after each successful plan;
  a failed plan publishes nothing, so the last good plan stays latched;
* ``~/setpoint`` (sensor_msgs/JointState) streams the current setpoint of the
  last good plan at ``stream_rate`` (wall time), the plan time advancing at
  ``stream_time_scale`` plan seconds per wall second, until release.

The node is thin: problem validation, planning and sampling are the core's
(tether_planner.problem, .optimizer, .winch_profile); messages are built by
msg_adapters. The two large messages (profile and path, one element per sample)
are published in serialized form, written directly by msg_adapters (numpy) rather
than as message objects rclpy would convert; the node checks at startup that these
bytes deserialize, with the rmw in use, to the messages the object adapters build
(:func:`serialized_messages_ok`), and publishes message objects otherwise.
"""

from __future__ import annotations

import sys
import threading
import time
import uuid
from dataclasses import dataclass

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from msg_adapters.cdr import same_message
from msg_adapters.payload_path import serialize_path, to_path
from msg_adapters.plan_report import to_diagnostic_array
from msg_adapters.plan_response import (INVALID_PARAMETERS, NOT_CONVERGED, error_for_status, error_message,
                                        success_message)
from msg_adapters.time import seconds_to_ns
from msg_adapters.winch_profile import serialize_joint_trajectory, setpoint_to_joint_state, to_joint_trajectory
from tether_planner.nodes.spin import run_node
from tether_planner.optimizer import plan
from tether_planner.problem import (DEFAULT_KEEP_OUT_RADIUS, DEFAULT_MAX_SOLVE_TIME, MAX_TENSION_ARCS, MODELS,
                                    OBJECTIVES, RANGES, LoftingProblem, SideConditions)
from tether_planner.warm_up import warm_up
from tether_planner.winch_profile import MAX_PROFILE_POINTS, PayloadPath, WinchProfile, reduced_mass, sample_plan

NODE_NAME = "tether_planner"
STOP_POLL = 0.05
"""How often (s) a waiting plan request checks whether the node is stopping."""


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter: default, finite range (None: none applies), units text."""

    name: str
    default: object
    description: str
    range: tuple = None
    read_only: bool = False
    constraints: str = ""

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(name=self.name, description=self.description, read_only=self.read_only,
                                additional_constraints=self.constraints)
        if self.range is not None and isinstance(self.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(self.range[0]),
                                                         to_value=float(self.range[1]), step=0.0)]
        elif self.range is not None:
            d.integer_range = [IntegerRange(from_value=int(self.range[0]), to_value=int(self.range[1]), step=0)]
        return d


PARAMETERS = (
    ParameterSpec("v0", 10.0, "ejection speed v0 [m/s]", RANGES["v0"]),
    ParameterSpec("tau_max", 2.0, "tether acceleration limit tau_max = T_max / M [m/s^2]", RANGES["tau_max"]),
    ParameterSpec("t_final", 3600.0, "release time T_f after ejection [s]", RANGES["t_final"]),
    ParameterSpec("orbit_period", 5400.0, "period of the circular reference orbit [s]", RANGES["orbit_period"]),
    ParameterSpec("tension_arcs", 1, "number of tension arcs N (2N - 1 switches); 0 = auto (structure search)",
                  (0, MAX_TENSION_ARCS)),
    ParameterSpec("objective", "loft", "loft maximises the energy gain Delta E, deorbit minimises it",
                  constraints="one of: " + ", ".join(OBJECTIVES)),
    ParameterSpec("model", "hill", "hill: Eq. 3 (the truth model the winch flies); paper: the paper's analytic arcs",
                  constraints="one of: " + ", ".join(MODELS)),
    ParameterSpec("zero_release_cable_rate", False, "side condition r_dot(T_f) = 0"),
    ParameterSpec("release_tangent", False, "side condition rho_dot(T_f) = 0"),
    ParameterSpec("min_release_separation", 0.0, "minimum payload-orbiter distance at release [m]",
                  RANGES["min_release_separation"]),
    ParameterSpec("max_tether_length", 0.0, "maximum tether length over the plan [m]; 0 = unlimited",
                  RANGES["max_tether_length"]),
    ParameterSpec("max_reel_speed", 0.0, "maximum reel-in speed on tension arcs [m/s]; 0 = unlimited",
                  RANGES["max_reel_speed"]),
    ParameterSpec("min_tension_separation", 0.0, "minimum separation while under tension [m]",
                  RANGES["min_tension_separation"]),
    ParameterSpec("keep_out_radius", DEFAULT_KEEP_OUT_RADIUS, "radius of the sphere around the orbiter the payload "
                  "never re-enters once it has left it [m]; 0 = none", RANGES["keep_out_radius"]),
    ParameterSpec("max_solve_time", DEFAULT_MAX_SOLVE_TIME, "planning time budget [s]: the best feasible plan "
                  "found within it is returned", RANGES["max_solve_time"]),
    ParameterSpec("payload_mass", 100.0, "payload mass [kg]", (1e-3, 1e7)),
    ParameterSpec("orbiter_mass", 100000.0, "orbiter mass [kg]", (1e-3, 1e9)),
    ParameterSpec("profile_rate", 1.0, "winch-profile points per second of plan time [Hz] "
                  f"(reduced to fit {MAX_PROFILE_POINTS} points)", (0.001, 100.0)),
    ParameterSpec("joint_name", "tether_winch", "name of the winch joint", read_only=True),
    ParameterSpec("frame_id", "orbiter_lvlh", "frame of payload_path: x = rho radial up, y = eta along-track [m]",
                  read_only=True),
    ParameterSpec("ejection_time", 0.0, "planned ejection time [s since the epoch]; 0 = start at the first sample",
                  (0.0, 1e10)),
    ParameterSpec("stream_rate", 10.0, "setpoint stream rate [Hz, wall time]", (0.1, 100.0), read_only=True),
    ParameterSpec("stream_time_scale", 60.0, "plan seconds per wall second when streaming setpoints [s/s]",
                  (0.01, 1e4)),
)
PARAMETER_NAMES = tuple(spec.name for spec in PARAMETERS)


def problem_from_parameters(values: dict) -> LoftingProblem:
    """The planning problem of a full parameter set, validated.

    Raises
    ------
    ValueError
        Naming the parameter, its value and the valid range or choices: the
        core's checks (LoftingProblem, SideConditions) and the cross-field ones.
    """
    side = SideConditions(
        zero_release_cable_rate=values["zero_release_cable_rate"], release_tangent=values["release_tangent"],
        min_release_separation=values["min_release_separation"], max_tether_length=values["max_tether_length"],
        max_reel_speed=values["max_reel_speed"], min_tension_separation=values["min_tension_separation"],
        keep_out_radius=values["keep_out_radius"])
    limit = side.max_tether_length
    for name in ("min_release_separation", "min_tension_separation"):
        if limit > 0.0 and getattr(side, name) > limit:
            raise ValueError(f"{name} must be in [0, max_tether_length = {limit:g}] m when max_tether_length "
                             f"is set, got {getattr(side, name)!r}")
    arcs = values["tension_arcs"]
    return LoftingProblem(v0=values["v0"], tau_max=values["tau_max"], t_final=values["t_final"],
                          orbit_period=values["orbit_period"], objective=values["objective"],
                          tension_arcs="auto" if arcs == 0 else arcs, model=values["model"], side=side,
                          max_solve_time=values["max_solve_time"])


NONEMPTY_STRINGS = ("joint_name", "frame_id")
"""String parameters that name something (a joint, a frame) and so must not be empty."""


def check_nonempty_strings(values: dict, names) -> None:
    """Raise ValueError naming the first of ``names`` whose value is empty or only whitespace."""
    for name in names:
        if not str(values[name]).strip():
            raise ValueError(f"{name} must be a non-empty string, got {values[name]!r}")


STAMP_MAX_S = 2**31 - 1
"""Latest header stamp (s since the epoch): builtin_interfaces/Time.sec is an int32."""


def check_parameters(values: dict) -> LoftingProblem:
    """Validate a full parameter set (problem, masses, stamps); returns its problem."""
    check_nonempty_strings(values, NONEMPTY_STRINGS)
    problem = problem_from_parameters(values)
    reduced_mass(values["payload_mass"], values["orbiter_mass"])
    # The release is stamped ejection_time + t_final: it must fit the message's int32 seconds,
    # or the plan would be computed and then fail to publish.
    latest = STAMP_MAX_S - values["t_final"]
    if values["ejection_time"] > latest:
        raise ValueError(f"ejection_time must be in [0, {latest:.0f}] s (the release stamp ejection_time + t_final "
                         f"must fit builtin_interfaces/Time, at most {STAMP_MAX_S} s), got {values['ejection_time']!r}")
    return problem


_PARAMETER_TYPES = frozenset(t.value for t in Parameter.Type)


def _type_error(msg):
    """Reason to refuse an rcl_interfaces/Parameter message whose type code is unknown, else None.

    rclpy's parameter service converts the message with ``Parameter.Type(code)``, which
    raises ValueError inside the executor for an unknown code: one malformed request
    would take the whole node down.
    """
    if msg.value.type in _PARAMETER_TYPES:
        return None
    return f"{msg.name}: unknown parameter type code {msg.value.type} (rcl_interfaces/msg/ParameterType)"


def guard_parameter_services(node: Node) -> None:
    """Make the node's set_parameters services answer malformed requests instead of raising.

    Wraps the callbacks of rclpy's ``~/set_parameters`` and ``~/set_parameters_atomically``
    services: a parameter with an unknown type code is refused with a reason naming it
    (per parameter for set_parameters; the whole request for the atomic service).
    """
    def per_parameter(callback):
        def guarded(request, response):
            reasons = [_type_error(p) for p in request.parameters]
            if not any(reasons):
                return callback(request, response)
            valid = SetParameters.Request(parameters=[p for p, r in zip(request.parameters, reasons) if r is None])
            results = iter(callback(valid, SetParameters.Response()).results)
            response.results = [SetParametersResult(successful=False, reason=r) if r else next(results)
                                 for r in reasons]
            return response
        return guarded

    def atomic(callback):
        def guarded(request, response):
            reason = next(filter(None, map(_type_error, request.parameters)), None)
            if reason is None:
                return callback(request, response)
            response.result = SetParametersResult(successful=False, reason=reason)
            return response
        return guarded

    for service in node.services:
        if service.srv_type is SetParameters:
            service.callback = per_parameter(service.callback)
        elif service.srv_type is SetParametersAtomically:
            service.callback = atomic(service.callback)


def serialized_messages_ok(joint_name: str, frame_id: str) -> bool:
    """Whether the serialized profile and path of msg_adapters are, with this rmw, the messages' own.

    Checks a three-sample profile and path with the node's joint and frame names
    (the strings fix the layout of every element) against the object adapters,
    through the rmw's (de)serialization (msg_adapters.cdr.same_message).
    """
    t = np.array([0.0, 0.5, 1.25])
    profile = WinchProfile(times=t, tether_length=1.5 * t, cable_rate=t - 0.75, cable_accel=-t, tension=t + 2.0,
                           reduced_mass=1.0, ejection_time=1.25)
    path = PayloadPath(times=t, rho=t - 1.0, eta=2.0 * t, ejection_time=1.25)
    try:
        return (same_message(to_joint_trajectory(profile, joint_name, frame_id),
                             serialize_joint_trajectory(profile, joint_name, frame_id))
                and same_message(to_path(path, frame_id), serialize_path(path, frame_id)))
    except Exception:  # noqa: BLE001 -- any failure means: publish message objects
        return False


@dataclass(frozen=True)
class _Stream:
    """What the setpoint timer streams: the last good plan's profile and its clock."""

    profile: WinchProfile
    joint_name: str
    started: float          # time.monotonic() at publication (s)
    time_scale: float       # plan seconds per wall second
    ejection_ns: int        # planned ejection time (ns since the epoch); 0 = use the node clock


class PlannerNode(Node):
    """The ``tether_planner`` node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        for spec in PARAMETERS:
            self.declare_parameter(spec.name, spec.default, spec.descriptor())
        values = {name: self.get_parameter(name).value for name in PARAMETER_NAMES}
        check_parameters(values)  # an invalid --params-file stops the node here, with the reason
        # The parameter callback and the service's snapshot share this lock
        # (nav2 planner_server's dynamic_params_lock_), so a plan never sees half an update.
        self._lock = threading.Lock()
        self._values = values
        self._output_lock = threading.Lock()
        self._stream = None
        self._stopping = threading.Event()
        self.context.on_shutdown(self.request_stop)
        self._joint_name = values["joint_name"]
        self._frame_id = values["frame_id"]
        self._serialized = serialized_messages_ok(self._joint_name, self._frame_id)
        if not self._serialized:
            self.get_logger().warning("serialized profile and path do not match this rmw's serialization: "
                                      "publishing message objects (slower)")
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        guard_parameter_services(self)

        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._profile_pub = self.create_publisher(JointTrajectory, "~/winch_profile", latched)
        self._path_pub = self.create_publisher(Path, "~/payload_path", latched)
        self._report_pub = self.create_publisher(DiagnosticArray, "~/plan_report", latched)
        stream_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.VOLATILE)
        self._setpoint_pub = self.create_publisher(JointState, "~/setpoint", stream_qos)

        # The first plan must not be the call that compiles the arc kernels (about 9 s without a cache).
        seconds = warm_up()
        if seconds > 1.0:
            self.get_logger().info(f"compiled the arc kernels in {seconds:.1f} s (cached for later starts)")

        self._service_group = MutuallyExclusiveCallbackGroup()
        self._timer_group = MutuallyExclusiveCallbackGroup()
        self._plan_srv = self.create_service(Trigger, "~/plan", self._on_plan, callback_group=self._service_group)
        self._stream_timer = self.create_timer(1.0 / values["stream_rate"], self._on_stream_tick,
                                               callback_group=self._timer_group)
        self.get_logger().info("ready: call ~/plan (std_srvs/srv/Trigger) to plan")

    # ---- parameters -----------------------------------------------------------------

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        """Validate the candidate set (current values + changes); commit it when valid.

        rclpy has already checked types, ranges and read-only flags. This is the
        node's only on-set callback, so accepting here means the change is applied:
        committing under the lock keeps concurrent set requests from validating
        against a stale base.
        """
        ours = {p.name: p.value for p in parameters if p.name in self._values}
        if not ours:
            return SetParametersResult(successful=True)
        with self._lock:
            candidate = dict(self._values, **ours)
            try:
                check_parameters(candidate)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self._values = candidate
        return SetParametersResult(successful=True)

    def set_parameters(self, parameter_list):
        """Node.set_parameters, with every rejection reason naming its parameter."""
        self._check_declared(parameter_list)
        return [self._name_in_reason([p], r) for p, r in zip(parameter_list, super().set_parameters(parameter_list))]

    def set_parameters_atomically(self, parameter_list):
        """Node.set_parameters_atomically (also behind the services), the reason naming the parameter."""
        self._check_declared(parameter_list)
        return self._name_in_reason(parameter_list, super().set_parameters_atomically(parameter_list))

    def _check_declared(self, parameter_list) -> None:
        # rclpy's own check consumes its generator before raising, so its message lists no names.
        undeclared = [p.name for p in parameter_list if not self.has_parameter(p.name)]
        if undeclared:
            raise ParameterNotDeclaredException(undeclared)

    def _name_in_reason(self, parameter_list, result: SetParametersResult) -> SetParametersResult:
        """rclpy's type-check reasons ("Wrong parameter type, ...") do not say which parameter: prefix it."""
        if result.successful or any(p.name in result.reason for p in parameter_list):
            return result
        for p in parameter_list:
            if p.type_ != self.get_parameter(p.name).type_:
                result.reason = f"{p.name}: {result.reason} (value {p.value!r})"
                break
        return result

    def _after_set_parameters(self, parameters) -> None:
        changed = [f"{p.name}={p.value!r}" for p in parameters if p.name in PARAMETER_NAMES]
        if changed:
            self.get_logger().info(f"parameters set ({', '.join(changed)}); call ~/plan to re-plan")

    def parameter_snapshot(self) -> dict:
        """One consistent copy of the planner's parameter values."""
        with self._lock:
            return dict(self._values)

    # ---- planning -------------------------------------------------------------------

    def request_stop(self) -> None:
        """Ask a plan in progress to be abandoned (shutdown: SIGINT, SIGTERM, context shutdown)."""
        self._stopping.set()

    def _on_plan(self, request, response):
        response.success, response.message = self._abandonable(self.plan_and_publish, self.parameter_snapshot())
        return response

    def _abandonable(self, work, values: dict):
        """``work(values)`` in a daemon thread; its result, or an error answer once the node is stopping.

        The executor's worker threads are joined at interpreter exit, so a plan computed
        in one would keep a stopped node alive until the plan ends (minutes for a hard
        problem). This callback only waits, checking the stop flag every
        :data:`STOP_POLL` s; an abandoned plan dies with the process and publishes nothing.
        """
        result = []
        done = threading.Event()

        def target():
            try:
                result.append(work(values))
            finally:
                done.set()

        threading.Thread(target=target, name="plan", daemon=True).start()
        while not done.wait(STOP_POLL):
            if self._stopping.is_set():
                return False, error_message(NOT_CONVERGED, "plan abandoned: the node is shutting down")
        return result[0]

    def plan_and_publish(self, values: dict):
        """Plan with ``values``; on success publish the latched topics.

        Returns
        -------
        (bool, str)
            The Trigger response's success and message. Never raises: this runs
            inside a service callback, and an exception there would take the
            node (and the last good plan) down.
        """
        try:
            problem = check_parameters(values)
        except ValueError as exc:
            return False, error_message(INVALID_PARAMETERS, str(exc))
        try:
            solution = plan(problem, should_stop=self._stopping.is_set)
        except ValueError as exc:
            return False, error_message(INVALID_PARAMETERS, str(exc))
        except Exception as exc:  # noqa: BLE001 -- any optimizer failure is a failed plan, not a crash
            return False, error_message(NOT_CONVERGED, f"planner failed: {type(exc).__name__}: {exc}")
        if self._stopping.is_set():  # abandoned: the node is going away, publish nothing
            return False, error_message(NOT_CONVERGED, "plan abandoned: the node is shutting down")
        code = error_for_status(solution.status)
        if code is not None:
            self.get_logger().warning(f"plan failed ({code}): {solution.message}")
            return False, error_message(code, solution.message)
        try:
            return True, self._publish(solution, values)
        except Exception as exc:  # noqa: BLE001 -- nothing published: the last good plan stays latched
            self.get_logger().error(f"publishing the plan failed: {type(exc).__name__}: {exc}")
            return False, error_message(NOT_CONVERGED, f"sampling the plan failed: {type(exc).__name__}: {exc}")

    def _publish(self, solution, values: dict) -> str:
        """Build every message first, then publish them together; returns the response JSON."""
        plan_id = uuid.uuid4().hex
        mass = reduced_mass(values["payload_mass"], values["orbiter_mass"])
        ejection_time = values["ejection_time"]
        profile, path = sample_plan(solution, values["profile_rate"], mass, ejection_time)
        plan_json = solution.to_json_dict()
        response = success_message(plan_json, plan_id)
        report = dict(plan_json, plan_id=plan_id, reduced_mass_kg=mass, payload_mass_kg=values["payload_mass"],
                      orbiter_mass_kg=values["orbiter_mass"], profile_rate_hz=profile.rate_hz,
                      profile_decimated=profile.decimated, profile_points=int(profile.times.size),
                      published_time_ns=self.get_clock().now().nanoseconds)
        if self._serialized:  # the same messages, as bytes for Publisher.publish
            large = (serialize_joint_trajectory(profile, self._joint_name, self._frame_id),
                     serialize_path(path, self._frame_id))
        else:
            large = (to_joint_trajectory(profile, self._joint_name, self._frame_id), to_path(path, self._frame_id))
        messages = (*large, to_diagnostic_array(report, self._joint_name, ejection_time))
        if profile.decimated:
            self.get_logger().warning(f"winch profile decimated to {profile.rate_hz:.6g} Hz "
                                      f"({MAX_PROFILE_POINTS} points at most)")
        with self._output_lock:
            self._profile_pub.publish(messages[0])
            self._path_pub.publish(messages[1])
            self._report_pub.publish(messages[2])
            self._stream = _Stream(profile=profile, joint_name=self._joint_name, started=time.monotonic(),
                                   time_scale=values["stream_time_scale"],
                                   ejection_ns=seconds_to_ns(ejection_time))
        self.get_logger().info(f"plan {plan_id}: {solution.message}")
        return response

    # ---- streaming ------------------------------------------------------------------

    def _on_stream_tick(self):
        stream = self._stream
        if stream is None:
            return
        plan_time = (time.monotonic() - stream.started) * stream.time_scale
        released = plan_time >= stream.profile.duration
        if released:
            plan_time = stream.profile.duration
        position, velocity, effort = stream.profile.setpoint(plan_time)
        if stream.ejection_ns:
            stamp_ns = stream.ejection_ns + seconds_to_ns(plan_time)
        else:
            stamp_ns = self.get_clock().now().nanoseconds
        self._setpoint_pub.publish(setpoint_to_joint_state(stream.joint_name, stamp_ns, position, velocity, effort))
        if released:
            # The release setpoint is the last one; a newer plan may have replaced it meanwhile.
            with self._output_lock:
                if self._stream is stream:
                    self._stream = None


def main(args=None):
    """Console script ``planner_node`` (``ros2 run tether_planner planner_node``)."""
    return run_node(PlannerNode, NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
