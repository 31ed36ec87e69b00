"""Rewrite ruff.toml: the lint policy, then a per-file baseline of the findings ruff reports now.

For merging branches written before lint existed (issue 15): after a merge, run
``python scripts/lint_baseline.py`` so ``make lint`` passes, then fix files and rerun it until
the baseline is empty. Never a way to accept a new finding in a clean file.
"""
import collections
import json
import os
import subprocess

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep
HEAD = '''# ruff configuration (`make lint`, run first by CI). Line length 99 as ament_flake8.
# ruff.toml rather than a [tool.ruff] table: a pyproject.toml would switch `pip install -e .`
# to a PEP 517 isolated build and is read by colcon's package identification; this file is
# read by ruff alone.
line-length = 99
target-version = "py310"   # setup.py python_requires

[lint]
# pycodestyle (E, W), pyflakes (F), isort (I), bugbear (B), pydocstyle (D, numpy convention).
select = ["E", "F", "W", "I", "B", "D"]
# Policy, not findings:
# D105  magic methods (__post_init__, __str__) are documented by their class.
# D401  summaries are descriptive noun phrases ("Reduced mass M = ..."), as numpydoc allows;
#       the imperative mood is not this code base's convention.
ignore = ["D105", "D401"]

[lint.pydocstyle]
convention = "numpy"

[lint.isort]
known-first-party = ["tether_planner", "msg_adapters"]

[lint.per-file-ignores]
# Policy: test and benchmark functions are named for what they check; no docstring required.
"test/**" = ["D100", "D101", "D102", "D103"]
"bench/**" = ["D100", "D101", "D102", "D103"]

# ---- Baseline: the findings in files others were editing in parallel when lint was added
# (issue 15). Each line lists a file's rules with today's counts; the tree-wide fix pass
# removes the lines (scripts/lint_baseline.py rewrites them). Do not add lines by hand.
'''
open(root + 'ruff.toml', 'w').write(HEAD)
out = subprocess.run([root + '.venv/bin/ruff', 'check', '--output-format', 'json', '.'],
                     cwd=root, capture_output=True, text=True).stdout
per = collections.defaultdict(collections.Counter)
for e in json.loads(out):
    per[e['filename'].replace(root, '')][e['code']] += 1
lines = []
for f in sorted(per):
    c = per[f]
    rules = ", ".join(f'"{k}"' for k in sorted(c))
    counts = ", ".join(f"{k} {n}" for k, n in sorted(c.items()))
    lines.append(f'"{f}" = [{rules}]  # {counts}')
open(root + 'ruff.toml', 'a').write("\n".join(lines) + "\n")
tot = collections.Counter()
for c in per.values():
    tot.update(c)
print(len(per), "files", sum(tot.values()), "findings", tot.most_common())
