"""What a long-running command says on stderr, rate-limited.

An instrument's driver (``rtcontrol track``) runs for hours beside a client
that may never read its stderr; a pipe nobody reads holds about 64 kB, and a
write to a full pipe blocks. `Reporter` keeps that from happening: per kind
of event (a lost sample, later a stuck sensor or a distortion) it writes the
first `first` events one line each, then only a count, at most once per
interval, the interval doubling from `interval` up to `longest` seconds,
and a summary per kind at the end (`close`). Lines carry no stack traces.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Reporter", "progress_bar", "show_progress"]


class Reporter:
    """Rate-limited event lines on `stream` (default stderr).

    Parameters
    ----------
    stream : file, optional
    first : int
        Events of one kind reported one line each before counting starts.
    interval, longest : float
        First and longest time in s between two count lines of one kind.
    clock : callable, optional
        Time in s (default `time.monotonic`).
    """

    def __init__(self, stream=None, *, first: int = 5, interval: float = 1.0,
                 longest: float = 60.0, clock=time.monotonic):
        self.stream = sys.stderr if stream is None else stream
        self.first, self.interval, self.longest = int(first), float(interval), float(longest)
        self.clock = clock
        self.counts: dict = {}  # kind -> events so far
        self._unsaid: dict = {}  # kind -> events not yet in a line
        self._next: dict = {}  # kind -> (time of the next count line, its gap)

    def report(self, kind: str, message: str) -> None:
        """One event of `kind`; `message` says what happened (one line)."""
        n = self.counts.get(kind, 0) + 1
        self.counts[kind] = n
        if n <= self.first:
            self._write(message + (f" (further {kind} events are counted)"
                                   if n == self.first else ""))
            return
        self._unsaid[kind] = self._unsaid.get(kind, 0) + 1
        now = self.clock()
        due, gap = self._next.setdefault(kind, (now + self.interval, self.interval))
        if now >= due:
            self._write(f"{self._unsaid[kind]} more {kind} events ({n} in all)")
            self._unsaid[kind] = 0
            self._next[kind] = (now + gap, min(2 * gap, self.longest))

    def close(self) -> None:
        """One summary line per kind that had more events than it reported
        one by one."""
        for kind, n in self.counts.items():
            if n > self.first:
                self._write(f"{n} {kind} events in all")

    def _write(self, line: str) -> None:
        try:
            self.stream.write(line + "\n")
            self.stream.flush()
        except (BrokenPipeError, ValueError):  # the reader is gone: say nothing
            pass


def show_progress(progress, stream) -> bool:
    """Whether to draw a progress bar on `stream`: as `progress` says, or by
    default on a terminal and in Jupyter (its output shows ``\\r`` bars)."""
    if progress is not None:
        return bool(progress)
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty()) or "ipykernel" in sys.modules


def progress_bar(fraction: float, stream, label: str = "simulating") -> None:
    """Draw ``label [####    ]  40.0 %`` over the previous bar (``\\r``); a
    newline once `fraction` reaches 1."""
    bar = "#" * int(round(30 * min(max(fraction, 0.0), 1.0)))
    stream.write(f"\r{label} [{bar:<30}] {100 * fraction:5.1f} %")
    if fraction >= 1:
        stream.write("\n")
    stream.flush()
