"""The parameter layer of both nodes: spec tables, typed snapshots, validate-then-apply, QoS.

Each node has a table of :class:`ParameterSpec` (default, descriptor with units and a
finite range) and a frozen, typed snapshot of a valid parameter set
(:class:`PlannerSettings`, :class:`WinchSimSettings`) built by a function that raises
ValueError naming the parameter. :class:`ParameterLayer` declares the table, builds the
start-up snapshot (an invalid ``--params-file`` stops the node there), **validates** a
change in the on-set callback by building the candidate's snapshot, and **applies** it
in the post-set callback, as nav2's ``nav2_util::ParameterHandler`` and the rclpy demos
(``demo_nodes_py/parameters/set_parameters_callback.py``) split the two. The rules
themselves are the core's (:mod:`tether_planner.problem`,
:class:`tether_planner.winch_dynamics.WinchParameters`,
:class:`tether_planner.trajectory_follower.Tolerances`): the nodes add only the
non-empty names.

The QoS profiles both nodes use are here too, so a publisher and its subscriber cannot
drift apart (a VOLATILE publisher with a TRANSIENT_LOCAL subscriber silently delivers
nothing).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable, Mapping

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tether_planner.problem import (
    DEFAULT_KEEP_OUT_RADIUS,
    DEFAULT_MAX_SOLVE_TIME,
    DEFAULT_ORBITER_MASS,
    DEFAULT_PAYLOAD_MASS,
    MAX_EXTRA_STARTS,
    MAX_TENSION_ARCS,
    MODELS,
    OBJECTIVES,
    RANGES,
    LoftingProblem,
    problem_from_mapping,
)
from tether_planner.trajectory_follower import TOLERANCE_RANGE, Tolerances
from tether_planner.winch_dynamics import PARAMETER_RANGES, WinchParameters
from tether_planner.winch_profile import MAX_PROFILE_POINTS


def latched_qos(depth: int = 1) -> QoSProfile:
    """RELIABLE, TRANSIENT_LOCAL, keep the last ``depth``: a late subscriber gets the last sent.

    A subscriber that must not miss a message of a quick succession asks for a deeper queue.
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def stream_qos(depth: int = 10) -> QoSProfile:
    """RELIABLE, VOLATILE, keep the last ``depth``: only what comes after a subscriber joins."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


LATCHED_QOS = latched_qos()
"""The plan's topics (profile, path, report) and ~/tracking: a late subscriber gets the last."""
STREAM_QOS = stream_qos()
"""Streams (~/setpoint, ~/joint_states): only what is published after a subscriber joins."""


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
        """Return the ParameterDescriptor (a float or integer range, by the default's type)."""
        d = ParameterDescriptor(
            name=self.name,
            description=self.description,
            read_only=self.read_only,
            additional_constraints=self.constraints,
        )
        if self.range is not None and isinstance(self.default, float):
            d.floating_point_range = [
                FloatingPointRange(
                    from_value=float(self.range[0]), to_value=float(self.range[1]), step=0.0
                )
            ]
        elif self.range is not None:
            d.integer_range = [
                IntegerRange(from_value=int(self.range[0]), to_value=int(self.range[1]), step=0)
            ]
        return d


def check_nonempty_strings(values: Mapping, names) -> None:
    """Raise ValueError naming the first of ``names`` whose value is empty or only whitespace."""
    for name in names:
        if not str(values[name]).strip():
            raise ValueError(f"{name} must be a non-empty string, got {values[name]!r}")


