"""Shared helpers for launch-free rclpy tests (see /work/shared/CONVENTIONS.md).

* :func:`ros_environment` - the localhost-only DDS environment (conftest.py sets
  it for pytest; this repeats it for scripts such as benchmarks).
* :class:`RosSession` - its own ``Context``, a SingleThreadedExecutor spinning in
  a daemon thread, nodes added to it, and the teardown order of the conventions.
* :func:`call_service`, :func:`wait_for` - bounded waits, never sleep-and-hope.
* :class:`LatchedCollector` - a subscriber that records messages and signals
  arrival through a ``threading.Event``.
* :func:`console_process` - start a console script (or ``python -m module``) as a
  subprocess, wait for one of its services, and always terminate it.

Generic on purpose: nothing here knows about tether_planner's nodes.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402  (after the environment is set)
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from tether_planner.nodes.parameters import LATCHED_QOS  # noqa: E402
from tether_planner.nodes.processes import console_command, stop  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parent.parent


def ros_environment() -> dict:
    """os.environ with localhost-only discovery and a ROS_DOMAIN_ID (pid-derived if unset)."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 101))
    return dict(os.environ)


def domain_id() -> int:
    """The ROS domain id of this process (from the environment)."""
    return int(ros_environment()["ROS_DOMAIN_ID"])


class RosSession:
    """A Context, an executor spinning in a daemon thread, and the nodes added to it.

    Use as a context manager (or call :meth:`close`)::

        with RosSession() as ros:
            node = ros.add(MyNode(context=ros.context))
            client_node = ros.node("client")

    Teardown order (CONVENTIONS.md): executor.shutdown(), destroy every node,
    rclpy.shutdown(context), thread.join(timeout).
    """

    def __init__(self, domain: int = None, join_timeout: float = 10.0):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id() if domain is None else domain)
        self.executor = SingleThreadedExecutor(context=self.context)
        self._nodes = []
        self._join_timeout = join_timeout
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        # spin() ends with ExternalShutdownException (or returns) when the context shuts down.
        with contextlib.suppress(Exception):
            self.executor.spin()

    def add(self, node):
        """Spin ``node`` (created with ``context=self.context``); returns it."""
        self._nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str, **kwargs):
        """A plain helper node in this context, spun by the executor."""
        return self.add(rclpy.create_node(name, context=self.context, **kwargs))

    def close(self):
        self.executor.shutdown()
        for node in reversed(self._nodes):
            node.destroy_node()
        self._nodes.clear()
        rclpy.shutdown(context=self.context)
        self._thread.join(self._join_timeout)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def wait_for(future, timeout: float):
    """Wait for an rclpy Future completed by a spinning executor; return its result.

    Raises
    ------
    TimeoutError
        When it is not done within ``timeout`` (s).
    """
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    if not done.wait(timeout):
        raise TimeoutError(f"no result within {timeout} s")
    return future.result()


def call_service(node, srv_type, name: str, request=None, timeout: float = 20.0):
    """Call a service from ``node`` (spun elsewhere); wait for it first. Returns the response."""
    client = node.create_client(srv_type, name)
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {name} not available within {timeout} s")
        return wait_for(
            client.call_async(request if request is not None else srv_type.Request()), timeout
        )
    finally:
        node.destroy_client(client)


class LatchedCollector:
    """Subscribe ``node`` to a topic and keep the messages; ``event`` is set on each one."""

    def __init__(self, node, msg_type, topic: str, qos=LATCHED_QOS):
        self.messages = []
        self._lock = threading.Lock()
        self._new = threading.Condition(self._lock)
        self.subscription = node.create_subscription(msg_type, topic, self._on_message, qos)

    def _on_message(self, msg):
        with self._new:
            self.messages.append(msg)
            self._new.notify_all()

    def wait_for_publishers(self, count: int = 1, timeout: float = 20.0) -> None:
        """Block until ``count`` publishers are matched.

        A VOLATILE topic loses what is sent before.
        """
        deadline = time.monotonic() + timeout
        while self.subscription.get_publisher_count() < count:
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"{self.subscription.get_publisher_count()} of {count} publishers matched "
                    f"{self.subscription.topic_name} within {timeout} s"
                )
            time.sleep(0.01)

    def wait(self, count: int = 1, timeout: float = 20.0, predicate=None):
        """Wait until ``count`` messages (satisfying ``predicate``) arrived.

        Return the last of them.

        Raises
        ------
        TimeoutError
        """

        def matching():
            return [m for m in self.messages if predicate is None or predicate(m)]

        deadline = time.monotonic() + timeout
        with self._new:
            while len(matching()) < count:
                left = deadline - time.monotonic()
                if left <= 0 or not self._new.wait(left):
                    if len(matching()) >= count:
                        break
                    raise TimeoutError(f"{len(matching())} of {count} messages within {timeout} s")
            return matching()[count - 1]


@contextlib.contextmanager
def console_process(
    script: str,
    module: str,
    service: str,
    srv_type,
    args=(),
    wait_timeout: float = 30.0,
    stop_timeout: float = 10.0,
):
    """Run a console script as a subprocess until the block ends; wait for ``service`` first.

    Parameters
    ----------
    script, module : str
        Console script name and the module to run with ``python -m`` if absent.
    service : str
        Absolute name of a service the process offers; the block starts once
        it is available.
    srv_type : type
        Its type.
    args : sequence of str
        Extra arguments (e.g. ``['--ros-args', '-p', 'v0:=5.0']``).

    Yields
    ------
    subprocess.Popen
        Output goes to a temporary log file, included in the error when startup fails.

    The process gets SIGTERM (rclpy shuts down cleanly), then SIGKILL after
    ``stop_timeout`` (s); it is always stopped, even when the block raises.
    """
    env = ros_environment()
    env["PYTHONUNBUFFERED"] = "1"
    log = open(os.devnull if os.environ.get("ROS_HELPERS_QUIET") else _log_path(script), "w+")
    proc = subprocess.Popen(
        [*console_command(script, module), *args],
        env=env,
        cwd=str(REPO_ROOT),
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        with RosSession() as ros:
            probe = ros.node(f"probe_{os.getpid()}_{threading.get_ident() % 10000}")
            client = probe.create_client(srv_type, service)
            deadline = time.monotonic() + wait_timeout
            while not client.wait_for_service(timeout_sec=0.5):
                if proc.poll() is not None or time.monotonic() > deadline:
                    log.seek(0)
                    raise RuntimeError(
                        f"{script} did not offer {service} (exit code {proc.poll()}):\n"
                        f"{log.read()[-4000:]}"
                    )
            probe.destroy_client(client)
        yield proc
    finally:
        stop(proc, signal.SIGTERM, stop_timeout)
        log.close()


def _log_path(script: str) -> str:
    path = (
        Path(os.environ.get("TMPDIR", "/tmp"))
        / f"{script}-{os.getpid()}-{time.monotonic_ns()}.log"
    )
    return str(path)
