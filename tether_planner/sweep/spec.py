"""A sweep specification: fixed values and swept axes over the fields of a planning request.

A SPEC file (YAML, or TOML by its ``.toml`` suffix) has up to three sections::

    fixed:                        # any field below, one value each (default: LoftingProblem's)
      v0: 10.0                    #   ejection speed (m/s)
      t_final: 1800.0             #   release time T_f (s)
    sweep:                        # swept axes: a list, or a range
      tau_max: [2.0, 5.0, 10.0]                                   # (m/s^2)
      max_tether_length: {start: 2000.0, stop: 20000.0, num: 10}  # (m), inclusive linspace
      v0: {start: 1.0, stop: 100.0, num: 5, scale: log}           # (m/s), geomspace
      t_final: {start: 900.0, stop: 2700.0, step: 900.0}          # (s), inclusive, by step
    plots:                        # optional: the plots' axes (default: chosen from the sweep)
      line: {x: max_tether_length, series: tau_max}
      heatmap: {x: max_tether_length, y: tau_max}

Fields are the names of :class:`~tether_planner.problem.LoftingProblem` (v0, tau_max, t_final,
orbit_period, objective, tension_arcs, model, max_solve_time) and of
:class:`~tether_planner.problem.SideConditions` (zero_release_cable_rate, release_tangent,
min_release_separation, max_tether_length, max_reel_speed, min_tension_separation,
keep_out_radius), in SI units. The cases are the Cartesian product of the axes, the first axis
varying slowest. Every value is validated by building the LoftingProblem, so a bad one is reported
with problem.py's own message (parameter, value and valid range); any error raises
:class:`SpecError`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..problem import LoftingProblem, SideConditions

PROBLEM_FIELDS = tuple(f.name for f in dataclasses.fields(LoftingProblem) if f.name != "side")
SIDE_FIELDS = tuple(f.name for f in dataclasses.fields(SideConditions))
FIELDS = PROBLEM_FIELDS + SIDE_FIELDS
"""Every field a spec may fix or sweep."""

UNITS = {
    "v0": "m_s",
    "tau_max": "m_s2",
    "t_final": "s",
    "orbit_period": "s",
    "max_solve_time": "s",
    "min_release_separation": "m",
    "max_tether_length": "m",
    "max_reel_speed": "m_s",
    "min_tension_separation": "m",
    "keep_out_radius": "m",
}
"""SI unit suffix of each numeric field, as in the ``optimize --json`` keys."""

UNLIMITED_WHEN_ZERO = ("max_tether_length", "max_reel_speed")
"""Limits for which 0 means 'not imposed' (the plots draw that value as a reference line.

Not at x = 0).
"""

SECTIONS = ("fixed", "sweep", "plots")
MAX_CASES = 10_000_000
"""Largest sweep accepted (cases): beyond it a typo (num: 1e9) is more likely than a real study."""


class SpecError(ValueError):
    """A sweep specification that cannot run; the message names the section and field."""


def input_column(name: str) -> str:
    """Column of a row holding input field ``name``.

    ``in_`` + name + its unit suffix (``in_tau_max_m_s2``).
    """
    return f"in_{name}_{UNITS[name]}" if name in UNITS else f"in_{name}"


def problem_of(inputs: dict) -> LoftingProblem:
    """The LoftingProblem of a full or partial inputs mapping (field name -> value; SI units)."""
    side = SideConditions(**{k: v for k, v in inputs.items() if k in SIDE_FIELDS})
    return LoftingProblem(side=side, **{k: v for k, v in inputs.items() if k in PROBLEM_FIELDS})


def inputs_of(problem: LoftingProblem) -> dict:
    """Every field of ``problem`` (side conditions flattened).

    Normalized as the dataclasses store them.
    """
    return {
        name: getattr(problem.side if name in SIDE_FIELDS else problem, name) for name in FIELDS
    }


def case_id(inputs: dict) -> str:
    """Stable identity of a case (hex): rows are matched to cases by it when a sweep resumes."""
    text = json.dumps({k: inputs[k] for k in FIELDS}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep.

    Attributes
    ----------
    fixed : tuple of (str, object)
        Fields held at one value (SI units), in the order given.
    axes : tuple of (str, tuple)
        Swept fields and their values (SI units), in the order given; the first varies slowest.
    line : tuple of (str, str or None)
        ('x', field) and ('series', field or None) of the Delta E line plot, or () when no axis is
        numeric.
    heatmap : tuple of (str, str)
        ('x', field) and ('y', field) of the Delta E heatmap, or () when fewer than two axes.
    """

    fixed: tuple
    axes: tuple
    line: tuple
    heatmap: tuple

    @property
    def size(self) -> int:
        """Number of cases (plans)."""
        return math.prod(len(values) for _, values in self.axes)

    def cases(self):
        """Yield every case as a full inputs dict (all FIELDS, SI units), first axis slowest."""
        base = inputs_of(problem_of(dict(self.fixed)))
        names = [name for name, _ in self.axes]
        for values in itertools.product(*(values for _, values in self.axes)):
            yield dict(base, **dict(zip(names, values, strict=True)))

    def to_json_dict(self) -> dict:
        """The spec as plain JSON (written next to the rows so the output says what it holds)."""
        return {
            "fixed": dict(self.fixed),
            "sweep": {k: list(v) for k, v in self.axes},
            "plots": {"line": dict(self.line), "heatmap": dict(self.heatmap)},
        }


