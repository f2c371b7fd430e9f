"""Progress lines per stage, with their times."""

from __future__ import annotations

import sys
import time


class Progress:
    """Prints one line per stage with its time (to stderr); ``quiet`` silences it."""

    def __init__(self, quiet: bool = False, stream=None):
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.timings: dict[str, float] = {}
        self._t = None
        self._name = None

    def stage(self, name: str):
        self.done()
        self._name, self._t = name, time.perf_counter()
        if not self.quiet:
            print(f"[rooftops] {name} ...", end="", file=self.stream, flush=True)

    def fail(self):
        """End an open stage line (before an error message)."""
        if self._name is not None and not self.quiet:
            print(" failed", file=self.stream, flush=True)
        self._name = None

    def done(self, note: str = ""):
        if self._name is None:
            return
        dt = time.perf_counter() - self._t
        self.timings[self._name] = round(dt, 4)
        if not self.quiet:
            print(f" {dt:.2f} s{(' ' + note) if note else ''}", file=self.stream, flush=True)
        self._name = None
