"""End-to-end demo (``make run``, console script ``tether-demo``).

Starts the planner node and the winch simulator as separate processes on the
loopback interface (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a ROS_DOMAIN_ID of
its own), calls ``/tether_planner/plan`` with the default configuration
(config/planner_runtime.yaml), lets the winch fly the profile at an accelerated time
scale with a progress bar, prints a summary table (planned; for a Hill-model plan the
paper-model plan of the same mission, as planned and flown in the Hill model; for a
paper-model plan the Hill model of the same plan; achieved) and writes PNG plots to the output
folder. Every process it started is stopped at the end, on Ctrl-C and on errors.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy is imported

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from msg_adapters.joint_state import from_joint_state  # noqa: E402
from msg_adapters.time import time_to_ns  # noqa: E402
from msg_adapters.tracking import from_diagnostic_array as tracking_values  # noqa: E402
from msg_adapters.winch_profile import from_joint_trajectory  # noqa: E402
from tether_planner.evaluation import evaluate  # noqa: E402
from tether_planner.hill_model import integrate_plan  # noqa: E402
from tether_planner.nodes.parameters import LATCHED_QOS, stream_qos  # noqa: E402
from tether_planner.nodes.processes import (
    PLANNER_PARAMS_FILES,
    console_command,
    finish,
    params_file_args,
)  # noqa: E402
from tether_planner.optimizer import plan as optimize  # noqa: E402
from tether_planner.problem import LoftingProblem, Plan  # noqa: E402
from tether_planner.progress import Progress  # noqa: E402
from tether_planner.schema import json_key  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIRS = (REPO_ROOT / "config", Path(sys.prefix) / "share" / "tether_planner" / "config")
STOP_TIMEOUT = 10.0
"""Seconds a child process gets to exit after SIGINT before it is killed."""


def config_file(name: str):
    """The installed or source-tree config file ``name`` (None when absent)."""
    for folder in CONFIG_DIRS:
        if (folder / name).is_file():
            return folder / name
    return None


def ros_args(params_files, overrides: dict) -> list:
    """``--ros-args`` with each file of ``params_files`` (None = absent) and ``-p`` overrides."""
    args = ["--ros-args", *params_file_args(params_files)]
    for name, value in overrides.items():
        args += ["-p", f"{name}:={value}"]
    return args


class Children:
    """Processes started by the demo.

    :meth:`stop_all` ends each by its pid (SIGINT, then SIGKILL).
    """

    def __init__(self, log_dir: Path):
        self.procs = []
        self.log_dir = log_dir

    def start(self, name: str, command: list, env: dict) -> subprocess.Popen:
        """Start ``command`` as child ``name``, its output in ``log_dir/name.log``."""
        log = open(self.log_dir / f"{name}.log", "w")
        # Own process group, so a Ctrl-C in the terminal reaches only the demo,
        # which then stops the children in order.
        proc = subprocess.Popen(
            command,
            env=env,
            cwd=str(REPO_ROOT),
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.procs.append((name, proc, log))
        return proc

    def check(self) -> None:
        """Raise RuntimeError when a child has exited (naming it and its log)."""
        for name, proc, _ in self.procs:
            if proc.poll() is not None:
                raise RuntimeError(
                    f"{name} exited with code {proc.returncode}; see {self.log_dir / name}.log"
                )

    def stop_all(self) -> None:
        """Stop the children, last started first: SIGINT, then SIGKILL after STOP_TIMEOUT."""
        for _, proc, _ in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for _, proc, log in reversed(self.procs):
            finish(proc, STOP_TIMEOUT)
            log.close()
        self.procs.clear()


def parse_args(argv):
    """The demo's command line."""
    parser = argparse.ArgumentParser(prog="tether-demo", description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--output", default="out/demo", help="folder for the plots (default: %(default)s)"
    )
    parser.add_argument(
        "--time-scale",
        type=float,
        default=100.0,
        help="simulated seconds per wall second (default: %(default)s)",
    )
    parser.add_argument(
        "--t-final",
        type=float,
        default=None,
        help="override the plan's release time T_f (s); default: config/planner_runtime.yaml",
    )
    parser.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else one derived from the pid)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=110.0,
        help="give up after this many wall seconds (default: %(default)s)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    """Run the demo; returns the exit code (0 when the release was executed)."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 101))
    output = Path(args.output)
    output.mkdir(parents=True, exist_ok=True)
    # A terminated demo stops its children too; SIGINT is set explicitly because a
    # shell starts background jobs with it ignored.
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)
    children = Children(Path(tempfile.mkdtemp(prefix="tether-demo-")))
    try:
        return _run(args, output, children)
    except KeyboardInterrupt:
        print("\ninterrupted; stopping the nodes", file=sys.stderr)
        return 130
    except (RuntimeError, TimeoutError) as exc:
        print(f"\ntether-demo: error: {exc}", file=sys.stderr)
        return 1
    finally:
        children.stop_all()


