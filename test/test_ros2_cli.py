"""The README's ``ros2`` commands, as written, with the real ros2 command line and a planner.

The official ros2cli (jazzy) is not on PyPI; ``make`` installs its wheels from
../shared/tools/ros2cli when they are there, and this module skips (saying why) when the venv has
no ``ros2``.

The commands are read from the README's "Commands" block, so the README cannot drift from what is
tested. Only two things differ from a user's session: ``ros2 run`` (it needs an ament index) is
replaced by the same console script with the same arguments, and ``topic echo`` gets ``--once``.
The commands use a ros2 daemon, as a user's would; the test starts it, waits until its graph shows
the node and topics (a fresh daemon lags: "Node not found"), and stops it at the end, by its PID if
``daemon stop`` leaves it running.
"""

import ast
import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from ros_helpers import REPO_ROOT, console_process, ros_environment
from std_srvs.srv import Trigger

from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem

ROS2 = Path(sys.executable).parent / "ros2"
pytestmark = [
    pytest.mark.ros,
    pytest.mark.skipif(
        not ROS2.exists(),
        reason=f"the ros2 command line is not installed ({ROS2} is missing; "
        "make installs it from ../shared/tools/ros2cli when present)",
    ),
]
COMMAND_TIMEOUT = 60.0
"""Seconds one ros2 command may take (they take about 1.5 s)."""
GRAPH_TIMEOUT = 30.0
"""Seconds the daemon's graph may take to show the node and its topics."""
LATCHED = ("winch_profile", "payload_path", "plan_report")


def readme_commands() -> list:
    """The ``ros2`` lines of the README's "### Commands" block, uncommented, as argument lists."""
    text = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("### Commands", 1)[1]
    block = section.split("```", 2)[1]
    lines = [line.split(" #", 1)[0].strip() for line in block.splitlines()]
    return [shlex.split(line) for line in lines if line.startswith("ros2 ")]


def ros2(args, env, check=True) -> str:
    """Run ``ros2 args`` in the repository root (the README's paths are relative to it).

    Stdout + stderr.
    """
    done = subprocess.run(
        [str(ROS2), *args],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=COMMAND_TIMEOUT,
        check=False,
    )
    out = done.stdout + done.stderr
    if check:
        assert done.returncode == 0, (
            f"ros2 {shlex.join(args)} exited with {done.returncode}:\n{out[-3000:]}"
        )
    return out


def daemon_pids(domain: int) -> set:
    """PIDs of ros2 daemons of ``domain`` (their command line names it)."""
    pids = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"ros2cli.daemon.daemonize" in b" ".join(argv) and b"--ros-domain-id" in argv:
            i = argv.index(b"--ros-domain-id")
            if i + 1 < len(argv) and argv[i + 1] == str(domain).encode():
                pids.add(int(entry.name))
    return pids


def wait_for_graph(env, check, what: str):
    """Poll ``ros2 <check>`` until ``what`` is in its output (the daemon's view of a node lags)."""
    deadline = time.monotonic() + GRAPH_TIMEOUT
    while what not in (out := ros2(check, env, check=False)):
        if time.monotonic() > deadline:
            raise TimeoutError(
                f"ros2 {' '.join(check)} did not show {what} within {GRAPH_TIMEOUT} s:\n{out}"
            )
        time.sleep(0.2)


def response(out: str):
    """(success, message) of a printed std_srvs/Trigger response."""
    match = re.search(
        r"Trigger_Response\(success=(True|False), message=(.*)\)\s*$", out, re.DOTALL
    )
    assert match, out
    return match.group(1) == "True", ast.literal_eval(match.group(2))


