"""Reference circular orbit and the payload's release energy (Eq. 24, 25).

State convention used throughout the package (the paper's Fig. 1): the rotating
orbital frame has its origin at the orbiter, ``rho`` points radially up, ``eta``
points along-track (the orbiter's velocity is +eta), and the state vector is
``x = [rho, eta, rho_dot, eta_dot]`` in (m, m, m/s, m/s). The frame rotates at
+Omega, so the payload's velocity relative to the orbiter measured in nonrotating
axes is ``(rho_dot - Omega*eta, eta_dot + Omega*rho)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InvalidProblem

ORBIT_PERIOD_RANGE = (600.0, 1.0e6)
"""Accepted reference orbit periods (s): ``problem.RANGES['orbit_period']``."""
MU_EARTH = 3.986004418e14
"""Earth's gravitational parameter mu (m^3/s^2)."""

EARTH_RADIUS = 6.378137e6
"""Earth's equatorial radius (m), used to test that released orbits miss the Earth."""


@dataclass(frozen=True)
class ReferenceOrbit:
    """Circular orbit of the system's centre of mass.

    Attributes
    ----------
    radius : float
        Orbit radius R0 (m).
    mu : float
        Gravitational parameter (m^3/s^2).
    """

    radius: float
    mu: float = MU_EARTH

    def __post_init__(self):
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise InvalidProblem(f"orbit radius must be finite and > 0 m, got {self.radius!r}")
        if not (math.isfinite(self.mu) and self.mu > 0.0):
            raise InvalidProblem(f"mu must be finite and > 0 m^3/s^2, got {self.mu!r}")

    @classmethod
    def from_period(cls, period: float = 5400.0, mu: float = MU_EARTH) -> "ReferenceOrbit":
        """Circular orbit with the given period (s), in ORBIT_PERIOD_RANGE ([600, 1e6] s).

        The bounds admit a relative 1e-12 of rounding, so ``from_period(orbit.period)``
        of an orbit built at a bound round-trips.
        """
        low, high = ORBIT_PERIOD_RANGE
        if not (math.isfinite(period) and low * (1 - 1e-12) <= period <= high * (1 + 1e-12)):
            raise InvalidProblem(f"orbit_period must be in [{low:g}, {high:g}] s, got {period!r}")
        return cls(radius=(mu * (period / (2.0 * math.pi)) ** 2) ** (1.0 / 3.0), mu=mu)

    @property
    def omega(self) -> float:
        """Orbital angular rate Omega (rad/s)."""
        return math.sqrt(self.mu / self.radius**3)

    @property
    def period(self) -> float:
        """Orbital period (s)."""
        return 2.0 * math.pi / self.omega

    @property
    def speed(self) -> float:
        """Circular speed V0 (m/s)."""
        return math.sqrt(self.mu / self.radius)

    @property
    def energy(self) -> float:
        """Specific orbital energy of the circular orbit, -mu/(2 R0) (J/kg)."""
        return -0.5 * self.mu / self.radius


def inertial_relative_velocity(state, omega: float):
    """Payload velocity relative to the orbiter in nonrotating axes (m/s), shape (..., 2)."""
    x = np.asarray(state, dtype=float)
    return np.stack([x[..., 2] - omega * x[..., 1], x[..., 3] + omega * x[..., 0]], axis=-1)


def release_energy(state, orbit: ReferenceOrbit):
    """Payload's two-body specific energy at release, Eq. 24 (J/kg).

    The paper's Eq. 24 takes the payload's radius as R0 + rho and its inertial
    velocity as (rho_dot - Omega*eta, V0 + eta_dot + Omega*rho): rho is the
    altitude offset and eta the along-track offset. Eq. 25 is its exact
    second-order expansion, which a test checks.
    """
    x = np.asarray(state, dtype=float)
    w = inertial_relative_velocity(x, orbit.omega)
    kinetic = 0.5 * (w[..., 0] ** 2 + (orbit.speed + w[..., 1]) ** 2)
    return kinetic - orbit.mu / (orbit.radius + x[..., 0])


def delta_e_exact(state, orbit: ReferenceOrbit):
    """Energy gain E (Eq. 24) minus the circular orbit's energy (J/kg)."""
    return release_energy(state, orbit) - orbit.energy


