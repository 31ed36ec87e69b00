"""The one progress display of the command line and the demo.

A live bar on a terminal, a few plain lines in a log.

On a terminal the bar redraws in place (carriage return). Anywhere else (``make run > demo.log``, a
pipe, CI) a redraw would pile up as thousands of carriage-return updates on one line, so the bar is
printed as a plain line only each time progress crosses another tenth (at most 11 lines), and at
the end. Standard library only: it is imported by the CLI, whose start-up time counts.
"""

from __future__ import annotations

import sys

LOG_STEPS = 10
"""Plain lines per task on a non-terminal (one per 1/LOG_STEPS of progress), plus the last one."""


class Progress:
    """Progress of ``total`` units of work, on ``stream`` (default stderr).

    Parameters
    ----------
    total : float
        Work at completion (plans, simulated seconds, ...).
    enabled : bool
        False: print nothing (``--no-progress``).
    width : int
        Characters of the bar.
    stream : file, optional
        Where to print; a live bar when ``stream.isatty()``.
    """

    def __init__(self, total: float, enabled: bool = True, width: int = 30, stream=None):
        self.total = max(float(total), 1e-300)
        self.enabled = enabled
        self.width = width
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.live = bool(isatty and isatty())
        self._next_step = 1  # plain lines: the next tenth to report
        self._last_line = ""
        self._last_detail = ""
        self._closed = False

    def _line(self, fraction: float, detail: str) -> str:
        filled = round(fraction * self.width)
        bar = "#" * filled + "." * (self.width - filled)
        return f"[{bar}] {100 * fraction:5.1f}%  {detail}".rstrip()

    def update(self, done: float, detail: str = "") -> None:
        """Progress is ``done`` of ``total``.

        ``detail`` follows the bar (e.g. ``2/7 T_f = 30 min``).
        """
        if not self.enabled or self._closed:
            return
        fraction = min(max(done / self.total, 0.0), 1.0)
        line = self._line(fraction, detail)
        if self.live:
            # Blank out what is left of a longer previous line.
            self.stream.write("\r" + line + " " * max(len(self._last_line) - len(line), 0))
        elif fraction * LOG_STEPS >= self._next_step or fraction >= 1.0:
            self.stream.write(line + "\n")
            self._next_step = int(fraction * LOG_STEPS) + 1
        else:
            return
        self._last_line, self._last_detail = line, detail
        self.stream.flush()

    def close(self, done: float | None = None, detail: str | None = None) -> None:
        """Show the final state and end the line.

        ``done`` defaults to ``total``, ``detail`` to the last one.

        Later updates print nothing.
        """
        if not self.enabled or self._closed:
            return
        done = self.total if done is None else done
        detail = self._last_detail if detail is None else detail
        if self.live:
            self.update(done, detail)
            self.stream.write("\n")
        else:
            line = self._line(min(max(done / self.total, 0.0), 1.0), detail)
            if line != self._last_line:  # not already the last plain line
                self.stream.write(line + "\n")
        self.stream.flush()
        self._closed = True