class ParameterLayer:
    """A node's parameters: declared from a spec table, validated on set, applied after set.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : sequence of ParameterSpec
        Declared in order (a spec already declared by the node is read, not declared again).
    build : callable
        ``build(values) -> snapshot``: the typed snapshot of a full parameter set, raising
        ValueError naming the parameter when the set is invalid.
    on_applied : callable, optional
        ``on_applied(previous, snapshot, changed)`` after a change is applied (``changed``:
        name -> new value of the layer's parameters that were set).

    Concurrency: ``set_parameters`` calls may run in several threads (the parameter
    services, a node's own calls). The on-set callback validates against the last
    *accepted* set, under a lock, so two concurrent changes never validate against the
    same stale base; rclpy applies every accepted change (no check runs after the
    callbacks), and the post-set callback then publishes the accepted snapshot.
    """

    def __init__(self, node: Node, specs, build: Callable, on_applied: Callable = None):
        self._names = frozenset(spec.name for spec in specs)
        for spec in specs:
            if not node.has_parameter(spec.name):
                node.declare_parameter(spec.name, spec.default, spec.descriptor())
        values = {spec.name: node.get_parameter(spec.name).value for spec in specs}
        self._build = build
        self._on_applied = on_applied
        snapshot = build(values)  # an invalid --params-file stops the node here, with the reason
        self._lock = threading.Lock()
        self._values, self._snapshot = values, snapshot
        self._accepted = (values, snapshot)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _validate(self, parameters) -> SetParametersResult:
        ours = {p.name: p.value for p in parameters if p.name in self._names}
        if not ours:
            return SetParametersResult(successful=True)
        with self._lock:
            candidate = dict(self._accepted[0], **ours)
            try:
                self._accepted = (candidate, self._build(candidate))
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, parameters) -> None:
        changed = {p.name: p.value for p in parameters if p.name in self._names}
        if not changed:
            return
        with self._lock:
            previous = self._snapshot
            self._values, self._snapshot = self._accepted
            snapshot = self._snapshot
        if self._on_applied is not None:
            self._on_applied(previous, snapshot, changed)

    @property
    def snapshot(self):
        """The typed snapshot of the applied parameter set (one consistent read)."""
        with self._lock:
            return self._snapshot

    def values(self) -> dict:
        """A copy of the applied parameter values (name -> value)."""
        with self._lock:
            return dict(self._values)


# ---- the planner node ---------------------------------------------------------------

PLANNER_PARAMETERS = (
    ParameterSpec("v0", 10.0, "ejection speed v0 [m/s]", RANGES["v0"]),
    ParameterSpec(
        "tau_max", 2.0, "tether acceleration limit tau_max = T_max / M [m/s^2]", RANGES["tau_max"]
    ),
    ParameterSpec("t_final", 3600.0, "release time T_f after ejection [s]", RANGES["t_final"]),
    ParameterSpec(
        "orbit_period",
        5400.0,
        "period of the circular reference orbit [s]",
        RANGES["orbit_period"],
    ),
    ParameterSpec(
        "tension_arcs",
        1,
        "number of tension arcs N (2N - 1 switches); "
        f"0 = auto (searches N = 1..{MAX_TENSION_ARCS})",
        (0, MAX_TENSION_ARCS),
    ),
    ParameterSpec(
        "objective",
        "loft",
        "loft maximises the energy gain Delta E, deorbit minimises it",
        constraints="one of: " + ", ".join(OBJECTIVES),
    ),
    ParameterSpec(
        "model",
        "hill",
        "hill: Eq. 3 (the truth model the winch flies); paper: the paper's analytic arcs",
        constraints="one of: " + ", ".join(MODELS),
    ),
    ParameterSpec("zero_release_cable_rate", False, "side condition r_dot(T_f) = 0"),
    ParameterSpec("release_tangent", False, "side condition rho_dot(T_f) = 0"),
    ParameterSpec(
        "min_release_separation",
        0.0,
        "minimum payload-orbiter distance at release [m]",
        RANGES["min_release_separation"],
    ),
    ParameterSpec(
        "max_tether_length",
        0.0,
        "maximum tether length over the plan [m]; 0 = unlimited",
        RANGES["max_tether_length"],
    ),
    ParameterSpec(
        "max_reel_speed",
        0.0,
        "maximum reel-in speed on tension arcs [m/s]; 0 = unlimited",
        RANGES["max_reel_speed"],
    ),
    ParameterSpec(
        "reel_at_limit",
        True,
        "with max_reel_speed set, the winch reels at that speed where full tension would reel "
        "faster, with the tension that holds the reel-in speed; false: full tension on every "
        "tension arc",
    ),
    ParameterSpec(
        "min_tension_separation",
        0.0,
        "minimum separation while under tension [m]",
        RANGES["min_tension_separation"],
    ),
    ParameterSpec(
        "keep_out_radius",
        DEFAULT_KEEP_OUT_RADIUS,
        "radius of the sphere around the orbiter the payload never re-enters once it "
        "has left it [m]; 0 = none",
        RANGES["keep_out_radius"],
    ),
    ParameterSpec(
        "max_solve_time",
        DEFAULT_MAX_SOLVE_TIME,
        "planning time budget [s]: the best feasible plan found within it is returned",
        RANGES["max_solve_time"],
    ),
    ParameterSpec(
        "extra_starts",
        0,
        "more constrained local runs per arc structure after the search (a Hill plan also that "
        "many from plans screened in Eq. 3); each structure keeps the better plan, at about 0.1 s "
        "a run per structure in the paper model, 1-3 s in Eq. 3",
        (0, MAX_EXTRA_STARTS),
    ),
    ParameterSpec(
        "payload_mass", DEFAULT_PAYLOAD_MASS, "payload mass [kg]", RANGES["payload_mass"]
    ),
    ParameterSpec(
        "orbiter_mass", DEFAULT_ORBITER_MASS, "orbiter mass [kg]", RANGES["orbiter_mass"]
    ),
    ParameterSpec(
        "profile_rate",
        1.0,
        "winch-profile points per second of plan time [Hz] "
        f"(reduced to fit {MAX_PROFILE_POINTS} points)",
        (0.001, 100.0),
    ),
    ParameterSpec("joint_name", "tether_winch", "name of the winch joint", read_only=True),
    ParameterSpec(
        "frame_id",
        "orbiter_lvlh",
        "frame of payload_path: x = rho radial up, y = eta along-track [m]",
        read_only=True,
    ),
    ParameterSpec(
        "ejection_time",
        0.0,
        "planned ejection time [s since the epoch]; 0 = start at the first sample",
        RANGES["ejection_time"],
    ),
    ParameterSpec(
        "stream_rate", 10.0, "setpoint stream rate [Hz, wall time]", (0.1, 100.0), read_only=True
    ),
    ParameterSpec(
        "stream_time_scale",
        60.0,
        "plan seconds per wall second when streaming setpoints [s/s]",
        (0.01, 1e4),
    ),
)
PLANNER_NONEMPTY = ("joint_name", "frame_id")
"""Planner string parameters that name something (a joint, a frame) and so must not be empty."""


