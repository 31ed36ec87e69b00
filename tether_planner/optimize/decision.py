"""The decision vector of a plan and the operations on it that keep it a plan.

z = [theta0 (rad), t_1/T_f, ..., t_k/T_f]: the ejection angle of Eq. 23 and the
k = 2N - 1 switching times of N tension arcs as fractions of T_f (tension on at
t_1, off at t_2, ...). Every arc is kept at least MIN_ARC_FRACTION of T_f long,
so the arc order never flips while optimizing.
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np

from ..compiled import contiguous, jit

MIN_ARC_FRACTION = 1e-4
"""Shortest arc allowed while optimizing, as a fraction of T_f."""


def split(z):
    """Ejection angles (m,) (rad) and switching fractions (m, k) of the rows of z."""
    z = np.atleast_2d(z)
    return z[:, 0], z[:, 1:]


def to_z(theta0: float, switch_times, t_final: float) -> np.ndarray:
    """Z of a plan given in physical units: theta0 (rad), switching times (s), T_f (s)."""
    return np.r_[float(theta0), np.asarray(switch_times, dtype=float) / float(t_final)]


def arc_fractions(z) -> np.ndarray:
    """Arc durations as fractions of T_f of a decision vector z (n,) or of each row of z (m, n)."""
    u = np.asarray(z, dtype=float)[..., 1:]
    arcs = np.empty(u.shape[:-1] + (u.shape[-1] + 1,))
    arcs[..., 0] = u[..., 0]
    arcs[..., 1:-1] = u[..., 1:] - u[..., :-1]
    arcs[..., -1] = 1.0 - u[..., -1]
    return arcs


def _arcs_of_one(z) -> list:
    """:func:`arc_fractions` of one plan z (n,), as Python floats.

    The solvers ask about one plan at a time, thousands of times a search, where numpy's
    per-call overhead is ten times the work.
    """
    bounds = [0.0, *np.asarray(z, dtype=float)[1:].tolist(), 1.0]
    return [b - a for a, b in itertools.pairwise(bounds)]


def ordering_ok(z) -> bool:
    """Arcs in order and no shorter than the minimum (with SLSQP's rounding allowance)."""
    if np.ndim(z) == 1:
        return all(arc >= MIN_ARC_FRACTION * (1.0 - 1e-6) for arc in _arcs_of_one(z))
    return bool((arc_fractions(z) >= MIN_ARC_FRACTION * (1.0 - 1e-6)).all())


def project_order(z):
    """Push switching fractions back into 0 < u_1 < ... < u_k < 1 with the minimum arc length."""
    z = np.array(z, dtype=float)
    if all(arc >= MIN_ARC_FRACTION for arc in _arcs_of_one(z)):
        return z
    return _projected_rows(z[None, :])[0]


def project_rows(z):
    """:func:`project_order` of every row of z (m, n), as a new array."""
    return _projected_rows(contiguous(np.array(z, dtype=float, ndmin=2)))


@jit
def _projected_rows(z):
    """:func:`project_rows`' arithmetic: a new array, the rows in order copied unchanged.

    A row with an arc shorter than MIN_ARC_FRACTION has its switching fractions clipped into
    their ranges, each kept MIN_ARC_FRACTION past the one before, then capped again.
    """
    out = z.copy()
    m, n = z.shape
    k = n - 1
    for r in range(m):
        short = 1.0 - z[r, k] < MIN_ARC_FRACTION
        previous = 0.0
        for i in range(1, n):
            short = short or z[r, i] - previous < MIN_ARC_FRACTION
            previous = z[r, i]
        if not short:
            continue
        for i in range(k):
            low, high = MIN_ARC_FRACTION * (i + 1), 1.0 - MIN_ARC_FRACTION * (k - i)
            u = min(max(z[r, i + 1], low), high)
            if i > 0:
                u = max(u, out[r, i] + MIN_ARC_FRACTION)
            out[r, i + 1] = u
        for i in range(k):
            out[r, i + 1] = min(out[r, i + 1], 1.0 - MIN_ARC_FRACTION * (k - i))
    return out


def degenerate(z) -> bool:
    """Some arc has shrunk to the minimum length: the structure wants fewer arcs."""
    if np.ndim(z) == 1:
        return any(arc <= 1.5 * MIN_ARC_FRACTION for arc in _arcs_of_one(z))
    return bool((arc_fractions(z) <= 1.5 * MIN_ARC_FRACTION).any())


def drop_collapsed_arcs(z) -> np.ndarray:
    """The plan z without its collapsed inner arcs (no longer than 1.5 x MIN_ARC_FRACTION).

    Removing inner arc i (switching times i - 1 and i) joins its two neighbours, which are of
    the same kind, so the plan flies the same up to the collapsed arc's few tenths of a second;
    the first arc (the coast from ejection) and the last (the tension arc to release) stay.
    """
    z = np.asarray(z, dtype=float)
    while z.size > 2:
        inner = arc_fractions(z)[1:-1]
        i = int(np.argmin(inner)) + 1
        if inner[i - 1] > 1.5 * MIN_ARC_FRACTION:
            break
        z = np.delete(z, [i, i + 1])  # z[1 + j] is switching time j: arc i spans times i - 1 and i
    return z


def warm_start(z, t_old: float, t_new: float) -> np.ndarray:
    """Move a plan from T_f = t_old to t_new (s) keeping the time from each switch to release."""
    z = np.asarray(z, dtype=float).copy()
    z[1:] = 1.0 - (1.0 - z[1:]) * t_old / t_new
    return project_order(z)


def insert_arc_pair(z, at: float, width: float) -> np.ndarray:
    """Open an arc [at, at + width] (fractions of T_f) of the other kind inside plan z.

    Inside a free arc the new arc is a tension arc, inside a tension arc a coast: either
    way the plan gains one tension arc (two switching times).
    """
    z = np.asarray(z, dtype=float)
    u = np.sort(np.r_[z[1:], at, at + width])
    return project_order(np.r_[z[0], u])


_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31)


