"""Progress lines per stage, with their times."""

from __future__ import annotations

import sys
import time


def eta_line(done: int, total: int, started: float, what: str = "") -> str:
    """``"i/n what, elapsed s, ETA s"`` of ``done`` of ``total`` items begun at
    ``started`` (``time.perf_counter()``); the ETA assumes the rate so far."""
    elapsed = time.perf_counter() - started
    eta = f"{elapsed / done * (total - done):.0f} s" if done else "–"
    return f"{done}/{total}{(' ' + what) if what else ''}, {elapsed:.0f} s, ETA {eta}"


class Progress:
    """Prints one line per stage with its time (to stderr); ``quiet`` silences it.

    Inside a stage, :meth:`note` prints progress lines (e.g. :func:`eta_line`);
    the stage's time then follows on a line of its own.
    """

    def __init__(self, quiet: bool = False, stream=None):
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.timings: dict[str, float] = {}
        self._t = None
        self._name = None
        self._open = False  # the stage's "name ..." line awaits its time

    def stage(self, name: str):
        self.done()
        self._name, self._t = name, time.perf_counter()
        if not self.quiet:
            print(f"[rooftops] {name} ...", end="", file=self.stream, flush=True)
            self._open = True

    def note(self, message: str):
        """A progress line inside the current stage."""
        if self.quiet:
            return
        if self._open:
            print(file=self.stream)
            self._open = False
        print(f"[rooftops]   {self._name + ': ' if self._name else ''}{message}", file=self.stream, flush=True)

    def fail(self):
        """End an open stage line (before an error message)."""
        if self._name is not None and not self.quiet:
            print(" failed" if self._open else f"[rooftops] {self._name} failed", file=self.stream, flush=True)
        self._name, self._open = None, False

    def done(self, note: str = ""):
        if self._name is None:
            return
        dt = time.perf_counter() - self._t
        self.timings[self._name] = round(dt, 4)
        if not self.quiet:
            head = "" if self._open else f"[rooftops] {self._name} done in"
            print(f"{head} {dt:.2f} s{(' ' + note) if note else ''}", file=self.stream, flush=True)
        self._name, self._open = None, False
