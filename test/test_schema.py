"""One schema of the JSON and report keys (tether_planner.schema), used by every writer and reader.

docs/interfaces.md's key table is checked against it row by row; the writers (PlanEvaluation,
PlanSolution, msg_adapters' report) and the reader (PlannedValues) are checked to use exactly
its names.
"""

import dataclasses
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from msg_adapters.plan_report import report_values
from tether_planner import schema
from tether_planner.problem import LoftingProblem
from tether_planner.solution import PlanEvaluation, PlanSolution
from tether_planner.trajectory_follower import PlannedValues

DOC = Path(__file__).resolve().parent.parent / "docs" / "interfaces.md"
UNIT_SUFFIXES = {
    "s": "_s",
    "m": "_m",
    "m/s": "_m_s",
    "m/s^2": "_m_s2",
    "rad": "_rad",
    "J/kg": "_j_kg",
    "kg": "_kg",
    "Hz": "_hz",
    "ns": "_ns",
}


def doc_rows():
    """(key, unit, meaning) of every row of docs/interfaces.md's "JSON and report keys" tables."""
    text = DOC.read_text()
    section = text[text.index("### JSON and report keys") :]
    section = section[: section.index("\nLatched topics")]
    return [
        tuple(cell.strip() for cell in m.groups())
        for m in re.finditer(r"^\| `([^`]+)` \|([^|]*)\|([^|]*)\|$", section, re.M)
    ]


def test_docs_table_is_the_schema():
    assert doc_rows() == [(k.name, k.unit, k.description) for k in schema.KEYS]


def test_keys_are_unique_and_carry_their_unit():
    names = [k.name for k in schema.KEYS]
    assert len(names) == len(set(names))
    for key in schema.KEYS:
        if key.unit:
            assert key.name.endswith(UNIT_SUFFIXES[key.unit]), key


def _evaluation():
    values = {f.name: 1.0 for f in dataclasses.fields(PlanEvaluation)}
    values.update(switch_times=(1.0,), model="paper", release_state=(0.0, 0.0, 0.0, 0.0))
    return PlanEvaluation(**values)


def test_plan_json_writes_exactly_the_schema_keys_in_order():
    evaluation = _evaluation()
    assert list(evaluation.to_json_dict()) == [k.name for k in schema.EVALUATION_KEYS]
    solution = PlanSolution(
        evaluation=evaluation,
        objective="loft",
        success=True,
        feasible=True,
        status="OK",
        message="ok",
    )
    expected = schema.EVALUATION_KEYS + schema.EVALUATION_EXTRA_KEYS + schema.SOLUTION_KEYS
    assert list(solution.to_json_dict()) == [k.name for k in expected]
    for key in schema.EVALUATION_KEYS + schema.EVALUATION_EXTRA_KEYS:
        assert key.attr in {f.name for f in dataclasses.fields(PlanEvaluation)}, key
    for key in schema.SOLUTION_KEYS:
        assert hasattr(solution, key.attr), key


def test_report_adds_exactly_the_report_keys():
    profile = SimpleNamespace(rate_hz=1.0, decimated=False, times=np.zeros(3))
    values = report_values({"status": "OK"}, "id", LoftingProblem(), profile, 5)
    assert list(values) == ["status"] + [k.name for k in schema.REPORT_KEYS]
    assert math.isclose(values["reduced_mass_kg"], LoftingProblem().reduced_mass)


def test_follower_reads_schema_keys():
    names = {k.name for k in schema.KEYS}
    assert set(PlannedValues._KEYS.values()) <= names
    assert PlannedValues._KEYS["reduced_mass"] == "reduced_mass_kg"
