"""README.md's benchmark numbers are the committed BENCHMARKS.md's.

bench/readme_numbers.py copies them.
"""

import sys

from ros_helpers import REPO_ROOT

sys.path.insert(0, str(REPO_ROOT / "bench"))

from readme_numbers import README_SECTIONS, benchmark_sections, readme_block, readme_parts


def test_readme_numbers_are_the_committed_benchmarks():
    benchmarks = (REPO_ROOT / "BENCHMARKS.md").read_text(encoding="utf-8")
    _, block, _ = readme_parts((REPO_ROOT / "README.md").read_text(encoding="utf-8"))
    assert block == readme_block(benchmarks), (
        "README.md's numbers differ: run .venv/bin/python bench/readme_numbers.py"
    )
    assert README_SECTIONS[0] in benchmark_sections(benchmarks)
