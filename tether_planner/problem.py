"""The lofting problem: mission data, limits and side conditions, validated."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .orbit import ReferenceOrbit

OBJECTIVES = ("loft", "deorbit")
MODELS = ("paper", "hill")
MAX_TENSION_ARCS = 5
"""Largest number of tension arcs the planner searches (also the ``auto`` cap)."""

# Valid ranges, shared by the API, the CLI and the ROS parameter descriptors.
RANGES = {
    "v0": (0.01, 1000.0),                 # ejection speed (m/s)
    "tau_max": (1e-4, 1000.0),            # tether acceleration limit (m/s^2)
    "t_final": (1.0, 86400.0),            # release time (s)
    "orbit_period": (600.0, 1.0e6),       # reference orbit period (s)
    "min_release_separation": (0.0, 1.0e8),   # (m)
    "max_tether_length": (0.0, 1.0e9),        # (m); 0 = unlimited
    "max_reel_speed": (0.0, 1.0e5),           # (m/s); 0 = unlimited
    "min_tension_separation": (0.0, 1.0e8),   # (m)
    "keep_out_radius": (0.0, 1.0e6),          # (m); 0 = no keep-out sphere
    "max_solve_time": (0.01, 86400.0),        # planning time budget (s)
}
DEFAULT_KEEP_OUT_RADIUS = 100.0
"""Default radius (m) of the sphere around the orbiter the payload never re-enters once it has left it."""
DEFAULT_MAX_SOLVE_TIME = 10.0
"""Default planning time budget (s)."""


def check_range(name: str, value, low: float, high: float) -> float:
    """Return ``value`` as float or raise ValueError naming the parameter, value and range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number in [{low:g}, {high:g}], got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and low <= value <= high):
        raise ValueError(f"{name} must be in [{low:g}, {high:g}], got {value!r}")
    return value


def check_choice(name: str, value, choices) -> str:
    """Return ``value`` or raise ValueError naming the parameter and its valid choices."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(str, choices))}, got {value!r}")
    return value


def check_tension_arcs(value):
    """Validate ``tension_arcs``: an integer in [1, MAX_TENSION_ARCS] or 'auto'."""
    if value == "auto":
        return value
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_TENSION_ARCS:
        raise ValueError(f"tension_arcs must be an integer in [1, {MAX_TENSION_ARCS}] or 'auto', got {value!r}")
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
    """

    zero_release_cable_rate: bool = False
    release_tangent: bool = False
    min_release_separation: float = 0.0
    max_tether_length: float = 0.0
    max_reel_speed: float = 0.0
    min_tension_separation: float = 0.0
    keep_out_radius: float = DEFAULT_KEEP_OUT_RADIUS

    def __post_init__(self):
        for name in ("min_release_separation", "max_tether_length", "max_reel_speed", "min_tension_separation",
                     "keep_out_radius"):
            object.__setattr__(self, name, check_range(name, getattr(self, name), *RANGES[name]))
        for name in ("zero_release_cable_rate", "release_tangent"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")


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

    def __post_init__(self):
        for name in ("v0", "tau_max", "t_final", "orbit_period", "max_solve_time"):
            object.__setattr__(self, name, check_range(name, getattr(self, name), *RANGES[name]))
        check_choice("objective", self.objective, OBJECTIVES)
        check_choice("model", self.model, MODELS)
        check_tension_arcs(self.tension_arcs)
        if not isinstance(self.side, SideConditions):
            raise ValueError(f"side must be a SideConditions, got {type(self.side).__name__}")

    @property
    def orbit(self) -> ReferenceOrbit:
        """The circular reference orbit."""
        return ReferenceOrbit.from_period(self.orbit_period)

    @property
    def sign(self) -> float:
        """+1 to maximise Delta E (loft), -1 to minimise it (deorbit)."""
        return 1.0 if self.objective == "loft" else -1.0
