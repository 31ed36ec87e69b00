"""Child processes of the nodes' console scripts, as the demo and the integration tests run."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

PLANNER_PARAMS_FILES = ("planner.yaml", "planner_runtime.yaml")
"""The planner node's start-up parameter files (in config/), in order: the read-only parameters,
then the runtime ones (the only file ``ros2 param load`` accepts without failures)."""


def params_file_args(paths) -> list:
    """The ``--params-file PATH`` arguments (after ``--ros-args``) of ``paths``.

    None (an absent file) is skipped.
    """
    return [arg for path in paths if path is not None for arg in ("--params-file", str(path))]


def console_command(script: str, module: str) -> list:
    """Command of a console script: next to this Python (its venv), on PATH, or ``python -m``."""
    here = Path(sys.executable).parent / script
    if here.exists():
        return [str(here)]
    found = shutil.which(script)
    return [found] if found else [sys.executable, "-m", module]


def finish(proc: subprocess.Popen, timeout: float) -> None:
    """Wait up to ``timeout`` (s) for a process that has been asked to stop, then kill it."""
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout)


def stop(proc: subprocess.Popen, signum: int, timeout: float) -> None:
    """Send ``signum`` to a running process and :func:`finish` it."""
    if proc.poll() is None:
        proc.send_signal(signum)
    finish(proc, timeout)
