"""Smoke test of the end-to-end demo (``tether-demo``): a short plan at a high time scale."""

import json
import os
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest
from ros_helpers import console_command, ros_environment

from tether_planner.evaluation import evaluate
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem
from tether_planner.schema import json_key

pytestmark = pytest.mark.ros

T_FINAL = 900.0


def _processes_in_domain(domain: str, names=("planner_node", "winch_sim_node")):
    """Pids of our node processes still running in ROS domain ``domain``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().decode(errors="replace")
            environ = (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if any(n in cmdline for n in names) and f"ROS_DOMAIN_ID={domain}".encode() in environ:
            found.append(int(entry.name))
    return found


def test_demo_plans_flies_reports_and_cleans_up(tmp_path):
    env = ros_environment()
    domain = env["ROS_DOMAIN_ID"]
    out = tmp_path / "demo"
    cmd = console_command("tether-demo", "tether_planner.nodes.demo") + [
        "--t-final",
        str(T_FINAL),
        "--time-scale",
        "300",
        "--output",
        str(out),
        "--no-progress",
        "--domain-id",
        domain,
        "--timeout",
        "90",
    ]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    text = proc.stdout
    for row in (
        "Delta E, Eq. 25",
        "Delta E, exact",
        "release speed",
        "peak reel-in speed",
        "tension error",
        "reel-speed error",
        "time at a motor limit",
        "release executed: True",
    ):
        assert row in text, text
    for name in ("winch_profile.png", "payload_path.png"):
        png = out / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert (out / "summary.txt").read_text().strip() in text
    assert _processes_in_domain(domain) == [], "the demo left node processes running"
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_demo_reads_the_plan_json_through_the_schema():
    """The demo's report reads the plan JSON by the schema's keys (tether_planner.schema)."""
    from tether_planner.nodes import demo

    problem = LoftingProblem(v0=10.0, tau_max=2.0, t_final=T_FINAL)
    solution = plan(problem)
    body = json.loads(json.dumps(solution.to_json_dict()))
    flown, flown_problem = demo.plan_and_problem(body)
    assert flown == solution.evaluation.plan
    assert flown_problem == replace(problem, orbit_period=solution.evaluation.orbit_period)
    [(_, hill)] = demo.comparison_columns(body)
    assert hill == evaluate(flown, replace(flown_problem, model="hill"))
    for _, attribute, _ in demo.SUMMARY_ROWS:
        assert json_key(attribute) in body