def delta_e(state, orbit: ReferenceOrbit):
    """Energy gain to second order in the relative coordinates, Eq. 25 (J/kg)."""
    x = np.asarray(state, dtype=float)
    # The components of inertial_relative_velocity, without stacking them: the optimizer's line
    # searches call this for one plan at a time, where numpy's per-call overhead is the cost.
    w0 = x[..., 2] - orbit.omega * x[..., 1]
    w1 = x[..., 3] + orbit.omega * x[..., 0]
    mu, r0 = orbit.mu, orbit.radius
    return (
        0.5 * w0**2
        + orbit.speed * w1
        + 0.5 * w1**2
        + mu * x[..., 0] / r0**2
        - mu * x[..., 0] ** 2 / r0**3
    )


def delta_e_gradient(state, orbit: ReferenceOrbit):
    """Gradient of Eq. 25 with respect to [rho, eta, rho_dot, eta_dot], shape (..., 4).

    Units: (J/kg/m, J/kg/m, J/kg/(m/s), J/kg/(m/s)). It is the transversality
    condition lambda(T_f) of the Pontryagin check.
    """
    x = np.asarray(state, dtype=float)
    om = orbit.omega
    w = inertial_relative_velocity(x, om)
    mu, r0 = orbit.mu, orbit.radius
    d_wrad, d_wtan = w[..., 0], orbit.speed + w[..., 1]
    return np.stack(
        [
            om * d_wtan + mu / r0**2 - 2.0 * mu * x[..., 0] / r0**3,
            -om * d_wrad,
            d_wrad,
            d_wtan,
        ],
        axis=-1,
    )


def delta_e_hessian(orbit: ReferenceOrbit):
    """Hessian of Eq. 25 with respect to [rho, eta, rho_dot, eta_dot], shape (4, 4).

    Eq. 25 is quadratic in the state, so the Hessian is constant: w w^T summed over the two
    inertial relative velocity components w = (rho_dot - Omega eta, eta_dot + Omega rho), minus
    2 mu / R0^3 in (rho, rho). Units J/kg per product of the two components' units.
    """
    om = orbit.omega
    w_radial, w_along = np.array([0.0, -om, 1.0, 0.0]), np.array([om, 0.0, 0.0, 1.0])
    hessian = np.outer(w_radial, w_radial) + np.outer(w_along, w_along)
    hessian[0, 0] -= 2.0 * orbit.mu / orbit.radius**3
    return hessian


def delta_e_hessian_in(state, jacobian, state_hessian, orbit: ReferenceOrbit):
    """Hessian of Eq. 25 in variables z from the release state's derivatives, shape (n, m, m).

    d^2 Delta E/d z^2 = S^T E'' S + sum_r E'_r T[r] (:func:`delta_e_hessian`,
    :func:`delta_e_gradient`), symmetrised to the bit, for release states (n, 4), their Jacobians
    S = d x/d z (n, 4, m) and second derivatives T (n, 4, m, m); units those of z.
    """
    out = np.einsum("nia,ij,njb->nab", jacobian, delta_e_hessian(orbit), jacobian)
    out += np.einsum("ni,niab->nab", delta_e_gradient(state, orbit), state_hessian)
    return 0.5 * (out + np.swapaxes(out, 1, 2))


@dataclass(frozen=True)
class ReleasedOrbit:
    """Two-body orbit of the payload after release.

    Attributes
    ----------
    energy : float
        Specific energy, Eq. 24 (J/kg).
    apogee_radius : float
        Apoapsis radius (m); inf when the payload escapes.
    perigee_radius : float
        Periapsis radius (m).
    """

    energy: float
    apogee_radius: float
    perigee_radius: float


def released_orbit(state, orbit: ReferenceOrbit) -> ReleasedOrbit:
    """Apogee and perigee radii of the payload released in ``state`` (m).

    Uses the same geometry as Eq. 24: radius R0 + rho, radial speed
    rho_dot - Omega*eta, tangential speed V0 + eta_dot + Omega*rho.
    """
    x = np.asarray(state, dtype=float)
    w = inertial_relative_velocity(x, orbit.omega)
    radius = orbit.radius + float(x[0])
    v_tangential = orbit.speed + float(w[1])
    energy = float(release_energy(x, orbit))
    ang_mom = radius * v_tangential
    mu = orbit.mu
    ecc = math.sqrt(max(0.0, 1.0 + 2.0 * energy * ang_mom**2 / mu**2))
    p = ang_mom**2 / mu
    perigee = p / (1.0 + ecc)
    apogee = p / (1.0 - ecc) if ecc < 1.0 else math.inf
    return ReleasedOrbit(energy=energy, apogee_radius=apogee, perigee_radius=perigee)
