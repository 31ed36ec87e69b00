"""Winch profile intake under load (issue 17).

Accept/reject time of a large profile, peak RSS, joint_states gaps.

    .venv/bin/python bench/winch_intake.py POINTS [POINTS ...]

Starts ``winch_sim_node`` as a process (loopback only), publishes a latched plan report and a
profile of POINTS points (the 900-s plan of v0 = 10 m/s, tau_max = 2 m/s^2, sampled uniformly
and consistently), and prints the wall time from publication to the tracking report that
accepts (``flying``) or refuses it, the largest gap between joint_states messages over the
following 5 s, and the process's peak RSS (VmHWM). BENCH_WINCH_TREE=DIR runs the node from
another source tree (e.g. ``git archive`` of an older commit) instead of the installed one.
"""

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test"))
import numpy as np  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rcl_interfaces.srv import GetParameters  # noqa: E402
from ros_helpers import LatchedCollector, RosSession, console_process, ros_environment  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from msg_adapters.plan_report import to_diagnostic_array  # noqa: E402
from msg_adapters.tracking import from_diagnostic_array as tracking_values  # noqa: E402
from msg_adapters.winch_profile import serialize_joint_trajectory  # noqa: E402
from tether_planner.nodes.parameters import latched_qos, stream_qos  # noqa: E402
from tether_planner.optimizer import plan  # noqa: E402
from tether_planner.problem import LoftingProblem  # noqa: E402
from tether_planner.winch_profile import WinchProfile, plan_kinematics, reduced_mass  # noqa: E402

MASS = reduced_mass(100.0, 1.0e5)
LATCHED = latched_qos()
DEEP = latched_qos(depth=1000)
VOLATILE = stream_qos(depth=1000)


def peak_rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return -1


def measure(points: int, solution) -> None:
    t = np.linspace(0.0, solution.evaluation.t_final, points)
    _, r, r_dot, r_ddot, tau = plan_kinematics(solution, t)
    profile = WinchProfile(
        times=t,
        tether_length=r,
        cable_rate=r_dot,
        cable_accel=r_ddot,
        tension=MASS * tau,
        reduced_mass=MASS,
    )
    values = dict(
        solution.to_json_dict(),
        plan_id=f"n{points}",
        reduced_mass_kg=MASS,
        release_separation_m=float(r[-1]),
        v0_m_s=float(r_dot[0]),
    )
    with RosSession() as ros:
        node = ros.node("intake_bench")
        with console_process(
            "winch_sim_node",
            "tether_planner.nodes.winch_sim_node",
            "/winch_sim/get_parameters",
            GetParameters,
            args=["--ros-args", "-p", "update_rate:=20.0"],
        ) as winch:
            tracking = LatchedCollector(node, DiagnosticArray, "/winch_sim/tracking", DEEP)
            states = LatchedCollector(node, JointState, "/winch_sim/joint_states", VOLATILE)
            states.wait_for_publishers()
            arrivals = []
            node.create_subscription(
                JointState,
                "/winch_sim/joint_states",
                lambda _: arrivals.append(time.monotonic()),
                VOLATILE,
            )
            tracking.wait(timeout=20.0)
            node.create_publisher(DiagnosticArray, "/tether_planner/plan_report", LATCHED).publish(
                to_diagnostic_array(values, "tether_winch", 0.0)
            )
            data = serialize_joint_trajectory(profile, "tether_winch", "orbiter_lvlh")
            sent = time.monotonic()
            node.create_publisher(
                JointTrajectory, "/tether_planner/winch_profile", LATCHED
            ).publish(data)
            answer = tracking_values(
                tracking.wait(
                    predicate=lambda m: (
                        tracking_values(m).get("status") == "flying"
                        or bool(tracking_values(m).get("last_rejection"))
                    ),
                    timeout=120.0,
                )
            )
            took = time.monotonic() - sent
            time.sleep(5.0)
            window = [a for a in arrivals if a >= sent]
            gap = max(np.diff([sent, *window, time.monotonic()]))
            rss = peak_rss_kb(winch.pid)
        outcome = (
            "accepted"
            if answer.get("status") == "flying"
            else f"refused: {answer['last_rejection'][:90]}"
        )
        print(
            f"{points:7d} points ({len(data) / 1e6:.1f} MB): {outcome}; {took:.2f} s to answer, "
            f"largest joint_states gap {gap:.2f} s (20 Hz), peak RSS {rss / 1024:.0f} MB"
        )


def use_tree(tree: str) -> None:
    """Start the node from ``tree``.

    Drop the editable install's finder, which would win over sys.path.
    """
    import ros_helpers

    code = (
        "import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in "
        "type(f).__module__]; "
        f"sys.path.insert(0, {tree!r}); from tether_planner.nodes.winch_sim_node import main; "
        "sys.exit(main())"
    )
    ros_helpers.console_command = lambda script, module: [sys.executable, "-c", code]


if __name__ == "__main__":
    ros_environment()
    if os.environ.get("BENCH_WINCH_TREE"):
        use_tree(os.environ["BENCH_WINCH_TREE"])
    os.environ.setdefault("ROS_HELPERS_QUIET", "1")
    sol = plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=900.0))
    for n in map(int, sys.argv[1:] or ["20000", "100000", "200000"]):
        measure(n, sol)