def _run(args, output: Path, children: Children) -> int:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    planner_overrides = {} if args.t_final is None else {"t_final": float(args.t_final)}
    children.start(
        "planner_node",
        console_command("planner_node", "tether_planner.nodes.planner_node")
        + ros_args([config_file(name) for name in PLANNER_PARAMS_FILES], planner_overrides),
        env,
    )
    children.start(
        "winch_sim_node",
        console_command("winch_sim_node", "tether_planner.nodes.winch_sim_node")
        + ros_args([config_file("winch_sim.yaml")], {"time_scale": float(args.time_scale)}),
        env,
    )
    print(
        f"tether-demo: ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} (localhost only); "
        f"node logs in {children.log_dir}"
    )
    deadline = time.monotonic() + args.timeout
    with DemoSession(int(os.environ["ROS_DOMAIN_ID"])) as session:
        session.wait_ready(children, deadline)
        plan = session.plan(deadline)
        print(f"plan {plan[json_key('plan_id')]}: {plan[json_key('message')]}")
        result = session.follow(plan, children, deadline, progress=not args.no_progress)
    print(render(result, output))
    return 0 if result.tracking.get("release_executed") else 1


# ---- the ROS side: one node in this process -----------------------------------------------------

JOINT = "tether_winch"
RECORDING_QOS = stream_qos(depth=100)
"""The shared stream profile with a deeper queue: the demo records every joint state."""
POLL = 0.25
"""Seconds between progress updates and liveness checks of the children."""


@dataclass(frozen=True)
class DemoResult:
    """What one demo flight produced.

    Attributes
    ----------
    plan : dict
        The plan JSON (service response).
    tracking : dict
        The winch simulator's final tracking report.
    profile : WinchProfile
        The profile as received.
    path : ndarray, shape (n, 2)
        Planned payload path [rho, eta] (m).
    followed : ndarray, shape (m, 4)
        Joint states during the flight: plan time (s), tether length (m), reel rate (m/s), tension
        (N).
    """

    plan: dict
    tracking: dict
    profile: object
    path: np.ndarray
    followed: np.ndarray


