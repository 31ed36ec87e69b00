"""ROS 2 planner node ``tether_planner``: the ``~/plan`` service and the latched plan topics.

Interface (docs/interfaces.md is the contract; README.md, "ROS 2 interface", the
user's guide):

* parameters: the planning problem, masses, sampling and streaming settings,
  declared with descriptors (units, finite ranges) from the table of
  ``nodes/parameters.py``; a change is validated in the on-set callback (the core's
  checks, by building the typed PlannerSettings) and applied in the post-set one, so
  the node never holds an invalid set;
* service ``~/plan`` (std_srvs/srv/Trigger): plans with one PlannerSettings snapshot;
  the message is the plan's compact JSON or an error JSON, the code from the typed
  error or status (msg_adapters.plan_response.ERROR_CODE_OF);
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
import traceback
import uuid
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from msg_adapters.cdr import same_message
from msg_adapters.payload_path import serialize_path, to_path
from msg_adapters.plan_report import report_values, to_diagnostic_array
from msg_adapters.plan_response import (
    NOT_CONVERGED,
    error_for_status,
    error_message,
    exception_message,
    success_message,
)
from msg_adapters.time import seconds_to_ns
from msg_adapters.winch_profile import (
    serialize_joint_trajectory,
    setpoint_to_joint_state,
    to_joint_trajectory,
)
from tether_planner.errors import PlanAbandoned, PlannerError
from tether_planner.nodes.parameters import (
    LATCHED_QOS,
    PLANNER_PARAMETERS,
    STREAM_QOS,
    ParameterLayer,
    PlannerSettings,
    planner_settings,
)
from tether_planner.nodes.rclpy_compat import NamedParameterReasons, guard_parameter_services
from tether_planner.nodes.spin import run_node
from tether_planner.optimizer import plan
from tether_planner.warm_up import warm_up
from tether_planner.winch_profile import MAX_PROFILE_POINTS, PayloadPath, WinchProfile, sample_plan

NODE_NAME = "tether_planner"
STOP_POLL = 0.05
"""How often (s) a waiting plan request checks whether the node is stopping."""


PARAMETERS = PLANNER_PARAMETERS
"""The node's parameters (tether_planner.nodes.parameters holds the table)."""
PARAMETER_NAMES = tuple(spec.name for spec in PARAMETERS)


def serialized_messages_ok(joint_name: str, frame_id: str) -> bool:
    """Whether msg_adapters' serialized profile and path are, with this rmw, the messages' own.

    Checks a three-sample profile and path with the node's joint and frame names
    (the strings fix the layout of every element) against the object adapters,
    through the rmw's (de)serialization (msg_adapters.cdr.same_message).
    """
    t = np.array([0.0, 0.5, 1.25])
    profile = WinchProfile(
        times=t,
        tether_length=1.5 * t,
        cable_rate=t - 0.75,
        cable_accel=-t,
        tension=t + 2.0,
        reduced_mass=1.0,
        ejection_time=1.25,
    )
    path = PayloadPath(times=t, rho=t - 1.0, eta=2.0 * t, ejection_time=1.25)
    try:
        return same_message(
            to_joint_trajectory(profile, joint_name, frame_id),
            serialize_joint_trajectory(profile, joint_name, frame_id),
        ) and same_message(to_path(path, frame_id), serialize_path(path, frame_id))
    except (ValueError, TypeError, AssertionError, RuntimeError):
        # What building (rosidl's setters assert), serializing (RCLError is a RuntimeError) or
        # decoding can raise: any of them means publish message objects.
        return False


@dataclass(frozen=True)
class _Stream:
    """What the setpoint timer streams: the last good plan's profile and its clock."""

    profile: WinchProfile
    joint_name: str
    started: float  # time.monotonic() at publication (s)
    time_scale: float  # plan seconds per wall second
    ejection_ns: int  # planned ejection time (ns since the epoch); 0 = use the node clock


