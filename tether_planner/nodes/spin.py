"""The ``main()`` shared by the nodes: init, spin a MultiThreadedExecutor, shut down cleanly."""

from __future__ import annotations

import os

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor


def run_node(node_class, node_name: str, args=None) -> int:
    """Run one node until Ctrl-C or an external shutdown; returns the process exit status.

    An invalid parameter set at startup (``--params-file``, ``-p``) is logged as fatal
    with its reason and gives status 1. On SIGINT/SIGTERM the node's ``request_stop()``
    (if it has one) is called before it is destroyed, so a long callback does not
    hold the process.
    """
    # DDS stays on loopback unless the caller chose otherwise (rcl reads this at init).
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = node_class()
        except (ValueError, ParameterException) as exc:
            # Only the construction reads parameters: an error while spinning is not one.
            rclpy.logging.get_logger(node_name).fatal(f"invalid parameters: {exc}")
            return 1
        executor = MultiThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            # Callbacks still running (a plan) return at once instead of holding the exit.
            getattr(node, "request_stop", lambda: None)()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