class DemoSession:
    """A Context, a node with the demo's subscriptions and client, its executor in a thread."""

    def __init__(self, domain_id: int):
        self.context = Context()
        # No rclpy signal handlers: Ctrl-C must raise KeyboardInterrupt
        # so the demo stops its children.
        rclpy.init(
            context=self.context,
            domain_id=domain_id,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self.node = rclpy.create_node("tether_demo", context=self.context)
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self.profile_msg = self.path_msg = None
        self.tracking = []
        self.joint_states = []
        n = self.node
        n.create_subscription(
            JointTrajectory,
            "/tether_planner/winch_profile",
            self._keep("profile_msg"),
            LATCHED_QOS,
        )
        n.create_subscription(
            PathMsg, "/tether_planner/payload_path", self._keep("path_msg"), LATCHED_QOS
        )
        n.create_subscription(
            DiagnosticArray, "/winch_sim/tracking", self._on_tracking, LATCHED_QOS
        )
        n.create_subscription(
            JointState, "/winch_sim/joint_states", self._on_joint_state, RECORDING_QOS
        )
        self.client = n.create_client(Trigger, "/tether_planner/plan")
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        with contextlib.suppress(Exception):  # ends with the context's shutdown
            self.executor.spin()

    def _keep(self, attr):
        def store(msg):
            with self._changed:
                setattr(self, attr, msg)
                self._changed.notify_all()

        return store

    def _on_tracking(self, msg):
        with contextlib.suppress(ValueError):
            values = tracking_values(msg)
            with self._changed:
                self.tracking.append(values)
                self._changed.notify_all()

    def _on_joint_state(self, msg):
        with contextlib.suppress(ValueError):
            sample = (time_to_ns(msg.header.stamp), *from_joint_state(msg, JOINT))
            with self._lock:
                self.joint_states.append(sample)

    def close(self):
        """Stop the executor, destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(STOP_TIMEOUT)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _wait(self, predicate, children, deadline, what: str, tick=None):
        """Wait until predicate() (called under the lock) is truthy; returns its value."""
        with self._changed:
            while True:
                value = predicate()
                if value:
                    return value
                if time.monotonic() > deadline:
                    raise TimeoutError(f"timed out waiting for {what}")
                self._changed.wait(POLL)
                children.check()
                if tick is not None:
                    tick()

    def wait_ready(self, children, deadline) -> None:
        """Wait for the plan service and the winch simulator's first (latched) tracking report."""
        while not self.client.wait_for_service(timeout_sec=POLL):
            children.check()
            if time.monotonic() > deadline:
                raise TimeoutError("timed out waiting for /tether_planner/plan")
        self._wait(lambda: self.tracking, children, deadline, "the winch simulator")

    def plan(self, deadline) -> dict:
        """Call ``/tether_planner/plan``.

        Returns the plan JSON (raises RuntimeError on failure).
        """
        done = threading.Event()
        future = self.client.call_async(Trigger.Request())
        future.add_done_callback(lambda _: done.set())
        if not done.wait(max(0.0, deadline - time.monotonic())):
            raise TimeoutError("the plan service did not answer in time")
        response = future.result()
        body = json.loads(response.message)
        if not response.success:
            raise RuntimeError(f"planning failed: {body.get('error')}: {body.get('message')}")
        return body

    def follow(self, plan: dict, children, deadline, progress: bool = True) -> DemoResult:
        """Wait for the flight of ``plan`` to end (release or stop) with a progress bar.

        Collect the data.
        """
        plan_id = plan[json_key("plan_id")]

        def final():
            ours = [t for t in self.tracking if t.get("plan_id") == plan_id]
            return ours[-1] if ours and ours[-1].get("release_reason") else None

        bar = Progress(plan[json_key("t_final")], enabled=progress, width=40)

        def tick():
            ours = [
                t
                for t in self.tracking
                if t.get("plan_id") == plan_id and "ejection_stamp_ns" in t
            ]
            if ours and self.joint_states:
                stamp, length, _, tension = self.joint_states[-1]
                t = (stamp - ours[-1]["ejection_stamp_ns"]) / 1e9 * ours[-1]["time_scale"]
                bar.update(
                    t,
                    f"t={min(t, bar.total):7.1f}/{bar.total:.0f} s  tether {length:9.1f} m  "
                    f"tension {tension:6.1f} N",
                )

        tracking = self._wait(final, children, deadline, f"the release of plan {plan_id}", tick)
        released = tracking.get("release_time_s", plan[json_key("t_final")])
        bar.close(released, f"t={released:7.1f}/{bar.total:.0f} s  released")
        with self._lock:
            profile_msg, path_msg, states = (
                self.profile_msg,
                self.path_msg,
                list(self.joint_states),
            )
        if profile_msg is None or path_msg is None:
            raise RuntimeError("the winch profile or payload path was not received")
        start, scale = tracking["ejection_stamp_ns"], tracking["time_scale"]
        followed = np.array(
            [((s - start) / 1e9 * scale, p, v, e) for s, p, v, e in states if s >= start],
            dtype=float,
        ).reshape(-1, 4)
        path = np.array(
            [(p.pose.position.x, p.pose.position.y) for p in path_msg.poses], dtype=float
        )
        return DemoResult(
            plan=plan,
            tracking=tracking,
            profile=from_joint_trajectory(profile_msg, 1.0, JOINT),
            path=path,
            followed=followed[followed[:, 0] <= tracking.get("release_time_s", math.inf)],
        )


# ---- report: table and plots --------------------------------------------------------------------


def plan_and_problem(plan: dict) -> tuple:
    """The Plan of a plan JSON and the LoftingProblem it was planned in, as far as the JSON says.

    The problem's v0, tau_max, t_final, orbit_period and model (its other fields take the
    defaults, as an evaluation does not depend on them).
    """
    values = {
        attr: plan[json_key(attr)]
        for attr in ("v0", "tau_max", "t_final", "orbit_period", "model")
    }
    return (
        Plan(plan[json_key("theta0")], plan[json_key("switch_times")]),
        LoftingProblem(**values),
    )


def hill_reference(plan: dict):
    """The numerical Hill-model (Eq. 3) evaluation of the same plan (theta0, switching times)."""
    flown, problem = plan_and_problem(plan)
    return evaluate(flown, replace(problem, model="hill"))


def comparison_columns(plan: dict) -> list:
    """(title, PlanEvaluation) columns of the summary next to the plan.

    For a paper-model plan the same plan flown in the Hill model; for a Hill-model plan the
    paper-model plan of the same mission (same N), as planned and as flown in the Hill model
    (what planning in the paper's model would have promised and delivered).
    """
    if plan[json_key("model")] == "paper":
        return [("Hill, same plan", hill_reference(plan))]
    _, problem = plan_and_problem(plan)
    tension_arcs = plan[json_key("tension_arcs")]
    paper = optimize(replace(problem, tension_arcs=tension_arcs, model="paper")).evaluation
    if paper is None:  # the paper-model optimizer failed: a failed plan has no numbers to show
        return []
    flown = evaluate(paper.plan, replace(problem, model="hill"))
    return [("paper-model plan", paper), ("paper plan, Hill", flown)]


def _fmt(value, digits=6):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}"