class PlannerNode(NamedParameterReasons, Node):
    """The ``tether_planner`` node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        # The parameter layer's lock is the one the service's snapshot is read under
        # (nav2 planner_server's dynamic_params_lock_), so a plan never sees half an update.
        self._param_layer = ParameterLayer(
            self, PARAMETERS, planner_settings, self._after_set_parameters
        )
        settings = self._param_layer.snapshot
        self._output_lock = threading.Lock()
        self._stream = None
        self._stopping = threading.Event()
        self.context.on_shutdown(self.request_stop)
        self._joint_name = settings.joint_name
        self._frame_id = settings.frame_id
        self._serialized = serialized_messages_ok(self._joint_name, self._frame_id)
        if not self._serialized:
            self.get_logger().warning(
                "serialized profile and path do not match this rmw's "
                "serialization: publishing message objects (slower)"
            )
        guard_parameter_services(self)

        self._profile_pub = self.create_publisher(JointTrajectory, "~/winch_profile", LATCHED_QOS)
        self._path_pub = self.create_publisher(Path, "~/payload_path", LATCHED_QOS)
        self._report_pub = self.create_publisher(DiagnosticArray, "~/plan_report", LATCHED_QOS)
        self._setpoint_pub = self.create_publisher(JointState, "~/setpoint", STREAM_QOS)

        # The first plan must not be the call that compiles the arc kernels (about 9 s without
        # a cache).
        seconds = warm_up()
        if seconds > 1.0:
            self.get_logger().info(
                f"compiled the arc kernels in {seconds:.1f} s (cached for later starts)"
            )

        self._service_group = MutuallyExclusiveCallbackGroup()
        self._timer_group = MutuallyExclusiveCallbackGroup()
        self._plan_srv = self.create_service(
            Trigger, "~/plan", self._on_plan, callback_group=self._service_group
        )
        self._stream_timer = self.create_timer(
            1.0 / settings.stream_rate, self._on_stream_tick, callback_group=self._timer_group
        )
        self.get_logger().info("ready: call ~/plan (std_srvs/srv/Trigger) to plan")

    # ---- parameters -----------------------------------------------------------------

    def _after_set_parameters(self, previous, settings, changed) -> None:
        """Applied: the next plan uses them (a plan in progress keeps its snapshot)."""
        text = ", ".join(f"{name}={value!r}" for name, value in changed.items())
        self.get_logger().info(f"parameters set ({text}); call ~/plan to re-plan")

    def settings(self) -> PlannerSettings:
        """The typed snapshot of the current parameters (what the next plan uses)."""
        return self._param_layer.snapshot

    def parameter_snapshot(self) -> dict:
        """One consistent copy of the planner's parameter values (name -> value)."""
        return self._param_layer.values()

    # ---- planning -------------------------------------------------------------------

    def request_stop(self) -> None:
        """Ask a plan in progress to be abandoned (shutdown: SIGINT, SIGTERM, context shutdown)."""
        self._stopping.set()

    def _on_plan(self, request, response):
        response.success, response.message = self._abandonable(
            self.plan_and_publish, self.settings()
        )
        return response

    def _abandonable(self, work, settings: PlannerSettings):
        """``work(settings)`` in a daemon thread: its result, or an error once the node stops.

        The executor's worker threads are joined at interpreter exit, so a plan computed
        in one would keep a stopped node alive until the plan ends (minutes for a hard
        problem). This callback only waits, checking the stop flag every
        :data:`STOP_POLL` s; an abandoned plan dies with the process and publishes nothing.
        """
        result = []
        done = threading.Event()

        def target():
            try:
                result.append(work(settings))
            except Exception as exc:  # noqa: BLE001 -- the node's one outermost guard: a bug is a failed plan
                result.append(self._internal_error(exc))
            finally:
                done.set()

        threading.Thread(target=target, name="plan", daemon=True).start()
        while not done.wait(STOP_POLL):
            if self._stopping.is_set():
                abandoned = PlanAbandoned("plan abandoned: the node is shutting down")
                return False, exception_message(abandoned)
        return result[0]

    def _internal_error(self, exc: Exception):
        """Answer an exception no layer below expected.

        It is logged with its traceback and nothing is published, so the last good plan stays
        latched and the node keeps serving.
        """
        self.get_logger().error(
            "plan request failed with an internal error:\n"
            + "".join(traceback.format_exception(exc))
        )
        return False, error_message(NOT_CONVERGED, f"internal error: {type(exc).__name__}: {exc}")

    def plan_and_publish(self, settings: PlannerSettings):
        """Plan with ``settings``; on success publish the latched topics.

        Returns
        -------
        (bool, str)
            The Trigger response's success and message. A typed planner error
            (tether_planner.errors) is answered with its error code
            (msg_adapters.plan_response.ERROR_CODE_OF); anything else is the
            outermost guard's (:meth:`_abandonable`).
        """
        try:
            solution = plan(settings.problem, should_stop=self._stopping.is_set)
            if self._stopping.is_set():  # the node is going away: publish nothing
                raise PlanAbandoned("plan abandoned: the node is shutting down")
        except PlannerError as exc:
            return False, exception_message(exc)
        code = error_for_status(solution.status)
        if code is not None:
            self.get_logger().warning(f"plan failed ({code}): {solution.message}")
            return False, error_message(code, solution.message)
        try:
            return True, self._publish(solution, settings)
        except (ValueError, ArithmeticError) as exc:  # sampling refused it: the last plan stays
            reason = f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"publishing the plan failed: {reason}")
            return False, error_message(NOT_CONVERGED, f"sampling the plan failed: {reason}")

    def _publish(self, solution, settings: PlannerSettings) -> str:
        """Build every message first, then publish them together; returns the response JSON."""
        plan_id = uuid.uuid4().hex
        problem = settings.problem
        mass = problem.reduced_mass
        ejection_time = problem.ejection_time
        profile, path = sample_plan(solution, settings.profile_rate, mass, ejection_time)
        plan_json = solution.to_json_dict()
        response = success_message(plan_json, plan_id)
        report = report_values(
            plan_json, plan_id, problem, profile, self.get_clock().now().nanoseconds
        )
        if self._serialized:  # the same messages, as bytes for Publisher.publish
            large = (
                serialize_joint_trajectory(profile, self._joint_name, self._frame_id),
                serialize_path(path, self._frame_id),
            )
        else:
            large = (
                to_joint_trajectory(profile, self._joint_name, self._frame_id),
                to_path(path, self._frame_id),
            )
        messages = (*large, to_diagnostic_array(report, self._joint_name, ejection_time))
        if profile.decimated:
            self.get_logger().warning(
                f"winch profile decimated to {profile.rate_hz:.6g} Hz "
                f"({MAX_PROFILE_POINTS} points at most)"
            )
        with self._output_lock:
            self._profile_pub.publish(messages[0])
            self._path_pub.publish(messages[1])
            self._report_pub.publish(messages[2])
            self._stream = _Stream(
                profile=profile,
                joint_name=self._joint_name,
                started=time.monotonic(),
                time_scale=settings.stream_time_scale,
                ejection_ns=seconds_to_ns(ejection_time),
            )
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
        self._setpoint_pub.publish(
            setpoint_to_joint_state(stream.joint_name, stamp_ns, position, velocity, effort)
        )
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