@pytest.fixture(scope="module")
def session():
    """The planner started with the README's ``ros2 run`` arguments, a daemon seeing it, env."""
    commands = readme_commands()
    (run,) = [c for c in commands if c[1] == "run"]
    assert run[:4] == ["ros2", "run", "tether_planner", "planner_node"], run
    env = ros_environment()
    domain = int(env["ROS_DOMAIN_ID"])
    before = daemon_pids(domain)
    with console_process(
        "planner_node",
        "tether_planner.nodes.planner_node",
        "/tether_planner/plan",
        Trigger,
        args=run[4:],
    ):
        try:
            ros2(["daemon", "start"], env)
            wait_for_graph(env, ["node", "list"], "/tether_planner")
            for name in LATCHED:
                wait_for_graph(env, ["topic", "list"], f"/tether_planner/{name}")
            yield env, [c for c in commands if c[1] != "run"]
        finally:
            ros2(["daemon", "stop"], env, check=False)
            for pid in (
                daemon_pids(domain) - before
            ):  # one `daemon stop` did not end: ours, by its PID
                os.kill(pid, 15)


def test_readme_commands(session):
    env, commands = session
    runtime_file = REPO_ROOT / "config" / "planner_runtime.yaml"
    runtime = yaml.safe_load(runtime_file.read_text())["tether_planner"]["ros__parameters"]
    plans, echoed = [], {}
    for cmd in commands:
        verb = cmd[1:3]
        if verb == ["service", "call"]:
            ok, message = response(ros2(cmd[1:], env))
            assert ok, message
            plans.append(json.loads(message))
        elif verb == ["topic", "echo"]:
            topic = cmd[3].rsplit("/", 1)[1]
            echoed[topic] = ros2([*cmd[1:3], "--once", *cmd[3:]], env)
        elif verb == ["param", "set"] and cmd[4:] == ["v0", "5000.0"]:
            out = ros2(cmd[1:], env)
            assert (
                "Setting parameter failed: Parameter v0 out of range Min: 0.01, Max: 1000.0, "
                "value: 5000.0" in out
            )
        elif verb == ["param", "set"]:
            assert "Set parameter successful" in ros2(cmd[1:], env)
        elif verb == ["param", "describe"]:
            out = ros2(cmd[1:], env)
            assert "Parameter name: t_final" in out and "[s]" in out, out
            assert "Min value: 1.0" in out and "Max value: 86400.0" in out, out
        elif verb == ["param", "load"]:
            assert cmd[4] == "config/planner_runtime.yaml", cmd
            lines = ros2(cmd[1:], env).strip().splitlines()
            assert sorted(lines) == sorted(
                f"Set parameter {name} successful" for name in runtime
            ), lines
        else:
            pytest.fail(f"README command not covered by this test: {shlex.join(cmd)}")

    # The latched topics, echoed after the first plan, carry it; the
    # setpoint stream is the same joint.
    first, last = plans[0], plans[-1]
    assert set(echoed) == {*LATCHED, "setpoint"}
    assert "- tether_winch" in echoed["winch_profile"]
    assert "frame_id: orbiter_lvlh" in echoed["payload_path"]
    assert first["plan_id"] in echoed["plan_report"]
    assert "- tether_winch" in echoed["setpoint"]
    # The last plan, after `param load` of the runtime file, is the paper's case again, planned in
    # the runtime file's model (the node's default, the Hill model the winch flies).
    paper = plan(
        LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0, model=runtime["model"])
    ).to_json_dict()
    for got in (first, last):
        assert got["status"] == "OK"
        assert got["delta_e_j_kg"] == pytest.approx(paper["delta_e_j_kg"], rel=1e-9)
        assert got["switch_times_s"] == pytest.approx(paper["switch_times_s"], rel=1e-9)


def test_startup_file_is_refused_at_runtime(session):
    # Why there are two files: loading the start-up one into a running node fails for each
    # read-only parameter.
    env, _ = session
    startup = yaml.safe_load((REPO_ROOT / "config" / "planner.yaml").read_text())[
        "tether_planner"
    ]["ros__parameters"]
    out = ros2(["param", "load", "/tether_planner", "config/planner.yaml"], env)
    for name in startup:
        assert (
            f"Set parameter {name} failed: Trying to set a read-only parameter: {name}." in out
        ), out
