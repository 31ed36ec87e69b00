"""The shipped parameter files.

config/planner.yaml holds exactly the read-only (start-up-only) parameters,
config/planner_runtime.yaml exactly the others, each at its declared default, so ``ros2 param
load`` of the runtime file sets every line and the start-up pair reproduces the node's defaults.
"""

import pytest
import yaml
from ros_helpers import REPO_ROOT

from tether_planner.nodes.planner_node import PARAMETERS


def load(name: str) -> dict:
    data = yaml.safe_load((REPO_ROOT / "config" / name).read_text(encoding="utf-8"))
    assert list(data) == ["tether_planner"], name
    return data["tether_planner"]["ros__parameters"]


@pytest.mark.parametrize(
    "name, read_only", [("planner.yaml", True), ("planner_runtime.yaml", False)]
)
def test_files_split_read_only_from_runtime_parameters(name, read_only):
    expected = {p.name: p.default for p in PARAMETERS if p.read_only == read_only}
    got = load(name)
    assert got == expected
    assert {k: type(v) for k, v in got.items()} == {
        k: type(v) for k, v in expected.items()
    }  # 10.0, not 10
