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
MARKER = "# ---- Baseline"
# The policy is everything in ruff.toml above the baseline (edit it there), plus the baseline's
# comment block; the baseline lines below it are rewritten.
config = open(root + "ruff.toml").read().splitlines()
start = next(i for i, line in enumerate(config) if line.startswith(MARKER))
end = next((i for i in range(start, len(config)) if not config[i].startswith("#")), len(config))
HEAD = "\n".join(config[:end]) + "\n"
open(root + "ruff.toml", "w").write(HEAD)
out = subprocess.run(
    [root + ".venv/bin/ruff", "check", "--output-format", "json", "."],
    cwd=root,
    capture_output=True,
    text=True,
).stdout
per = collections.defaultdict(collections.Counter)
for e in json.loads(out):
    per[e["filename"].replace(root, "")][e["code"]] += 1
lines = []
for f in sorted(per):
    c = per[f]
    rules = ", ".join(f'"{k}"' for k in sorted(c))
    counts = ", ".join(f"{k} {n}" for k, n in sorted(c.items()))
    lines.append(f'"{f}" = [{rules}]  # {counts}')
open(root + "ruff.toml", "a").write("\n".join(lines) + "\n")
tot = collections.Counter()
for c in per.values():
    tot.update(c)
print(len(per), "files", sum(tot.values()), "findings", tot.most_common())