@dataclass(frozen=True)
class PlannerSettings:
    """A valid parameter set of the planner node.

    Attributes
    ----------
    problem : LoftingProblem
        The planning problem, with the masses and the ejection time (the core's checks).
    profile_rate : float
        Winch-profile points per second of plan time (Hz).
    stream_rate : float
        Setpoint stream rate (Hz, wall time).
    stream_time_scale : float
        Plan seconds per wall second when streaming (s/s).
    joint_name, frame_id : str
        Winch joint and payload_path frame.
    """

    problem: LoftingProblem
    profile_rate: float
    stream_rate: float
    stream_time_scale: float
    joint_name: str
    frame_id: str


def planner_settings(values: Mapping) -> PlannerSettings:
    """The PlannerSettings of a full parameter set (raises ValueError naming the parameter)."""
    check_nonempty_strings(values, PLANNER_NONEMPTY)
    return PlannerSettings(
        problem=problem_from_mapping(values),
        profile_rate=values["profile_rate"],
        stream_rate=values["stream_rate"],
        stream_time_scale=values["stream_time_scale"],
        joint_name=values["joint_name"],
        frame_id=values["frame_id"],
    )


# ---- the winch_sim node -------------------------------------------------------------

WINCH_PHYSICS = {
    "tether_stiffness": ("stiffness", "tether stiffness k while taut [N/m]"),
    "tether_damping": ("damping", "tether damping c while taut [N s/m]"),
    "drum_inertia": ("drum_inertia", "drum and motor inertia J [kg m^2]"),
    "drum_radius": ("drum_radius", "drum radius R_d [m]"),
    "motor_torque_limit": ("torque_limit", "motor torque limit [N m]"),
    "motor_speed_limit": ("speed_limit", "motor (drum) speed limit [rad/s]"),
    "tension_kp": ("tension_kp", "tension loop proportional gain [N/N]"),
    "tension_ki": ("tension_ki", "tension loop integral gain [1/s]"),
    "follow_bandwidth": (
        "follow_bandwidth",
        "free-arc follow loop and hold brake bandwidth [rad/s]",
    ),
    "tether_capacity": (
        "tether_capacity",
        "tether on the drum: the longest tether length a profile may ask for [m]",
    ),
}
"""winch_sim parameter -> (WinchParameters field, description)."""
WINCH_DEFAULT_JOINT = "tether_winch"
WINCH_JOINT_SPEC = ParameterSpec(
    "joint_name", WINCH_DEFAULT_JOINT, "name of the winch joint", read_only=True
)
"""Declared first: the tolerance parameters are named after the joint."""
WINCH_NONEMPTY = ("joint_name", "profile_topic", "plan_report_topic")


