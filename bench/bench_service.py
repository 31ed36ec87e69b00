"""Round-trip time of the planner's ~/plan service (node warm), with an in-process baseline.

Starts ``planner_node`` as a subprocess (as ``ros2 run`` would), waits for its
service, makes WARMUP calls, then CALLS timed calls from a client in this process
and prints the median and 95th percentile of the round trip. As a same-run
baseline it times the core's ``plan()`` in this process on the same problem
(the paper's case), and prints the ratio of the medians: the ROS overhead is
service transport, JSON encoding and publishing the three latched messages.

Usage:  .venv/bin/python bench/bench_service.py [--calls 100] [--warmup 5]
Runs only on localhost (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in its own ROS_DOMAIN_ID.
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test"))

from ros_helpers import REPO_ROOT, RosSession, console_process, ros_environment, wait_for  # noqa: E402

ros_environment()

from std_srvs.srv import Trigger  # noqa: E402

from tether_planner.optimizer import plan  # noqa: E402
from tether_planner.problem import LoftingProblem  # noqa: E402

SERVICE = "/tether_planner/plan"


def percentile(values, q):
    """The q-quantile (0..1) by linear interpolation between order statistics."""
    ordered = sorted(values)
    pos = q * (len(ordered) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


def time_service(calls: int, warmup: int):
    args = ["--ros-args", "--params-file", str(REPO_ROOT / "config" / "planner.yaml")]
    with console_process("planner_node", "tether_planner.nodes.planner_node", SERVICE, Trigger, args=args):
        with RosSession() as ros:
            node = ros.node("bench_client")
            client = node.create_client(Trigger, SERVICE)
            if not client.wait_for_service(timeout_sec=30.0):
                raise RuntimeError(f"{SERVICE} not available")
            samples = []
            for i in range(warmup + calls):
                t0 = time.perf_counter()
                response = wait_for(client.call_async(Trigger.Request()), timeout=60.0)
                elapsed = time.perf_counter() - t0
                if not response.success:
                    raise RuntimeError(f"plan failed: {response.message}")
                if i >= warmup:
                    samples.append(elapsed)
            body = json.loads(response.message)
    return samples, body


def time_core(calls: int):
    problem = LoftingProblem()
    plan(problem)
    samples = []
    for _ in range(calls):
        t0 = time.perf_counter()
        plan(problem)
        samples.append(time.perf_counter() - t0)
    return samples


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=5)
    opts = parser.parse_args(argv)
    service, body = time_service(opts.calls, opts.warmup)
    core = time_core(opts.calls)
    med_s, p95_s = statistics.median(service), percentile(service, 0.95)
    med_c = statistics.median(core)
    print(f"planner service ~/plan round trip over {len(service)} calls (node warm, paper's case, "
          f"delta_e = {body['delta_e_j_kg']:.6g} J/kg):")
    print(f"  median {med_s * 1e3:.1f} ms   p95 {p95_s * 1e3:.1f} ms   "
          f"min {min(service) * 1e3:.1f} ms   max {max(service) * 1e3:.1f} ms")
    print(f"in-process plan() baseline over {len(core)} calls: median {med_c * 1e3:.1f} ms   "
          f"p95 {percentile(core, 0.95) * 1e3:.1f} ms")
    print(f"ratio service/plan() medians: {med_s / med_c:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
