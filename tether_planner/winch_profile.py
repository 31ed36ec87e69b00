"""The winch profile and payload path of a plan, sampled for a winch follower.

A :class:`WinchProfile` is what a winch executes: tether paid out r (m), cable
rate r_dot (m/s, positive paying out), cable acceleration r_ddot (m/s^2) and the
commanded tension (N) at sample times from ejection to release. A
:class:`PayloadPath` is the payload's position relative to the orbiter at the
same instants, in the rotating orbital frame of the paper (rho radially up, eta
along-track).

Sample times
------------
A uniform grid k / rate (s), k = 0, 1, ..., plus the exact event instants: every
switching time, the peak reel-in instant (Eq. 30) and release T_f (always the
last sample). A grid point closer than :data:`MERGE_TOLERANCE` to an event is
dropped in favour of the event, so the times are strictly increasing even after
rounding to integer nanoseconds.

At a switching instant the state is continuous, but r_ddot and the tension are
those of the arc that STARTS there (the tension is piecewise constant: a
follower holding the tension of the latest sample reproduces it exactly). The
release sample belongs to the last arc; its cable rate is in general nonzero.

Decimation
----------
Very long plans at a high rate would give millions of samples. When the grid
plus the events would exceed :data:`MAX_PROFILE_POINTS`, the grid rate is
reduced to the largest rate that fits, and ``decimated`` is set on the result
(``rate_hz`` holds the rate used, ``requested_rate_hz`` the one asked for).
Event instants are never dropped.

This module is part of the numeric core: numpy/scipy only, no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .boundary_arc import constant_rate_tension
from .errors import InvalidProblem
from .hill_model import arc_rhs, integrate_plan
from .solution import PlanEvaluation
from .trajectory import arc_schedule, sample_states

MAX_PROFILE_POINTS = 20000
"""Largest number of samples of a profile or path (grid plus event instants)."""

MERGE_TOLERANCE = 1e-6
"""Samples closer than this (s) are merged, keeping the event instant."""


def reduced_mass(payload_mass: float, orbiter_mass: float) -> float:
    """Reduced mass M = m_p m_o / (m_p + m_o) (kg); tension (N) = M tau (m/s^2).

    Parameters
    ----------
    payload_mass, orbiter_mass : float
        Masses (kg), finite and positive.

    Raises
    ------
    ValueError
        When a mass is not a finite positive number.
    """
    for name, value in (("payload_mass", payload_mass), ("orbiter_mass", orbiter_mass)):
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not (math.isfinite(value) and value > 0.0)
        ):
            raise InvalidProblem(f"{name} must be a finite mass > 0 kg, got {value!r}")
    return float(payload_mass) * float(orbiter_mass) / (float(payload_mass) + float(orbiter_mass))


def _frozen_array(name: str, value, n=None) -> np.ndarray:
    arr = np.array(value, dtype=float).reshape(-1)
    if n is not None and arr.size != n:
        raise ValueError(f"{name} must have {n} samples like times, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got a NaN or infinite sample")
    arr.setflags(write=False)
    return arr


def _check_times(times) -> np.ndarray:
    t = _frozen_array("times", times)
    if t.size == 0:
        raise ValueError("times must hold at least one sample, got none")
    if t[0] < 0.0 or np.any(np.diff(t) <= 0.0):
        raise ValueError("times must be >= 0 s and strictly increasing")
    return t


@dataclass(frozen=True, eq=False)
class WinchProfile:
    """The winch's commanded trajectory, ejection (t = 0) to release.

    Attributes
    ----------
    times : ndarray, shape (n,)
        Sample times after ejection (s), strictly increasing, times[0] = 0.
    tether_length : ndarray, shape (n,)
        Tether paid out r (m).
    cable_rate : ndarray, shape (n,)
        r_dot (m/s); positive paying out, negative reeling in.
    cable_accel : ndarray, shape (n,)
        r_ddot (m/s^2), of the arc that starts at the sample.
    tension : ndarray, shape (n,)
        Commanded tension (N) = reduced_mass * tau, of the arc that starts at the sample.
    reduced_mass : float
        Reduced mass M of payload and orbiter (kg).
    ejection_time : float
        Planned ejection time (s since the epoch); 0 = start at the first sample.
    rate_hz : float
        Grid rate used (samples per second of plan time, Hz).
    requested_rate_hz : float
        Grid rate asked for (Hz); larger than ``rate_hz`` only when ``decimated``.
    decimated : bool
        The rate was reduced to stay within :data:`MAX_PROFILE_POINTS`.
    """

    times: np.ndarray
    tether_length: np.ndarray
    cable_rate: np.ndarray
    cable_accel: np.ndarray
    tension: np.ndarray
    reduced_mass: float
    ejection_time: float = 0.0
    rate_hz: float = math.nan
    requested_rate_hz: float = math.nan
    decimated: bool = False

    def __post_init__(self):
        t = _check_times(self.times)
        object.__setattr__(self, "times", t)
        for name in ("tether_length", "cable_rate", "cable_accel", "tension"):
            object.__setattr__(self, name, _frozen_array(name, getattr(self, name), t.size))
        if not (math.isfinite(self.reduced_mass) and self.reduced_mass > 0.0):
            raise ValueError(
                f"reduced_mass must be a finite mass > 0 kg, got {self.reduced_mass!r}"
            )
        if not (math.isfinite(self.ejection_time) and self.ejection_time >= 0.0):
            raise ValueError(
                f"ejection_time must be >= 0 s since the epoch, got {self.ejection_time!r}"
            )

    @property
    def tau(self) -> np.ndarray:
        """Tether acceleration tension / reduced_mass (m/s^2), shape (n,)."""
        return self.tension / self.reduced_mass

    @property
    def duration(self) -> float:
        """Time from ejection to the last sample (release) (s)."""
        return float(self.times[-1])

    def setpoint(self, t: float):
        """Setpoint at plan time t (s): (tether length m, cable rate m/s, tension N).

        Position and rate follow the cubic Hermite interpolant of (r, r_dot)
        between samples; the tension is that of the latest sample at or before t
        (exact, the tension being piecewise constant with a sample at each
        switch). Before the first sample and after the last, the end sample is held.
        """
        t = float(t)
        if t <= self.times[0]:
            return float(self.tether_length[0]), float(self.cable_rate[0]), float(self.tension[0])
        if t >= self.times[-1]:
            return (
                float(self.tether_length[-1]),
                float(self.cable_rate[-1]),
                float(self.tension[-1]),
            )
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        h = self.times[i + 1] - self.times[i]
        s = (t - self.times[i]) / h
        p0, p1 = self.tether_length[i], self.tether_length[i + 1]
        m0, m1 = self.cable_rate[i] * h, self.cable_rate[i + 1] * h
        pos = (
            (2 * s**3 - 3 * s**2 + 1) * p0
            + (s**3 - 2 * s**2 + s) * m0
            + (-2 * s**3 + 3 * s**2) * p1
            + (s**3 - s**2) * m1
        )
        vel = (
            (6 * s**2 - 6 * s) * p0
            + (3 * s**2 - 4 * s + 1) * m0
            + (-6 * s**2 + 6 * s) * p1
            + (3 * s**2 - 2 * s) * m1
        ) / h
        return float(pos), float(vel), float(self.tension[i])


@dataclass(frozen=True, eq=False)
class PayloadPath:
    """The payload's position relative to the orbiter, rotating orbital frame.

    Attributes
    ----------
    times : ndarray, shape (n,)
        Sample times after ejection (s), strictly increasing.
    rho : ndarray, shape (n,)
        Radial-up coordinate (m).
    eta : ndarray, shape (n,)
        Along-track coordinate, positive along the orbiter's velocity (m).
    ejection_time : float
        Planned ejection time (s since the epoch); 0 = start at the first sample.
    """

    times: np.ndarray
    rho: np.ndarray
    eta: np.ndarray
    ejection_time: float = 0.0

    def __post_init__(self):
        t = _check_times(self.times)
        object.__setattr__(self, "times", t)
        for name in ("rho", "eta"):
            object.__setattr__(self, name, _frozen_array(name, getattr(self, name), t.size))
        if not (math.isfinite(self.ejection_time) and self.ejection_time >= 0.0):
            raise ValueError(
                f"ejection_time must be >= 0 s since the epoch, got {self.ejection_time!r}"
            )


def _evaluation(plan) -> PlanEvaluation:
    """Accept a PlanSolution (its ``evaluation``) or a PlanEvaluation."""
    ev = getattr(plan, "evaluation", plan)
    if ev is None:  # a failed plan (tether_planner.solution.PlanSolution) carries no evaluation
        raise InvalidProblem(f"the plan failed and has nothing to sample: {plan.message}")
    if not isinstance(ev, PlanEvaluation):
        raise ValueError(
            f"plan must be a PlanSolution or PlanEvaluation, got {type(plan).__name__}"
        )
    return ev


def _check_rate(rate_hz) -> float:
    if (
        isinstance(rate_hz, bool)
        or not isinstance(rate_hz, (int, float))
        or not (math.isfinite(rate_hz) and rate_hz > 0.0)
    ):
        raise InvalidProblem(f"rate_hz must be a finite rate > 0 Hz, got {rate_hz!r}")
    return float(rate_hz)


def sample_times(plan, rate_hz: float):
    """Sample instants of a plan (see the module docstring).

    Parameters
    ----------
    plan : PlanSolution or PlanEvaluation
    rate_hz : float
        Requested grid rate (samples per second of plan time, Hz).

    Returns
    -------
    times : ndarray, shape (n,)
        Strictly increasing, from 0 to t_final (s).
    rate_used : float
        Grid rate after decimation (Hz).
    decimated : bool
        True when the rate was reduced to fit :data:`MAX_PROFILE_POINTS`.
    """
    ev = _evaluation(plan)
    rate = _check_rate(rate_hz)
    t_final = ev.t_final
    # Priority order: a cluster of near-equal events keeps its first member,
    # so an exact switch wins over a peak reel-in time found next to it.
    events = []
    for t in (0.0, *ev.switch_times, t_final, ev.peak_reel_in_time):
        if 0.0 <= t <= t_final and all(abs(t - e) > MERGE_TOLERANCE for e in events):
            events.append(float(t))
    events = np.sort(np.array(events))
    grid_budget = MAX_PROFILE_POINTS - events.size
    rate_used = rate
    if math.floor(t_final * rate) + 1 > grid_budget:
        rate_used = (grid_budget - 1) / t_final
    grid = np.arange(math.floor(t_final * rate_used) + 1) / rate_used
    grid = grid[grid <= t_final]
    near = np.abs(grid[:, None] - events[None, :]).min(axis=1) <= MERGE_TOLERANCE
    times = np.union1d(grid[~near], events)
    return times, rate_used, rate_used < rate


def _hill_states(ev: PlanEvaluation, times) -> np.ndarray:
    """States of a 'hill' plan at ``times`` from the dense numerical solution."""
    arcs, _, solutions = integrate_plan(ev.plan, ev.problem, model="hill")
    index = _arc_index(arcs, times)
    out = np.empty((times.size, 4))
    for i, sol in enumerate(solutions):
        sel = index == i
        if np.any(sel):
            out[sel] = np.asarray(sol(times[sel])).T
    return out


def _arc_index(arcs, times) -> np.ndarray:
    """Arc of each time; a switching instant belongs to the arc that starts there."""
    edges = np.array([a.t_start for a in arcs])
    return np.clip(np.searchsorted(edges, times, side="right") - 1, 0, len(arcs) - 1)


def plan_kinematics(plan, times):
    """Tether kinematics of a plan at ``times`` (s after ejection).

    Parameters
    ----------
    plan : PlanSolution or PlanEvaluation
    times : array_like, shape (n,)
        In [0, t_final] (s).

    Returns
    -------
    states : ndarray, shape (n, 4)
        [rho, eta, rho_dot, eta_dot] (m, m/s).
    r, r_dot, r_ddot : ndarray, shape (n,)
        Separation (m), cable rate (m/s) and cable acceleration (m/s^2):
        r_ddot = (v.v + x.a - r_dot^2)/r, a from the arc's equations of motion
        (paper model: Eq. 7 on free arcs, rotating Eq. 11 on tension arcs;
        'hill': Eq. 3). At r = 0 (ejection) the radial direction is the
        velocity's, the limit t -> 0+.
    tau : ndarray, shape (n,)
        Tether acceleration of the arc that starts at or contains each time (m/s^2); on a reel
        at the speed limit (``reel_at_limit``) the tension that holds r_dot, below tau_max.
    """
    ev = _evaluation(plan)
    t = np.asarray(times, dtype=float).reshape(-1)
    problem = ev.problem
    omega = problem.orbit.omega
    if ev.model == "hill":
        x = _hill_states(ev, t)
    else:
        x = sample_states(ev.plan, problem, t)
    arcs = arc_schedule(ev.switch_times, ev.t_final)
    index = _arc_index(arcs, t)
    acc = np.empty((t.size, 2))
    tau = np.zeros(t.size)
    for i, arc in enumerate(arcs):
        sel = index == i
        if np.any(sel):
            acc[sel] = arc_rhs(ev.model, arc.tension, ev.tau_max, omega)(0.0, x[sel])[:, 2:]
            tau[sel] = ev.tau_max if arc.tension else 0.0
    for start, end in ev.reel_at_limit:
        # The reel at the speed limit: the tension that holds r_dot, in the plan's model.
        sel = (t >= start) & (t < end)
        tau[sel] = np.clip(constant_rate_tension(x[sel], omega, ev.model), 0.0, ev.tau_max)
        acc[sel] = arc_rhs(ev.model, True, tau[sel], omega)(0.0, x[sel])[:, 2:]
    pos, vel, a = x[:, :2], x[:, 2:], acc
    r = np.hypot(pos[:, 0], pos[:, 1])
    speed = np.hypot(vel[:, 0], vel[:, 1])
    at_origin = r == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        direction = np.where(
            at_origin[:, None],
            vel / np.where(speed > 0, speed, 1.0)[:, None],
            pos / np.where(at_origin, 1.0, r)[:, None],
        )
        r_dot = np.einsum("ij,ij->i", direction, vel)
        r_ddot = np.where(
            at_origin,
            np.einsum("ij,ij->i", direction, a),
            (np.einsum("ij,ij->i", vel, vel) + np.einsum("ij,ij->i", pos, a) - r_dot**2)
            / np.where(at_origin, 1.0, r),
        )
    return x, r, r_dot, r_ddot, tau


def sample_plan(plan, rate_hz: float, reduced_mass: float, ejection_time: float = 0.0):
    """Sample a plan into its winch profile and payload path, at the same instants.

    Parameters
    ----------
    plan : PlanSolution or PlanEvaluation
    rate_hz : float
        Grid rate (samples per second of plan time, Hz); see the module docstring
        for the event instants added and for decimation.
    reduced_mass : float
        Reduced mass M (kg), see :func:`reduced_mass`; tension = M tau (N).
    ejection_time : float
        Planned ejection time (s since the epoch); 0 = start at the first sample.

    Returns
    -------
    WinchProfile, PayloadPath

    Raises
    ------
    ValueError
        For a non-positive rate or mass, or a negative ejection time.
    """
    times, rate_used, decimated = sample_times(plan, rate_hz)
    x, r, r_dot, r_ddot, tau = plan_kinematics(plan, times)
    profile = WinchProfile(
        times=times,
        tether_length=r,
        cable_rate=r_dot,
        cable_accel=r_ddot,
        tension=float(reduced_mass) * tau,
        reduced_mass=float(reduced_mass),
        ejection_time=float(ejection_time),
        rate_hz=rate_used,
        requested_rate_hz=float(rate_hz),
        decimated=bool(decimated),
    )
    path = PayloadPath(times=times, rho=x[:, 0], eta=x[:, 1], ejection_time=float(ejection_time))
    return profile, path


def build_winch_profile(
    plan, rate_hz: float, reduced_mass: float, ejection_time: float = 0.0
) -> WinchProfile:
    """The winch profile of a plan; see :func:`sample_plan`."""
    return sample_plan(plan, rate_hz, reduced_mass, ejection_time)[0]


def build_payload_path(plan, rate_hz: float, ejection_time: float = 0.0) -> PayloadPath:
    """The payload path of a plan, at the profile's instants; see :func:`sample_plan`."""
    times, _, _ = sample_times(plan, rate_hz)
    x = plan_kinematics(plan, times)[0]
    return PayloadPath(times=times, rho=x[:, 0], eta=x[:, 1], ejection_time=float(ejection_time))