def _axis_values(name: str, raw) -> list:
    where = f"sweep.{name}"
    if isinstance(raw, (list, tuple)):
        values = list(raw)
    elif isinstance(raw, dict):
        values = _range_values(where, raw)
    else:
        raise SpecError(
            f"{where} must be a list of values or a range {{start, stop, num | step}}, got {raw!r}"
        )
    if not values:
        raise SpecError(f"{where} is empty: an axis needs at least one value")
    return values


def _range_values(where: str, raw: dict) -> list:
    unknown = sorted(set(raw) - {"start", "stop", "num", "step", "scale"})
    if unknown:
        raise SpecError(
            f"{where}: unknown range key {unknown[0]!r}; a range has start, stop and num or step "
            "(and scale: linear | log)"
        )
    if "start" not in raw or "stop" not in raw or ("num" in raw) == ("step" in raw):
        raise SpecError(
            f"{where}: a range needs start, stop and exactly one of num and step, got {raw!r}"
        )
    start, stop = (_range_number(where, key, raw[key]) for key in ("start", "stop"))
    scale = raw.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise SpecError(f"{where}.scale must be linear or log, got {scale!r}")
    if "num" in raw:
        num = raw["num"]
        if isinstance(num, bool) or not isinstance(num, int) or not 0 <= num <= MAX_CASES:
            raise SpecError(f"{where}.num must be an integer in [0, {MAX_CASES}], got {num!r}")
        if scale == "log":
            if start <= 0 or stop <= 0:
                raise SpecError(
                    f"{where}: a log range needs start > 0 and stop > 0, got {start!r}, {stop!r}"
                )
            return np.geomspace(start, stop, num).tolist()
        return np.linspace(start, stop, num).tolist()
    if scale == "log":
        raise SpecError(f"{where}: scale: log needs num, not step")
    step = _range_number(where, "step", raw["step"])
    if step <= 0 or (stop - start) / step > MAX_CASES:
        raise SpecError(
            f"{where}.step must be > 0 with at most {MAX_CASES} steps from start to stop, "
            f"got {step!r}"
        )
    # Inclusive of stop up to rounding: 0.1-steps must not lose the end point to
    # 0.30000000000000004.
    count = math.floor((stop - start) / step * (1.0 + 1e-12) + 1e-9) + 1 if stop >= start else 0
    return [start + i * step for i in range(count)]


