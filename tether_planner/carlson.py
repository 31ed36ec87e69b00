"""Carlson's symmetric elliptic integrals R_F, R_D, R_J, compiled for the arc kernels.

The duplication algorithms of B. C. Carlson, "Numerical computation of real or
complex elliptic integrals", Numer. Algorithms 10 (1995) 13-26 (DLMF 19.36(i)),
for real arguments: the duplication theorem shrinks the spread of the arguments
fourfold per pass until it is below Carlson's bound, then a fifth-order Taylor
series finishes (truncation error below 1e-16 relative). Compiled loops cannot
call scipy.special's ufuncs, hence these; the tests compare them with scipy's.
"""

from __future__ import annotations

import math

from .compiled import jit

_MAX_DUPLICATIONS = 60
_RF_BOUND = (3.0e-16) ** (-1.0 / 6.0)
"""Carlson's stopping factor (3 r)^(-1/6) for R_F, r = 1e-16."""
_RD_BOUND = (0.25e-16) ** (-1.0 / 6.0)
"""Carlson's stopping factor (r/4)^(-1/6) for R_D and R_J, r = 1e-16."""


@jit
def elliprf(x, y, z):
    """R_F(x, y, z) for x, y, z >= 0 with at most one zero (inf when two are zero)."""
    if x + y == 0.0 or y + z == 0.0 or x + z == 0.0:
        return math.inf
    a0 = (x + y + z) / 3.0
    q = _RF_BOUND * max(abs(a0 - x), abs(a0 - y), abs(a0 - z))
    x0, y0 = x, y
    a, scale = a0, 1.0
    for _ in range(_MAX_DUPLICATIONS):
        if not q * scale >= abs(a):  # also stops on NaN
            break
        sx, sy, sz = math.sqrt(x), math.sqrt(y), math.sqrt(z)
        lam = sx * sy + sy * sz + sz * sx
        x, y, z, a = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam), 0.25 * (a + lam)
        scale *= 0.25
    dx = (a0 - x0) * scale / a
    dy = (a0 - y0) * scale / a
    dz = -(dx + dy)
    e2 = dx * dy - dz * dz
    e3 = dx * dy * dz
    return (1.0 - e2 / 10.0 + e3 / 14.0 + e2 * e2 / 24.0 - 3.0 * e2 * e3 / 44.0) / math.sqrt(a)


@jit
def _rd_rj_series(dx, dy, dz, dp):
    """The fifth-order series shared by R_D (dp = dz) and R_J, Carlson (1995) Eq. 2.7/2.26."""
    e2 = dx * dy + dx * dz + dy * dz - 3.0 * dp * dp
    e3 = dx * dy * dz + 2.0 * e2 * dp + 4.0 * dp * dp * dp
    e4 = (2.0 * dx * dy * dz + e2 * dp + 3.0 * dp * dp * dp) * dp
    e5 = dx * dy * dz * dp * dp
    return (
        1.0
        - 3.0 * e2 / 14.0
        + e3 / 6.0
        + 9.0 * e2 * e2 / 88.0
        - 3.0 * e4 / 22.0
        - 9.0 * e2 * e3 / 52.0
        + 3.0 * e5 / 26.0
    )


@jit
def elliprd(x, y, z):
    """R_D(x, y, z) = R_J(x, y, z, z) for x, y >= 0 (not both zero) and z > 0."""
    if x + y == 0.0 or z == 0.0:
        return math.inf
    a0 = (x + y + 3.0 * z) / 5.0
    q = _RD_BOUND * max(abs(a0 - x), abs(a0 - y), abs(a0 - z))
    x0, y0 = x, y
    a, scale, total = a0, 1.0, 0.0
    for _ in range(_MAX_DUPLICATIONS):
        if not q * scale >= abs(a):
            break
        sx, sy, sz = math.sqrt(x), math.sqrt(y), math.sqrt(z)
        lam = sx * sy + sy * sz + sz * sx
        total += scale / (sz * (z + lam))
        x, y, z, a = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam), 0.25 * (a + lam)
        scale *= 0.25
    dx = (a0 - x0) * scale / a
    dy = (a0 - y0) * scale / a
    dz = -(dx + dy) / 3.0
    return scale * _rd_rj_series(dx, dy, dz, dz) / (a * math.sqrt(a)) + 3.0 * total


@jit
def _rc_one(e):
    """R_C(1, 1 + e) for e > -1 (Carlson's elementary integral, closed form)."""
    if abs(e) < 1e-4:
        return 1.0 - e / 3.0 + e * e / 5.0 - e * e * e / 7.0
    if e > 0.0:
        root = math.sqrt(e)
        return math.atan(root) / root
    root = math.sqrt(-e)
    return math.atanh(root) / root


@jit
def elliprj(x, y, z, p):
    """R_J(x, y, z, p) for x, y, z >= 0 with at most one zero and p > 0."""
    if x + y == 0.0 or y + z == 0.0 or x + z == 0.0 or p == 0.0:
        return math.inf
    a0 = (x + y + z + 2.0 * p) / 5.0
    delta = (p - x) * (p - y) * (p - z)
    q = _RD_BOUND * max(abs(a0 - x), abs(a0 - y), abs(a0 - z), abs(a0 - p))
    x0, y0, z0 = x, y, z
    a, scale, total = a0, 1.0, 0.0
    for _ in range(_MAX_DUPLICATIONS):
        if not q * scale >= abs(a):
            break
        sx, sy, sz, sp = math.sqrt(x), math.sqrt(y), math.sqrt(z), math.sqrt(p)
        lam = sx * sy + sy * sz + sz * sx
        d = (sp + sx) * (sp + sy) * (sp + sz)
        total += scale * _rc_one(scale * scale * scale * delta / (d * d)) / d
        x, y, z, p, a = (
            0.25 * (x + lam),
            0.25 * (y + lam),
            0.25 * (z + lam),
            0.25 * (p + lam),
            0.25 * (a + lam),
        )
        scale *= 0.25
    dx = (a0 - x0) * scale / a
    dy = (a0 - y0) * scale / a
    dz = (a0 - z0) * scale / a
    dp = -(dx + dy + dz) / 2.0
    return scale * _rd_rj_series(dx, dy, dz, dp) / (a * math.sqrt(a)) + 6.0 * total