def winch_sim_parameters(joint_name: str) -> tuple:
    """Return the winch_sim parameters; the tolerances are named after the joint (ros2_control)."""
    defaults = WinchParameters()
    physics = tuple(
        ParameterSpec(name, float(getattr(defaults, field)), text, PARAMETER_RANGES[field])
        for name, (field, text) in WINCH_PHYSICS.items()
    )
    return physics + (
        ParameterSpec(
            "time_scale",
            1.0,
            "simulated seconds per clock second [s/s]; 1 = real time",
            (0.01, 1e4),
        ),
        ParameterSpec(
            "update_rate",
            50.0,
            "simulation update and joint_states rate [Hz, clock time]",
            (1.0, 1000.0),
            read_only=True,
        ),
        ParameterSpec(
            "tracking_rate",
            1.0,
            "~/tracking publication rate [Hz, clock time]",
            (0.1, 100.0),
            read_only=True,
        ),
        WINCH_JOINT_SPEC,
        ParameterSpec(
            "profile_topic",
            "/tether_planner/winch_profile",
            "winch profile topic (JointTrajectory)",
            read_only=True,
        ),
        ParameterSpec(
            "plan_report_topic",
            "/tether_planner/plan_report",
            "plan report topic (DiagnosticArray)",
            read_only=True,
        ),
        ParameterSpec(
            f"constraints.{joint_name}.trajectory",
            0.0,
            "largest tether length error during the flight [m]; 0 = not enforced; "
            "a violation stops the flight",
            TOLERANCE_RANGE,
        ),
        ParameterSpec(
            f"constraints.{joint_name}.goal",
            0.0,
            "largest tether length error at release [m]; 0 = not enforced; a violation is flagged",
            TOLERANCE_RANGE,
        ),
    )


@dataclass(frozen=True)
class WinchSimSettings:
    """A valid parameter set of the winch_sim node.

    Attributes
    ----------
    winch : WinchParameters
        Tether, drum, motor and controller parameters.
    tolerances : Tolerances
        ``constraints.<joint>.trajectory`` and ``.goal`` (m).
    time_scale : float
        Simulated seconds per clock second (s/s).
    update_rate, tracking_rate : float
        Simulation update and ~/tracking rates (Hz, clock time).
    joint_name, profile_topic, plan_report_topic : str
    """

    winch: WinchParameters
    tolerances: Tolerances
    time_scale: float
    update_rate: float
    tracking_rate: float
    joint_name: str
    profile_topic: str
    plan_report_topic: str

    @property
    def chunk(self) -> float:
        """Simulated seconds integrated per update (s)."""
        return self.time_scale / self.update_rate


def winch_sim_settings(values: Mapping) -> WinchSimSettings:
    """The WinchSimSettings of a full parameter set (raises ValueError naming the parameter)."""
    check_nonempty_strings(values, WINCH_NONEMPTY)
    joint = values["joint_name"]
    return WinchSimSettings(
        winch=WinchParameters(
            **{field: values[name] for name, (field, _) in WINCH_PHYSICS.items()}
        ),
        tolerances=Tolerances(
            trajectory=values[f"constraints.{joint}.trajectory"],
            goal=values[f"constraints.{joint}.goal"],
        ),
        time_scale=values["time_scale"],
        update_rate=values["update_rate"],
        tracking_rate=values["tracking_rate"],
        joint_name=joint,
        profile_topic=values["profile_topic"],
        plan_report_topic=values["plan_report_topic"],
    )
