"""Round-trip time of the planner's ~/plan service (node warm), with an in-process baseline.

Starts ``planner_node`` as a subprocess (as ``ros2 run`` would), waits for its
service, makes WARMUP calls, then CALLS timed calls from a client in this process
and prints the median and 95th percentile of the round trip. As a same-run
baseline it times the core's ``plan()`` in this process on the same problem
(the paper's case), and prints the ratio of the medians: the ROS overhead is
service transport, JSON encoding and publishing the three latched messages.
A breakdown times, in this process, the steps of the node's service callback on
the same plan: sampling, building the profile and path (serialized with numpy as
the node publishes them, and as message objects with rclpy's conversion of them,
serialize_message, which is what publishing objects costs) and the report.

With --subscribe, the client process also subscribes to the three latched topics
(TRANSIENT_LOCAL, raw), so every plan's messages are delivered, not only published;
raw, because deserializing them into Python objects in the client's one executor
thread would delay its own service response by the client's decoding time.

Usage:  .venv/bin/python bench/bench_service.py [--calls 100] [--warmup 5] [--subscribe]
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

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from msg_adapters.payload_path import serialize_path, to_path  # noqa: E402
from msg_adapters.plan_report import to_diagnostic_array  # noqa: E402
from msg_adapters.winch_profile import serialize_joint_trajectory, to_joint_trajectory  # noqa: E402
from tether_planner.nodes.parameters import latched_qos  # noqa: E402
from tether_planner.nodes.processes import PLANNER_PARAMS_FILES, params_file_args  # noqa: E402
from tether_planner.optimizer import plan  # noqa: E402
from tether_planner.problem import LoftingProblem  # noqa: E402
from tether_planner.winch_profile import reduced_mass, sample_plan  # noqa: E402

SERVICE = "/tether_planner/plan"
TOPICS = {
    "winch_profile": JointTrajectory,
    "payload_path": PathMsg,
    "plan_report": DiagnosticArray,
}
JOINT, FRAME = "tether_winch", "orbiter_lvlh"


def percentile(values, q):
    """The q-quantile (0..1) by linear interpolation between order statistics."""
    ordered = sorted(values)
    pos = q * (len(ordered) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


def time_service(calls: int, warmup: int, subscribe: bool = False):
    args = [
        "--ros-args",
        *params_file_args(REPO_ROOT / "config" / name for name in PLANNER_PARAMS_FILES),
    ]
    with console_process(
        "planner_node", "tether_planner.nodes.planner_node", SERVICE, Trigger, args=args
    ):
        with RosSession() as ros:
            node = ros.node("bench_client")
            if (
                subscribe
            ):  # raw: the bytes are delivered, not deserialized into Python objects here
                latched = latched_qos()
                for name, msg_type in TOPICS.items():
                    node.create_subscription(
                        msg_type, f"/tether_planner/{name}", lambda msg: None, latched, raw=True
                    )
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


def median_ms(fn, calls: int) -> float:
    """Median wall time of ``fn()`` over ``calls`` calls after one warm-up call (ms)."""
    fn()
    samples = []
    for _ in range(calls):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples) * 1e3


def time_breakdown(calls: int) -> dict:
    """Median times (ms) of the service callback's steps on the paper's case, in this process."""
    solution = plan(LoftingProblem())
    mass = reduced_mass(100.0, 1.0e5)
    profile, path = sample_plan(solution, 1.0, mass)
    report = dict(solution.to_json_dict(), plan_id="0" * 32, reduced_mass_kg=mass)
    objects = (to_joint_trajectory(profile, JOINT, FRAME), to_path(path, FRAME))
    return {
        "sample_plan": median_ms(lambda: sample_plan(solution, 1.0, mass), calls),
        "profile + path, serialized (published)": median_ms(
            lambda: (
                serialize_joint_trajectory(profile, JOINT, FRAME),
                serialize_path(path, FRAME),
            ),
            calls,
        ),
        "profile + path, message objects": median_ms(
            lambda: (to_joint_trajectory(profile, JOINT, FRAME), to_path(path, FRAME)), calls
        ),
        "  + their conversion at publish (serialize_message)": median_ms(
            lambda: [serialize_message(m) for m in objects], calls
        ),
        "plan_report": median_ms(lambda: to_diagnostic_array(report, JOINT, 0.0), calls),
        "points": profile.times.size,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument(
        "--subscribe",
        action="store_true",
        help="subscribe to the latched topics in the client process",
    )
    opts = parser.parse_args(argv)
    service, body = time_service(opts.calls, opts.warmup, opts.subscribe)
    core = time_core(opts.calls)
    steps = time_breakdown(min(opts.calls, 20))
    med_s, p95_s = statistics.median(service), percentile(service, 0.95)
    med_c = statistics.median(core)
    print(
        f"planner service ~/plan round trip over {len(service)} calls (node warm, paper's case, "
        f"delta_e = {body['delta_e_j_kg']:.6g} "
        f"J/kg{', topics subscribed' if opts.subscribe else ''}):"
    )
    print(
        f"  median {med_s * 1e3:.1f} ms   p95 {p95_s * 1e3:.1f} ms   "
        f"min {min(service) * 1e3:.1f} ms   max {max(service) * 1e3:.1f} ms"
    )
    print(
        f"in-process plan() baseline over {len(core)} calls: median {med_c * 1e3:.1f} ms   "
        f"p95 {percentile(core, 0.95) * 1e3:.1f} ms"
    )
    print(f"ratio service/plan() medians: {med_s / med_c:.2f}")
    print(
        f"breakdown of the callback after plan() (medians, in this process, {steps.pop('points')} "
        "points):"
    )
    for name, ms in steps.items():
        print(f"  {name:<52} {ms:7.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
