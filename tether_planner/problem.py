"""The lofting problem (mission data, limits and side conditions, validated) and the plan.

Every rule an input must satisfy lives here (ranges, choices, the cross-field rule of
the separation limits, masses, the int32 release stamp), so the Python API, the
``tether-plan`` CLI and the planner node refuse the same input with the same
:class:`~tether_planner.errors.InvalidProblem` message; :func:`problem_from_mapping`
is the one reader of a flat parameter set (the CLI's arguments, the node's parameters).
A :class:`Plan` (ejection angle and switching times) is what the planner decides for a problem;
the single-plan functions (``evaluation.evaluate``, ``pmp.costates``, ``two_body.propagate``,
``hill_model.integrate_plan``, ``trajectory.sample_states``) take the two together.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields
from typing import Mapping

from .errors import InvalidProblem
from .orbit import ORBIT_PERIOD_RANGE, ReferenceOrbit

OBJECTIVES = ("loft", "deorbit")
MODELS = ("paper", "hill")
MAX_TENSION_ARCS = 5
"""Largest number of tension arcs the planner searches (also the ``auto`` cap)."""
MAX_EXTRA_STARTS = 64
"""Largest ``extra_starts``: more local runs per structure than this take minutes per plan."""

# Valid ranges, shared by the API, the CLI and the ROS parameter descriptors.
RANGES = {
    "v0": (0.01, 1000.0),  # ejection speed (m/s)
    "tau_max": (1e-4, 1000.0),  # tether acceleration limit (m/s^2)
    "t_final": (1.0, 86400.0),  # release time (s)
    "orbit_period": ORBIT_PERIOD_RANGE,  # reference orbit period (s)
    "min_release_separation": (0.0, 1.0e8),  # (m)
    "max_tether_length": (0.0, 1.0e9),  # (m); 0 = unlimited
    "max_reel_speed": (0.0, 1.0e5),  # (m/s); 0 = unlimited
    "min_tension_separation": (0.0, 1.0e8),  # (m)
    "keep_out_radius": (0.0, 1.0e6),  # (m); 0 = no keep-out sphere
    "max_solve_time": (0.01, 86400.0),  # planning time budget (s)
    "payload_mass": (1e-3, 1e7),  # (kg)
    "orbiter_mass": (1e-3, 1e9),  # (kg)
    "ejection_time": (0.0, 1e10),  # (s since the epoch); 0 = not stamped
}
STAMP_MAX_S = 2**31 - 1
"""Latest header stamp (s since the epoch): builtin_interfaces/Time.sec is an int32."""
DEFAULT_KEEP_OUT_RADIUS = 100.0
"""Default radius (m) of the sphere around the orbiter the payload never re-enters once out."""
DEFAULT_MAX_SOLVE_TIME = 10.0
"""Default planning time budget (s)."""
DEFAULT_PAYLOAD_MASS = 100.0
"""Default payload mass (kg)."""
DEFAULT_ORBITER_MASS = 100000.0
"""Default orbiter mass (kg)."""


def check_range(name: str, value, low: float, high: float) -> float:
    """Return ``value`` as float or raise InvalidProblem naming the parameter, value and range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidProblem(f"{name} must be a number in [{low:g}, {high:g}], got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and low <= value <= high):
        raise InvalidProblem(f"{name} must be in [{low:g}, {high:g}], got {value!r}")
    return value


def check_choice(name: str, value, choices) -> str:
    """Return ``value`` or raise InvalidProblem naming the parameter and its valid choices."""
    if value not in choices:
        raise InvalidProblem(
            f"{name} must be one of {', '.join(map(str, choices))}, got {value!r}"
        )
    return value


def check_tension_arcs(value):
    """Validate ``tension_arcs``: an integer in [1, MAX_TENSION_ARCS] or 'auto'."""
    if value == "auto":
        return value
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_TENSION_ARCS:
        raise InvalidProblem(
            f"tension_arcs must be an integer in [1, {MAX_TENSION_ARCS}] or 'auto', got {value!r}"
        )
    return value


def check_extra_starts(value) -> int:
    """Validate ``extra_starts``: an integer in [0, MAX_EXTRA_STARTS]."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_EXTRA_STARTS:
        raise InvalidProblem(
            f"extra_starts must be an integer in [0, {MAX_EXTRA_STARTS}], got {value!r}"
        )
    return value


@dataclass(frozen=True)
class SideConditions:
    """Optional constraints on a plan. Zero means "not imposed" for the limits.

    Attributes
    ----------
    zero_release_cable_rate : bool
        Impose r_dot(T_f) = 0 (paper's side condition).
    release_tangent : bool
        Impose rho_dot(T_f) = 0 (release tangency).
    min_release_separation : float
        Minimum payload-orbiter distance at release (m).
    max_tether_length : float
        Maximum separation r over the whole plan (m); 0 = unlimited.
    max_reel_speed : float
        Maximum reel-in speed -r_dot on the tension arcs (m/s); 0 = unlimited.
    min_tension_separation : float
        Minimum separation while under tension (m): a stricter limit than the keep-out sphere
        for the tension arcs only (say, to keep the taut tether clear of the orbiter's
        structure); 0 = only the keep-out sphere.
    keep_out_radius : float
        Radius of the sphere around the orbiter (m) that the payload, once it has first left
        it after ejection, never re-enters, on free and tension arcs alike (and so not at
        release either). Default 100 m; 0 turns it off (the paper's problem).
    reel_at_limit : bool
        With ``max_reel_speed`` set, the winch reels at that speed where full tension would
        reel faster (issue 12's boundary arc: the tension h^2 / r^3 of the constant-rate arc,
        below tau_max, until full tension is needed again), so a tension arc is never cut short
        for speed. Default true; false: the plan keeps full tension on every tension arc and
        stays under the limit (``LoftingProblem.reel_cap``). Both models fly it, each with its
        own tension that holds r_dot (the paper model's h^2 / r^3; Eq. 3's, with the gravity
        gradient and Coriolis terms).
    """

    zero_release_cable_rate: bool = False
    release_tangent: bool = False
    min_release_separation: float = 0.0
    max_tether_length: float = 0.0
    max_reel_speed: float = 0.0
    min_tension_separation: float = 0.0
    keep_out_radius: float = DEFAULT_KEEP_OUT_RADIUS
    reel_at_limit: bool = True

    def __post_init__(self):
        for name in (
            "min_release_separation",
            "max_tether_length",
            "max_reel_speed",
            "min_tension_separation",
            "keep_out_radius",
        ):
            object.__setattr__(self, name, check_range(name, getattr(self, name), *RANGES[name]))
        for name in ("zero_release_cable_rate", "release_tangent", "reel_at_limit"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidProblem(f"{name} must be true or false, got {getattr(self, name)!r}")
        # Cross-field: a separation the tether cannot reach is a request no plan meets.
        limit = self.max_tether_length
        for name in ("min_release_separation", "min_tension_separation"):
            if limit > 0.0 and getattr(self, name) > limit:
                raise InvalidProblem(
                    f"{name} must be in [0, max_tether_length = {limit:g}] m "
                    f"when max_tether_length is set, "
                    f"got {getattr(self, name)!r}"
                )


@dataclass(frozen=True)
class LoftingProblem:
    """A planning request.

    Attributes
    ----------
    v0 : float
        Ejection speed v_o (m/s).
    tau_max : float
        Tether acceleration limit tau+ = T_max / M (m/s^2).
    t_final : float
        Release time T_f after ejection (s).
    orbit_period : float
        Period of the circular reference orbit (s).
    objective : str
        'loft' maximises Delta E (Eq. 25); 'deorbit' minimises it.
    tension_arcs : int or 'auto'
        Number N of tension arcs (2N - 1 switching times), or 'auto' to search.
    model : str
        'paper' (analytic arcs, Eq. 9 and 11-22) or 'hill' (Eq. 3 integrated numerically).
    side : SideConditions
        Side conditions and limits.
    max_solve_time : float
        Planning time budget (s): the structure search returns the best feasible plan found
        within it, and says so when the budget ended the search.
    extra_starts : int
        More constrained local runs per arc structure (0 = none, at most MAX_EXTRA_STARTS), from
        the next-best points of its quasi-random sample, after the search has solved every
        structure: each structure keeps the better plan (about 0.1 s per run and structure in the
        paper model; the time budget still ends them). The plan chosen among the structures can
        still differ, and a Hill plan starts its refinement from other paper-model plans; a Hill
        plan then also runs that many per structure from the best plans of the quasi-random sample
        flown in Eq. 3 (1-3 s a run), where the paper model's basins are not the Hill model's.
    payload_mass, orbiter_mass : float
        Masses (kg): the tension of the winch profile is the reduced mass times tau (N). The
        optimization itself does not depend on them.
    ejection_time : float
        Planned ejection (s since the epoch), the stamp of the published plan; 0 = start at
        the first sample. The release stamp ``ejection_time + t_final`` must fit
        builtin_interfaces/Time (:data:`STAMP_MAX_S`).
    """

    v0: float = 10.0
    tau_max: float = 2.0
    t_final: float = 3600.0
    orbit_period: float = 5400.0
    objective: str = "loft"
    tension_arcs: object = 1
    model: str = "paper"
    side: SideConditions = field(default_factory=SideConditions)
    max_solve_time: float = DEFAULT_MAX_SOLVE_TIME
    extra_starts: int = 0
    payload_mass: float = DEFAULT_PAYLOAD_MASS
    orbiter_mass: float = DEFAULT_ORBITER_MASS
    ejection_time: float = 0.0

    def __post_init__(self):
        for name in (
            "v0",
            "tau_max",
            "t_final",
            "orbit_period",
            "max_solve_time",
            "payload_mass",
            "orbiter_mass",
            "ejection_time",
        ):
            object.__setattr__(self, name, check_range(name, getattr(self, name), *RANGES[name]))
        check_choice("objective", self.objective, OBJECTIVES)
        check_choice("model", self.model, MODELS)
        check_tension_arcs(self.tension_arcs)
        check_extra_starts(self.extra_starts)
        if not isinstance(self.side, SideConditions):
            raise InvalidProblem(f"side must be a SideConditions, got {type(self.side).__name__}")
        # The release is stamped ejection_time + t_final: it must fit the message's int32
        # seconds, or a plan would be computed and then fail to publish.
        latest = STAMP_MAX_S - self.t_final
        if self.ejection_time > latest:
            raise InvalidProblem(
                f"ejection_time must be in [0, {latest:.0f}] s (the release "
                f"stamp ejection_time + t_final must fit "
                f"builtin_interfaces/Time, at most {STAMP_MAX_S} s), "
                f"got {self.ejection_time!r}"
            )

    @property
    def reduced_mass(self) -> float:
        """Reduced mass M = m_p m_o / (m_p + m_o) (kg); tension (N) = M tau (m/s^2)."""
        return self.payload_mass * self.orbiter_mass / (self.payload_mass + self.orbiter_mass)

    @property
    def orbit(self) -> ReferenceOrbit:
        """The circular reference orbit."""
        return ReferenceOrbit.from_period(self.orbit_period)

    @property
    def reel_cap(self) -> float:
        """Reel-in speed (m/s) at which this problem's tension arcs reel at the limit; 0 = never.

        ``side.max_reel_speed`` with ``side.reel_at_limit``, else 0 (full tension on every tension
        arc, held under the limit as a side condition).
        """
        s = self.side
        return s.max_reel_speed if s.reel_at_limit else 0.0

    @property
    def sign(self) -> float:
        """+1 to maximise Delta E (loft), -1 to minimise it (deorbit)."""
        return 1.0 if self.objective == "loft" else -1.0


@dataclass(frozen=True)
class Plan:
    """A bang-bang plan: the ejection angle and the switching times of the tether tension.

    The tension is 0 (free arc, Eq. 7) or the full tau+ (tension arc, Eq. 11), switching at
    the zeros of the switching function (Eq. 6); the plan starts with a free arc at ejection.

    Attributes
    ----------
    theta0 : float
        Ejection angle theta_o of Eq. 23 (rad): the ejection velocity is
        -v0 (sin theta0, cos theta0) in (rho, eta); 0 ejects rearward (-eta), -pi/2 upward.
    switch_times : tuple of float
        Switching times (s after ejection): tension on at the first, off at the second, and
        so on; 2N - 1 times for N tension arcs ending at release at T_f, () for none.

    Only the types are checked here (a real number; a sequence of real numbers, stored as a
    tuple of float), so an optimizer's trial with its times out of order is still a Plan;
    ``evaluation.evaluate`` checks a given plan against its problem (theta0 in [-100, 100]
    rad, switching times strictly increasing in (0, T_f]).
    """

    theta0: float
    switch_times: tuple = ()

    def __post_init__(self):
        if isinstance(self.theta0, bool) or not isinstance(self.theta0, numbers.Real):
            raise InvalidProblem(f"theta0 must be a number (rad), got {self.theta0!r}")
        # A string or bytes is iterable and float() accepts its characters ("12" -> 1, 2;
        # b"1" -> 49): only a sequence of real numbers (not bools) is a list of times.
        try:
            items = (
                None
                if isinstance(self.switch_times, (str, bytes, bytearray, dict))
                else tuple(self.switch_times)
            )
        except TypeError:
            items = None
        if items is None or not all(
            isinstance(v, numbers.Real) and not isinstance(v, bool) for v in items
        ):
            raise InvalidProblem(
                f"switch_times must be a sequence of numbers (s), got {self.switch_times!r}"
            )
        object.__setattr__(self, "theta0", float(self.theta0))
        object.__setattr__(self, "switch_times", tuple(float(v) for v in items))


def batch_of_one(plan: Plan, problem: LoftingProblem) -> tuple:
    """The leading arguments of the batched kernels for ``plan`` alone.

    ``([theta0], [switch_times], v0, tau_max, t_final)`` (rad, s, m/s, m/s^2, s), as
    ``trajectory.arc_start_states`` and ``evaluation.plan_metrics`` take them; the orbit (or its
    rate) follows.
    """
    return (
        [plan.theta0],
        [list(plan.switch_times)],
        problem.v0,
        problem.tau_max,
        problem.t_final,
    )


_SIDE_FIELDS = tuple(f.name for f in fields(SideConditions))
_PROBLEM_FIELDS = tuple(f.name for f in fields(LoftingProblem) if f.name != "side")


def problem_from_mapping(values: Mapping, **overrides) -> LoftingProblem:
    """The LoftingProblem of a flat parameter set (the one reader of the CLI's and node's inputs).

    Parameters
    ----------
    values : mapping
        Keys named as the fields of LoftingProblem and SideConditions (the node's parameter
        names and the CLI's option names); other keys are ignored, missing ones take the
        defaults. ``tension_arcs`` 0 means 'auto' (a ROS integer parameter cannot be 'auto').
    **overrides
        Values that replace those of ``values`` (the CLI's ``family`` sets each t_final).

    Raises
    ------
    InvalidProblem
        Naming the parameter, its value and the valid range or choices.
    """
    values = dict(values, **overrides)
    problem = {name: values[name] for name in _PROBLEM_FIELDS if name in values}
    if problem.get("tension_arcs") == 0 and not isinstance(problem["tension_arcs"], bool):
        problem["tension_arcs"] = "auto"
    side = SideConditions(**{name: values[name] for name in _SIDE_FIELDS if name in values})
    return LoftingProblem(side=side, **problem)
