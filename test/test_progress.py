"""tether_planner.progress.

A live bar on a terminal, at most LOG_STEPS + 1 plain lines elsewhere.
"""

import io

import pytest

from tether_planner.progress import LOG_STEPS, Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize("updates", [1, 3, 7, 21, 5000])
def test_log_gets_a_line_per_tenth_at_most(updates):
    log = io.StringIO()
    bar = Progress(updates, stream=log)
    for i in range(updates):
        bar.update(i + 1, f"{i + 1}/{updates}")
    bar.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and log.getvalue().endswith("\n")
    assert len(lines) <= min(updates, LOG_STEPS) + 1
    assert lines[-1] == f"[{'#' * 30}] 100.0%  {updates}/{updates}"  # close() repeats nothing
    percents = [float(line.split("]")[1].split("%")[0]) for line in lines]
    assert percents == sorted(percents)


def test_terminal_gets_one_live_line():
    tty = Terminal()
    bar = Progress(4, stream=tty)
    for i in range(4):
        bar.update(i + 1, "a much longer detail at first" if i == 0 else "short")
    bar.close(detail="short")
    out = tty.getvalue()
    assert out.count("\n") == 1 and out.endswith("\n") and out.count("\r") == 5
    assert out.split("\r")[2].startswith("[") and out.split("\r")[2].endswith(
        " "
    )  # the longer line blanked out


def test_disabled_prints_nothing_and_close_is_final():
    quiet, log = io.StringIO(), io.StringIO()
    Progress(3, enabled=False, stream=quiet).update(2)
    bar = Progress(2, stream=log)
    bar.close(1, "stopped early")
    bar.update(2)
    assert quiet.getvalue() == ""
    assert log.getvalue().splitlines() == ["[" + "#" * 15 + "." * 15 + "]  50.0%  stopped early"]