SUMMARY_ROWS = (
    ("Delta E, Eq. 25 (J/kg)", "delta_e", "achieved_delta_e_j_kg"),
    ("Delta E, exact (J/kg)", "delta_e_exact", "achieved_delta_e_exact_j_kg"),
    ("release speed (m/s)", "release_speed", "achieved_release_speed_m_s"),
    ("peak reel-in speed (m/s)", "max_reel_in_speed", "achieved_peak_reel_in_speed_m_s"),
    ("release separation (m)", "release_separation", "achieved_release_separation_m"),
    ("release cable rate (m/s)", "release_cable_rate", "achieved_release_cable_rate_m_s"),
)
"""Rows of the summary: label, PlanEvaluation attribute (its JSON key is the schema's), key of
~/tracking."""


def summary_table(plan: dict, columns, tracking: dict) -> str:
    """The demo's summary table, then the achieved-vs-planned Delta E and tracking.

    Columns: planned, the comparison ``columns`` ((title, PlanEvaluation), from
    :func:`comparison_columns`), achieved (winch sim).
    """
    head = (
        "quantity",
        f"planned ({plan[json_key('model')]})",
        *(title for title, _ in columns),
        "achieved (sim)",
    )
    widths = (26,) + (16,) * (len(head) - 1)
    line = "+".join("-" * (w + 2) for w in widths)
    out = [
        line,
        " | ".join(
            h.ljust(w) if i == 0 else h.rjust(w)
            for i, (h, w) in enumerate(zip(head, widths, strict=True))
        ),
        line,
    ]
    for name, attribute, achieved_key in SUMMARY_ROWS:
        values = [
            plan[json_key(attribute)],
            *(getattr(ev, attribute) for _, ev in columns),
            tracking.get(achieved_key),
        ]
        out.append(
            " | ".join(
                [name.ljust(widths[0])]
                + [_fmt(v).rjust(w) for v, w in zip(values, widths[1:], strict=True)]
            )
        )
    out.append(line)
    achieved, planned = tracking.get("achieved_delta_e_j_kg"), plan[json_key("delta_e")]
    if achieved is not None:
        others = ", ".join(
            f"{title}: {100 * (ev.delta_e - planned) / abs(planned):+.3f} %"
            for title, ev in columns
        )
        out.append(
            f"achieved - planned Delta E: {100 * (achieved - planned) / abs(planned):+.3f} % "
            f"({others})"
        )
    out.append(
        f"tension error: RMS {_fmt(tracking.get('tension_error_rms_n'), 4)} N, "
        f"max {_fmt(tracking.get('tension_error_max_n'), 4)} N; "
        f"reel-speed error: RMS {_fmt(tracking.get('reel_speed_error_rms_m_s'), 4)} m/s, "
        f"max {_fmt(tracking.get('reel_speed_error_max_m_s'), 4)} m/s"
    )
    out.append(
        f"time at a motor limit: {_fmt(tracking.get('time_at_motor_limit_s'), 4)} s "
        f"(torque {_fmt(tracking.get('time_at_torque_limit_s'), 4)} s, "
        f"speed {_fmt(tracking.get('time_at_speed_limit_s'), 4)} s); "
        f"release executed: {tracking.get('release_executed')} ({tracking.get('release_reason')})"
    )
    return "\n".join(out)


