"""The test tiers of conftest.py name tests that exist (a renamed test would leave its tier)."""

import importlib.util
from pathlib import Path

import conftest

TEST_DIR = Path(__file__).resolve().parent


def test_every_tier_entry_names_an_existing_test():
    for module in conftest.RELIABILITY_MODULES:
        assert (TEST_DIR / f"{module}.py").is_file(), module
    for entry in conftest.SLOW_TESTS:
        module, _, function = entry.partition("::")
        path = TEST_DIR / f"{module}.py"
        assert path.is_file(), entry
        # Read, not imported: a module of another tier may need ROS.
        assert f"def {function}(" in path.read_text(), entry


def test_conftest_is_importable_as_a_module():
    assert importlib.util.find_spec("conftest") is not None


def test_slow_fixtures_exist():
    sources = "".join(p.read_text() for p in TEST_DIR.glob("test_*.py"))
    for fixture in conftest.SLOW_FIXTURES:
        assert f"def {fixture}(" in sources, fixture
