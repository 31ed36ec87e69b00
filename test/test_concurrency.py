"""Concurrent load on the planner node.

8 client processes x 25 ``~/plan`` calls, parameters flipping.

The planner runs as a separate process. Eight client processes (each its own
rclpy context and DDS participant) call ``/tether_planner/plan`` 25 times each
while a ninth process flips (tau_max, t_final) atomically between two sets
through ``/tether_planner/set_parameters_atomically``. Checks:

* every call is answered, successfully (both parameter sets have feasible plans);
* every answer's (tau_max_m_s2, t_final_s) is one of the two sets, never a mix
  (the service reads one snapshot of the parameters);
* both sets were seen (the flips really interleaved with the calls);
* the planner's resident memory (VmRSS, /proc/PID/status) grows by less than
  :data:`RSS_GROWTH_BOUND_KB` from after a warm-up to the end.

Everything stays on localhost (conftest's ROS_AUTOMATIC_DISCOVERY_RANGE) and is
bounded: each process has a deadline and is killed in ``finally``.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from ros_helpers import REPO_ROOT, RosSession, call_service, console_process
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

CLIENTS = 8
CALLS = 25
WARMUP_CALLS = 20
PAIRS = ((2.0, 1800.0), (5.0, 2700.0))  # (tau_max m/s^2, t_final s), always set together
#: Allowed VmRSS growth (kB) over the 200 calls after warm-up. A leak of one plan's messages and
#: solution per call (a few hundred kB at this profile rate) would exceed it.
RSS_GROWTH_BOUND_KB = 16 * 1024
PROCESS_TIMEOUT = 90.0  # s, per client process

CLIENT = textwrap.dedent("""
    import json, sys
    import rclpy
    from std_srvs.srv import Trigger
    index, calls = int(sys.argv[1]), int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node(f"load_client_{index}")
    client = node.create_client(Trigger, "/tether_planner/plan")
    if not client.wait_for_service(timeout_sec=30.0):
        sys.exit(3)
    for i in range(calls):
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=60.0)
        if not future.done():
            print(json.dumps({"call": i, "answered": False}), flush=True)
            continue
        response = future.result()
        body = json.loads(response.message)
        print(json.dumps({"call": i, "answered": True, "success": response.success,
                          "tau_max": body.get("tau_max_m_s2"), "t_final": body.get("t_final_s"),
                          "error": body.get("error"), "message": body.get("message")}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
""")

FLIPPER = textwrap.dedent("""
    import json, os, sys, time
    import rclpy
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.parameter import Parameter
    stop_file, pairs = sys.argv[1], json.loads(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("load_flipper")
    client = node.create_client(
        SetParametersAtomically, "/tether_planner/set_parameters_atomically")
    if not client.wait_for_service(timeout_sec=30.0):
        sys.exit(3)
    deadline = time.monotonic() + 120.0
    flips = 0
    while not os.path.exists(stop_file) and time.monotonic() < deadline:
        tau, t_final = pairs[flips % 2 == 0]
        request = SetParametersAtomically.Request(parameters=[
            Parameter("tau_max", value=tau).to_parameter_msg(),
            Parameter("t_final", value=t_final).to_parameter_msg()])
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
        result = future.result() if future.done() else None
        print(json.dumps({"flip": flips, "ok": bool(result and result.result.successful),
                          "reason": result.result.reason if result else "no answer"}), flush=True)
        flips += 1
        # Pace the flips so they interleave with the calls instead of flooding the node.
        time.sleep(0.05)
    node.destroy_node()
    rclpy.shutdown()
""")


def rss_kb(pid: int) -> int:
    """VmRSS of a process (kB) from /proc/PID/status."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError(f"no VmRSS for pid {pid}")


def python_process(code: str, *args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", code, *map(str, args)],
        cwd=str(REPO_ROOT),
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def stop(processes):
    for proc in processes:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10.0)


def test_concurrent_calls_with_interleaved_parameter_changes(tmp_path):
    tau, t_final = PAIRS[0]
    args = [
        "--ros-args",
        "-p",
        f"tau_max:={tau}",
        "-p",
        f"t_final:={t_final}",
        "-p",
        "profile_rate:=0.01",
    ]
    with console_process(
        "planner_node",
        "tether_planner.nodes.planner_node",
        "/tether_planner/plan",
        Trigger,
        args=args,
    ) as planner:
        with RosSession() as ros:
            warm = ros.node("load_warmup")
            for _ in range(WARMUP_CALLS):
                assert call_service(warm, Trigger, "/tether_planner/plan", timeout=30.0).success
        rss_before = rss_kb(planner.pid)
        stop_file = tmp_path / "stop"
        processes = []
        try:
            flipper = python_process(FLIPPER, stop_file, json.dumps(PAIRS))
            processes.append(flipper)
            clients = [python_process(CLIENT, i, CALLS) for i in range(CLIENTS)]
            processes += clients
            outputs = [c.communicate(timeout=PROCESS_TIMEOUT) for c in clients]
            stop_file.touch()
            flips_out, flips_err = flipper.communicate(timeout=PROCESS_TIMEOUT)
        finally:
            stop(processes)
        rss_after = rss_kb(planner.pid)
        assert planner.poll() is None, "the planner died under load"

    answers = []
    for client, (out, err) in zip(clients, outputs, strict=True):
        assert client.returncode == 0, err[-2000:]
        answers += [json.loads(line) for line in out.splitlines()]
    assert len(answers) == CLIENTS * CALLS
    assert all(a["answered"] for a in answers), [a for a in answers if not a["answered"]][:3]
    assert all(a["success"] for a in answers), [a for a in answers if not a["success"]][:3]
    seen = {(a["tau_max"], a["t_final"]) for a in answers}
    assert seen <= set(PAIRS), f"torn parameter snapshots: {seen - set(PAIRS)}"
    assert seen == set(PAIRS), "the parameter flips did not interleave with the calls"
    flips = [json.loads(line) for line in flips_out.splitlines()]
    assert flips and all(f["ok"] for f in flips), flips_err[-2000:]
    growth = rss_after - rss_before
    print(
        f"{len(answers)} calls answered, {len(flips)} atomic flips, answers per set "
        f"{ {p: sum((a['tau_max'], a['t_final']) == p for a in answers) for p in PAIRS} }, "
        f"VmRSS {rss_before} -> {rss_after} kB"
    )
    assert growth < RSS_GROWTH_BOUND_KB, f"VmRSS grew {growth} kB over {len(answers)} calls"