def plot_profile(result: DemoResult, path: Path) -> None:
    """Tension and reel speed, planned vs followed; full flight and the tension arcs."""
    prof, fol = result.profile, result.followed
    switches = result.plan[json_key("switch_times")]
    t_f = prof.duration
    zoom = (max(0.0, (switches[0] if switches else t_f) - 0.05 * t_f), t_f)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex="col")
    for col, (lo, hi) in enumerate(((0.0, t_f), zoom)):
        ax_t, ax_v = axes[0, col], axes[1, col]
        ax_t.plot(prof.times, prof.tension, color="C0", lw=1.5, label="planned (profile)")
        ax_t.plot(fol[:, 0], fol[:, 3], ".", color="C1", ms=3, label="followed (joint_states)")
        ax_v.plot(prof.times, prof.cable_rate, color="C0", lw=1.5, label="planned (profile)")
        ax_v.plot(fol[:, 0], fol[:, 2], ".", color="C1", ms=3, label="followed (joint_states)")
        for ax in (ax_t, ax_v):
            ax.set_xlim(lo, hi)
            ax.grid(True, alpha=0.3)
        ax_t.set_title("whole flight" if col == 0 else "tension arc")
        ax_v.set_xlabel("time after ejection (s)")
    axes[0, 0].set_ylabel("tension (N)")
    axes[1, 0].set_ylabel("reel rate (m/s), + pays out")
    axes[0, 0].legend(loc="upper left")
    fig.suptitle(f"Winch profile vs simulated winch (plan {result.plan[json_key('plan_id')][:8]})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_path(result: DemoResult, path: Path) -> None:
    """Payload path in the rotating frame.

    Planned (the plan's model), Hill model of the plan, achieved release.
    """
    plan = result.plan
    arcs, _, solutions = integrate_plan(*plan_and_problem(plan), model="hill")
    fig, ax = plt.subplots(figsize=(9, 6))
    ax.plot(
        result.path[:, 1] / 1e3,
        result.path[:, 0] / 1e3,
        color="C0",
        lw=2,
        label=f"planned ({plan[json_key('model')]} model)",
    )
    for i, (arc, sol) in enumerate(zip(arcs, solutions, strict=True)):
        y = np.asarray(sol(np.linspace(arc.t_start, arc.t_end, 400)))
        ax.plot(
            y[1] / 1e3,
            y[0] / 1e3,
            "--",
            color="C2" if arc.tension else "C7",
            lw=1.2,
            label=("Hill model, tension arc" if arc.tension else "Hill model, free arc")
            if i < 2
            else None,
        )
    release = result.tracking.get("release_state")
    if release and None not in release:
        ax.plot(
            release[1] / 1e3,
            release[0] / 1e3,
            "o",
            color="C3",
            ms=8,
            label="achieved release (sim)",
        )
    ax.plot(
        result.path[-1, 1] / 1e3,
        result.path[-1, 0] / 1e3,
        "x",
        color="C0",
        ms=10,
        mew=2,
        label="planned release",
    )
    ax.plot(0, 0, "k*", ms=12, label="orbiter")
    ax.set_xlabel("eta, along-track (km)")
    ax.set_ylabel("rho, radial up (km)")
    ax.set_title("Payload path relative to the orbiter (rotating orbital frame)")
    ax.grid(True, alpha=0.3)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render(result: DemoResult, output: Path) -> str:
    """Write the plots into ``output``; return the summary text."""
    table = summary_table(result.plan, comparison_columns(result.plan), result.tracking)
    files = [output / "winch_profile.png", output / "payload_path.png"]
    plot_profile(result, files[0])
    plot_path(result, files[1])
    (output / "summary.txt").write_text(table + "\n")
    return table + "\nplots: " + ", ".join(str(f) for f in files)


if __name__ == "__main__":
    sys.exit(main())