def _range_number(where: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SpecError(f"{where}.{key} must be a finite number, got {value!r}")
    return float(value)


def _check_field(section: str, name) -> None:
    if name not in FIELDS:
        raise SpecError(f"{section}: unknown field {name!r}; valid fields: {', '.join(FIELDS)}")


def _normalized(section: str, name: str, value, fixed: dict):
    """``value`` as LoftingProblem stores it, or SpecError with problem.py's message."""
    try:
        return inputs_of(problem_of(dict(fixed, **{name: value})))[name]
    except ValueError as exc:
        raise SpecError(f"{section}.{name}: {exc}") from None


def parse_spec(data) -> SweepSpec:
    """Validate a spec mapping (a parsed YAML/TOML document) into a SweepSpec.

    SpecError when invalid.
    """
    if not isinstance(data, dict):
        raise SpecError(
            f"a spec is a mapping with sections {', '.join(SECTIONS)}, got {type(data).__name__}"
        )
    for section in data:
        if section not in SECTIONS:
            raise SpecError(f"unknown section {section!r}; valid sections: {', '.join(SECTIONS)}")
    fixed_raw, sweep_raw = data.get("fixed") or {}, data.get("sweep") or {}
    for section, raw in (("fixed", fixed_raw), ("sweep", sweep_raw)):
        if not isinstance(raw, dict):
            raise SpecError(f"{section} must be a mapping of field: value, got {raw!r}")
        for name in raw:
            _check_field(section, name)
    both = sorted(set(fixed_raw) & set(sweep_raw))
    if both:
        raise SpecError(f"sweep.{both[0]}: field is both fixed and swept")
    if not sweep_raw:
        raise SpecError("sweep: no axis; name at least one field to sweep")
    fixed = {}
    for name, value in fixed_raw.items():
        fixed[name] = _normalized("fixed", name, value, fixed)
    axes = []
    for name, raw in sweep_raw.items():
        values = [_normalized("sweep", name, v, fixed) for v in _axis_values(name, raw)]
        if len(set(map(repr, values))) != len(values):
            raise SpecError(f"sweep.{name}: repeated value in {values!r}")
        axes.append((name, tuple(values)))
    size = math.prod(len(v) for _, v in axes)
    if size > MAX_CASES:
        raise SpecError(f"sweep: {size} cases is more than {MAX_CASES}")
    line, heatmap = _plots(data.get("plots") or {}, [name for name, _ in axes])
    return SweepSpec(fixed=tuple(fixed.items()), axes=tuple(axes), line=line, heatmap=heatmap)


def _plots(raw, axis_names: list) -> tuple:
    """The line and heatmap axes.

    The spec's, else max_tether_length/tau_max when swept, else the first axes.
    """
    if not isinstance(raw, dict) or set(raw) - {"line", "heatmap"}:
        raise SpecError(f"plots must be a mapping with line and/or heatmap, got {raw!r}")
    preferred = [n for n in ("max_tether_length", "tau_max") if n in axis_names]
    # Numeric axes first: the line plot's x needs one.
    order = preferred + sorted(
        (n for n in axis_names if n not in preferred), key=lambda n: n not in UNITS
    )
    default_line = (
        {"x": order[0], "series": order[1] if len(order) > 1 else None}
        if order[0] in UNITS
        else {}
    )
    default_heat = {"x": order[0], "y": order[1]} if len(order) > 1 else {}
    chosen = []
    for kind, default, keys in (
        ("line", default_line, ("x", "series")),
        ("heatmap", default_heat, ("x", "y")),
    ):
        given = raw.get(kind) or {}
        if not isinstance(given, dict) or set(given) - set(keys):
            raise SpecError(
                f"plots.{kind} must be a mapping with keys {', '.join(keys)}, got {given!r}"
            )
        merged = dict(default, **given)
        for key in keys:
            if merged.get(key) is not None and merged[key] not in axis_names:
                raise SpecError(
                    f"plots.{kind}.{key}: {merged[key]!r} is not a swept axis; axes: "
                    f"{', '.join(axis_names)}"
                )
        if kind == "line" and merged and merged.get("x") not in UNITS:
            raise SpecError(
                f"plots.line.x: {merged['x']!r} is not a numeric axis; give it as series, or use "
                "the heatmap"
            )
        if kind == "heatmap" and merged and (len(merged) < 2 or merged["x"] == merged["y"]):
            raise SpecError(
                f"plots.heatmap needs two different swept axes x and y, got {merged!r}"
            )
        chosen.append(tuple((key, merged[key]) for key in keys if key in merged))
    return tuple(chosen)


def load_spec(path) -> SweepSpec:
    """Read and validate a SPEC file: TOML when its name ends in .toml, YAML otherwise."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(f"cannot read spec {str(path)!r}: {exc.strerror}") from None
    try:
        if path.suffix == ".toml":
            import tomllib  # Python >= 3.11

            data = tomllib.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except Exception as exc:  # noqa: BLE001 - any parser's error is a bad spec, reported in one line
        raise SpecError(f"cannot parse spec {str(path)!r}: {' '.join(str(exc).split())}") from None
    return parse_spec(data)
