"""Truth model of the simulated winch: payload on an elastic tether reeled by a drum.

Physics
-------
* Payload: the full Hill equations (Eq. 3, gravity gradient included) for the
  relative state x = [rho, eta, rho_dot, eta_dot] (m, m/s); the tether pulls it
  along -r/|r| with the acceleration T / M, M the reduced mass (kg).
* Tether: from the drum at the orbiter to the payload, paid-out length L (m).
  Taut when the separation r exceeds L; then the tension is Kelvin-Voigt,
  T = max(0, k (r - L) + c (r_dot - L_dot)) (N); slack (r <= L) gives T = 0,
  so a slack tether never pushes and never pulls.
* Drum: inertia J (kg m^2), radius R_d (m). Sign convention (the joint's, see
  docs/interfaces.md): L_dot = R_d * omega, omega > 0 pays out; the motor torque
  tau_m > 0 drives the drum in the paying-out direction. The tether torque
  R_d * T also turns it in the paying-out direction, so
  J omega_dot = R_d T + tau_m, i.e. m_d L_ddot = T + tau_m / R_d with the
  drum's equivalent mass m_d = J / R_d^2 (kg).
* Motor: torque limit |tau_m| <= tau_max (N m) and a speed limit |omega| <=
  omega_max (rad/s) enforced by the drive's torque-speed envelope: the torque
  available in the direction of motion falls linearly to zero over the last
  :data:`SPEED_LIMIT_BAND` of omega_max and turns into braking beyond it
  (braking torque is always available). The tether can still drive the drum
  past the limit; the motor alone cannot.

Tension controller (runs continuously: drives close their tension loop far faster
than the simulator's update rate), in rim force F = tau_m / R_d (N):

* feedforward: F_ff = -T_ref + m_d a_ref, the force that holds the tension T_ref
  on the drum plus the drum's inertia times the profile's predicted reel
  acceleration a_ref (m/s^2);
* on a tension arc (T_ref > 0): PI on the tension error,
  F_fb = k_p (T - T_ref) + I, dI/dt = k_i (T - T_ref) (N), with conditional
  integration (frozen while the torque is clipped in the error's direction);
* on a free arc (T_ref = 0): the drum follows the payload so the tether stays at
  zero slack and zero tension: F_fb = m_d (2 w (r_dot - L_dot) + w^2 (r - L)) + k_p T
  with follow bandwidth w (rad/s), from the payload's measured range r and range
  rate r_dot (a ranging sensor on the orbiter); I decays at the rate w;
* after release or a stop (hold): the drum brakes to rest, F = -m_d 2 w L_dot.

The sum is converted to torque and clipped to the motor envelope.

This module is part of the numeric core: numpy/scipy only, no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .errors import NumericalFailure
from .hill_model import hill_rhs
from .orbit import ReferenceOrbit, delta_e, delta_e_exact, inertial_relative_velocity
from .problem import check_range

FOLLOW_SLACK = 0.01
"""Slack (m) the free-arc follow loop keeps in the tether, clear of taut-slack chatter."""

SPEED_LIMIT_BAND = 0.01
"""Fraction of the speed limit over which the driving torque fades to zero (dimensionless)."""

RTOL = 1e-9
"""Relative tolerance of the integration (dimensionless)."""
ATOL = np.array([1e-6, 1e-6, 1e-8, 1e-8, 1e-6, 1e-8, 1e-6])
"""Absolute tolerances of [rho, eta, rho_dot, eta_dot, L, L_dot, I] (m, m/s, N)."""
SAMPLE_STEP = 0.1
"""Spacing of the recorded samples inside an integration chunk (s)."""

#: Valid ranges of the parameters (units as in :class:`WinchParameters`).
PARAMETER_RANGES = {
    "stiffness": (1e-3, 1e7),
    "damping": (0.0, 1e7),
    "drum_inertia": (1e-6, 1e6),
    "drum_radius": (1e-3, 100.0),
    "torque_limit": (1e-3, 1e9),
    "speed_limit": (1e-3, 1e7),
    "tension_kp": (0.0, 1e3),
    "tension_ki": (0.0, 1e3),
    "follow_bandwidth": (1e-3, 1e3),
    "tether_capacity": (1.0, 1e10),
}

# Controller modes, chosen by the reference at each instant.
MODE_TENSION = "tension"
MODE_FOLLOW = "follow"
MODE_HOLD = "hold"


@dataclass(frozen=True)
class WinchParameters:
    """Tether, drum, motor and controller parameters.

    Attributes
    ----------
    stiffness : float
        Tether stiffness k (N/m) while taut.
    damping : float
        Tether damping c (N s/m) while taut.
    drum_inertia : float
        Drum and motor inertia J about the drum axis (kg m^2).
    drum_radius : float
        Drum radius R_d (m).
    torque_limit : float
        Motor torque limit tau_max (N m).
    speed_limit : float
        Motor (drum) speed limit omega_max (rad/s).
    tension_kp : float
        Proportional gain of the tension loop (N per N, dimensionless).
    tension_ki : float
        Integral gain of the tension loop (1/s).
    follow_bandwidth : float
        Bandwidth w of the free-arc follow loop and of the hold brake (rad/s).
    tether_capacity : float
        Tether on the drum (m): the longest length a profile may ask for. The
        default, 1e8 m, is beyond any real tether, so out of the box only
        nonsense is refused; set the drum's real capacity.
    """

    stiffness: float = 100.0
    damping: float = 50.0
    drum_inertia: float = 1.0
    drum_radius: float = 0.5
    torque_limit: float = 1000.0
    speed_limit: float = 2000.0
    tension_kp: float = 5.0
    tension_ki: float = 2.0
    follow_bandwidth: float = 2.0
    tether_capacity: float = 1e8

    def __post_init__(self):
        for name, (low, high) in PARAMETER_RANGES.items():
            object.__setattr__(self, name, check_range(name, getattr(self, name), low, high))

    @property
    def drum_mass(self) -> float:
        """Equivalent mass of the drum at its rim, J / R_d^2 (kg)."""
        return self.drum_inertia / self.drum_radius**2

    @property
    def max_tension(self) -> float:
        """Largest tension the motor can hold at the rim, tau_max / R_d (N).

        The profile's effort limit.
        """
        return self.torque_limit / self.drum_radius

    @property
    def reel_speed_limit(self) -> float:
        """Tether speed at the motor speed limit, R_d omega_max (m/s)."""
        return self.drum_radius * self.speed_limit


@dataclass(frozen=True)
class Reference:
    """What the controller is asked for at one instant.

    Attributes
    ----------
    length : float
        Tether length L_ref (m).
    rate : float
        Reel rate v_ref (m/s), positive paying out.
    accel : float
        Reel acceleration a_ref (m/s^2).
    tension : float
        Tension T_ref (N), >= 0.
    mode : str
        :data:`MODE_TENSION`, :data:`MODE_FOLLOW` or :data:`MODE_HOLD`.
    """

    length: float
    rate: float
    accel: float
    tension: float
    mode: str


HOLD = Reference(0.0, 0.0, 0.0, 0.0, MODE_HOLD)
"""The reference after release or a stop: brake the drum to rest, no tension."""


def range_and_rate(x):
    """Separation r (m) and its rate r_dot (m/s) of a state x (4,).

    At r = 0 the radial direction is taken along the velocity (the limit of the
    ejection, t -> 0+), so r_dot = |v| there.
    """
    r = math.hypot(x[0], x[1])
    if r > 0.0:
        return r, (x[0] * x[2] + x[1] * x[3]) / r
    return 0.0, math.hypot(x[2], x[3])


def tether_tension(
    r: float, r_dot: float, length: float, length_rate: float, p: WinchParameters
) -> float:
    """Kelvin-Voigt tension of the tether (N): zero when slack, never negative."""
    stretch = r - length
    if stretch <= 0.0:
        return 0.0
    return max(0.0, p.stiffness * stretch + p.damping * (r_dot - length_rate))


def motor_envelope(omega: float, p: WinchParameters):
    """Torque interval [low, high] (N m) the motor can deliver at drum speed omega (rad/s)."""
    band = SPEED_LIMIT_BAND * p.speed_limit
    # Driving torque fades to zero at the limit and becomes braking beyond it.
    fade_out = min(1.0, (p.speed_limit - omega) / band)
    fade_in = min(1.0, (p.speed_limit + omega) / band)
    return -p.torque_limit * fade_in, p.torque_limit * fade_out


@dataclass(frozen=True)
class ControlOutput:
    """Controller output at one instant.

    Attributes
    ----------
    torque : float
        Motor torque applied (N m), within the envelope.
    torque_command : float
        Torque before clipping (N m).
    integral_rate : float
        dI/dt of the tension integrator (N/s).
    torque_limited, speed_limited : bool
        The torque was clipped by the torque limit / by the speed-limit envelope.
    """

    torque: float
    torque_command: float
    integral_rate: float
    torque_limited: bool
    speed_limited: bool


def control(
    ref: Reference,
    tension: float,
    r: float,
    r_dot: float,
    length: float,
    length_rate: float,
    integral: float,
    p: WinchParameters,
) -> ControlOutput:
    """The tension controller (see the module docstring); forces in N, torques in N m."""
    m_d = p.drum_mass
    w = p.follow_bandwidth
    if ref.mode == MODE_HOLD:
        force, integral_rate, error = -2.0 * w * m_d * length_rate, -w * integral, 0.0
    elif ref.mode == MODE_FOLLOW:
        force = (
            m_d * ref.accel
            + m_d * (2.0 * w * (r_dot - length_rate) + w * w * (r + FOLLOW_SLACK - length))
            + p.tension_kp * tension
            + integral
        )
        integral_rate, error = -w * integral, 0.0
    else:
        error = tension - ref.tension
        force = -ref.tension + m_d * ref.accel + p.tension_kp * error + integral
        integral_rate = p.tension_ki * error
    command = p.drum_radius * force
    low, high = motor_envelope(length_rate / p.drum_radius, p)
    torque = min(max(command, low), high)
    clipped = torque != command
    # Conditional integration: no wind-up while the clip opposes the error.
    if clipped and error != 0.0 and (command > torque) == (error > 0.0):
        integral_rate = 0.0
    speed_limited = clipped and (
        (command > torque and high < p.torque_limit)
        or (command < torque and low > -p.torque_limit)
    )
    return ControlOutput(
        torque=torque,
        torque_command=command,
        integral_rate=integral_rate,
        torque_limited=clipped and not speed_limited,
        speed_limited=speed_limited,
    )


@dataclass(frozen=True)
class Chunk:
    """Samples recorded over one integration chunk (arrays of shape (n,) unless stated).

    Attributes
    ----------
    times : ndarray
        Simulation time (s).
    payload : ndarray, shape (n, 4)
        Payload state [rho, eta, rho_dot, eta_dot] (m, m/s); NaN after release.
    length, length_rate : ndarray
        Tether paid out L (m) and reel rate L_dot (m/s).
    tension : ndarray
        Measured tension (N); 0 after release.
    torque : ndarray
        Motor torque (N m).
    torque_limited, speed_limited : ndarray of bool
        The motor was at its torque limit / its speed limit.
    nfev : int
        Right-hand-side evaluations of the chunk.
    """

    times: np.ndarray
    payload: np.ndarray
    length: np.ndarray
    length_rate: np.ndarray
    tension: np.ndarray
    torque: np.ndarray
    torque_limited: np.ndarray
    speed_limited: np.ndarray
    nfev: int


@dataclass(frozen=True)
class ReleaseState:
    """The payload at release (the tether cut at the payload).

    Attributes
    ----------
    time : float
        Simulation time of the cut, after ejection (s).
    state : tuple of float
        [rho, eta, rho_dot, eta_dot] (m, m, m/s, m/s).
    delta_e : float
        Achieved energy gain, Eq. 25 (J/kg).
    delta_e_exact : float
        Achieved energy gain, Eq. 24 minus the circular orbit's energy (J/kg).
    release_speed : float
        Payload speed relative to the orbiter in nonrotating axes (m/s).
    separation : float
        Payload-orbiter distance r (m).
    cable_rate : float
        Range rate r_dot at the cut (m/s).
    """

    time: float
    state: tuple
    delta_e: float
    delta_e_exact: float
    release_speed: float
    separation: float
    cable_rate: float


def release_state(time: float, state, orbit: ReferenceOrbit) -> ReleaseState:
    """Measure a payload state at release: Eq. 25 and exact Delta E, speed, range."""
    x = np.asarray(state, dtype=float)
    r, r_dot = range_and_rate(x)
    w = inertial_relative_velocity(x, orbit.omega)
    return ReleaseState(
        time=float(time),
        state=tuple(float(v) for v in x),
        delta_e=float(delta_e(x, orbit)),
        delta_e_exact=float(delta_e_exact(x, orbit)),
        release_speed=float(math.hypot(w[0], w[1])),
        separation=r,
        cable_rate=r_dot,
    )


class WinchSimulation:
    """The truth model, integrated in chunks with scipy's ``solve_ivp``.

    The state is y = [rho, eta, rho_dot, eta_dot, L, L_dot, I] (m, m/s, N). Time
    t is simulation time after the last ejection (s). Before the first ejection
    the drum rests with no payload.

    Parameters
    ----------
    params : WinchParameters
    orbit : ReferenceOrbit
        Reference orbit (its rate Omega enters Eq. 3).
    reduced_mass : float
        Reduced mass M of payload and orbiter (kg); the payload's acceleration is T / M.
    method : str
        ``solve_ivp`` method. The taut tether is stiff (k / m_d against the
        orbital rate); Radau's implicit steps measured fastest here (about 3x
        fewer right-hand-side calls than LSODA or RK45 over a 900 s plan).
    """

    def __init__(
        self,
        params: WinchParameters,
        orbit: ReferenceOrbit,
        reduced_mass: float,
        method: str = "Radau",
    ):
        self.params = params
        self.orbit = orbit
        self.reduced_mass = check_range("reduced_mass", reduced_mass, 1e-6, 1e12)
        self.method = method
        self.t = 0.0
        self.y = np.zeros(7)
        self.attached = False

    def eject(self, v0: float, theta0: float) -> None:
        """Eject a payload (Eq. 23) at t = 0 with the drum spun up to the tether's rate v0.

        The drum starts at the payload's range rate so the tether leaves the
        orbiter with zero slack; the tension integrator starts at zero.
        """
        v0 = check_range("v0", v0, 0.0, 1e5)
        theta0 = check_range("theta0", theta0, -100.0, 100.0)
        self.t = 0.0
        self.y = np.array([0.0, 0.0, -v0 * math.sin(theta0), -v0 * math.cos(theta0), 0.0, v0, 0.0])
        self.attached = True

    def release(self) -> ReleaseState:
        """Cut the tether at the payload; returns the payload's state at the cut."""
        out = release_state(self.t, self.y[:4], self.orbit)
        self.attached = False
        self.y[:4] = np.nan
        return out

    def tension(self, y=None) -> float:
        """Measured tether tension (N) in state y (default: the current state)."""
        y = self.y if y is None else y
        if not self.attached:
            return 0.0
        r, r_dot = range_and_rate(y[:4])
        return tether_tension(r, r_dot, y[4], y[5], self.params)

    def _evaluate(self, t: float, y, reference) -> tuple:
        ref = reference(t) if self.attached else HOLD
        p = self.params
        if self.attached:
            r, r_dot = range_and_rate(y[:4])
            tension = tether_tension(r, r_dot, y[4], y[5], p)
        else:
            r = r_dot = tension = 0.0
        out = control(ref, tension, r, r_dot, y[4], y[5], y[6], p)
        return tension, out

    def _rhs(self, t, y, reference):
        tension, out = self._evaluate(t, y, reference)
        dy = np.empty(7)
        if self.attached:
            dy[:4] = hill_rhs(y[:4], tension / self.reduced_mass, self.orbit.omega)
        else:
            dy[:4] = 0.0
        dy[4] = y[5]
        dy[5] = (tension + out.torque / self.params.drum_radius) / self.params.drum_mass
        dy[6] = out.integral_rate
        return dy

    def advance(self, t_end: float, reference, max_step: float = np.inf) -> Chunk:
        """Integrate from the current time to t_end (s) following ``reference``.

        Parameters
        ----------
        t_end : float
            End of the chunk (s), > the current time.
        reference : callable
            ``reference(t) -> Reference`` at simulation time t (s).
        max_step : float
            Largest integrator step (s).

        Returns
        -------
        Chunk
            Samples every :data:`SAMPLE_STEP` s and at t_end.

        Raises
        ------
        NumericalFailure
            When the integrator fails (its message is included).
        """
        t0 = self.t
        if not t_end > t0:
            raise ValueError(f"t_end must be > the current time {t0!r} s, got {t_end!r}")
        n = max(1, math.ceil((t_end - t0) / SAMPLE_STEP - 1e-9))
        t_eval = np.linspace(t0, t_end, n + 1)[1:]
        y0 = self.y.copy()
        if not self.attached:
            y0[:4] = 0.0
        # Radau's finite-difference Jacobian grows its step factor for the state
        # components the right-hand side ignores (the payload after release) until
        # the product overflows; harmless, as those columns are zero.
        with np.errstate(over="ignore"):
            sol = solve_ivp(
                self._rhs,
                (t0, t_end),
                y0,
                method=self.method,
                t_eval=t_eval,
                rtol=RTOL,
                atol=ATOL,
                max_step=max_step,
                args=(reference,),
            )
        if sol.status != 0:
            raise NumericalFailure(
                f"winch simulation failed at t={sol.t[-1] if sol.t.size else t0:g} s: "
                f"{sol.message}"
            )
        ys = sol.y.T
        self.t = float(t_end)
        self.y = ys[-1].copy()
        outs = [self._evaluate(t, y, reference) for t, y in zip(sol.t, ys, strict=True)]
        payload = ys[:, :4].copy()
        if not self.attached:
            payload[:] = np.nan
            self.y[:4] = np.nan
        return Chunk(
            times=sol.t.copy(),
            payload=payload,
            length=ys[:, 4].copy(),
            length_rate=ys[:, 5].copy(),
            tension=np.array([o[0] for o in outs]),
            torque=np.array([o[1].torque for o in outs]),
            torque_limited=np.array([o[1].torque_limited for o in outs]),
            speed_limited=np.array([o[1].speed_limited for o in outs]),
            nfev=int(sol.nfev),
        )