def _halton(samples: int, dim: int, seed: int) -> np.ndarray:
    """Points of a Halton sequence in the unit cube, shape (samples, dim).

    With a fixed random shift per dimension (seeded by ``seed``), so every sample and every plan
    found from it are reproducible. Written here rather than taken from scipy.stats.qmc because
    importing scipy.stats costs more than half a second.
    """
    index = np.arange(1, samples + 1)
    shift = np.random.default_rng(seed).random(dim)
    x = np.empty((samples, dim))
    for j, base in enumerate(_PRIMES[:dim]):
        digits = int(math.ceil(math.log(samples + 1) / math.log(base))) + 1
        value, i, scale = np.zeros(samples), index.copy(), 1.0
        for _ in range(digits):
            scale /= base
            value += (i % base) * scale
            i //= base
        x[:, j] = (value + shift[j]) % 1.0
    return x


@functools.lru_cache(maxsize=None)
def sample_plans(n_arcs: int, samples: int) -> np.ndarray:
    """Quasi-random N-arc plans z, shape (samples, 2N).

    theta0 uniform, arc durations uniform on the simplex: a Halton sequence (seeded by N) in
    the 2N dimensions, whose last 2N - 1 coordinates sorted are the ordered switching fractions.
    Cached: the sample depends on nothing else.
    """
    x = _halton(samples, 2 * n_arcs, n_arcs)
    z = np.column_stack([-math.pi + 2.0 * math.pi * x[:, 0], np.sort(x[:, 1:], axis=1)])
    out = project_rows(z)
    out.flags.writeable = False
    return out


SHORT_ARC_RANGE = (2.0 * MIN_ARC_FRACTION, 0.03)
"""Durations (fractions of T_f) of the tension arcs of :func:`short_arc_plans`, log-uniform."""


@functools.lru_cache(maxsize=None)
def short_arc_plans(n_arcs: int, samples: int) -> np.ndarray:
    """Quasi-random N-arc plans z whose tension arcs are all short, shape (samples, 2N).

    theta0 uniform; the first N - 1 tension arcs start anywhere (sorted uniform starts), the
    last one ends at T_f; every tension arc lasts SHORT_ARC_RANGE (log-uniform). Coasts, which
    the paper model and Eq. 3 fly alike (Clohessy-Wiltshire), then fill almost the whole plan.
    Such plans are a thin corner of :func:`sample_plans`' simplex, where a uniform sample of
    N >= 2 arcs almost never lands, and they hold the best Hill plans under a tether limit: the
    paper model drops the gravity gradient only on tension arcs, so a plan of short ones flies in
    Eq. 3 as planned. Tau 10 / 90 min / 20 km, Hill model: a 1.4-s pulse at 12 min, a 77-min
    coast and a 63-s tension arc to release, 5.04e6 J/kg (two-body flight 5.05e6; the constrained
    collocation peer's 5.09e6 has the same shape), where the search without these starts returned
    3.46e6: its paper-model plans all had tension arcs of 10 min and more, and flew through the
    orbiter in Eq. 3.
    """
    x = _halton(samples, 2 * n_arcs, 100 + n_arcs)
    low, high = np.log(SHORT_ARC_RANGE[0]), np.log(SHORT_ARC_RANGE[1])
    durations = np.exp(low + (high - low) * x[:, n_arcs:])
    starts = np.sort(x[:, 1:n_arcs], axis=1)
    ends = np.minimum(starts + durations[:, :-1], 1.0)
    last = 1.0 - durations[:, -1:]
    switches = np.sort(np.column_stack([starts, ends, last]), axis=1)
    z = np.column_stack([-math.pi + 2.0 * math.pi * x[:, 0], switches])
    out = project_rows(z)
    out.flags.writeable = False
    return out
