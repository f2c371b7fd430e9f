"""Running the photogrammetry stages: timing, peak memory, resumable outputs.

Each stage writes its outputs into a temporary folder inside RUN_DIR that is
renamed into place when the stage succeeds (``RUN_DIR/<stage>/``), with a
``stage.json`` holding its statistics; a later run reuses a finished stage
whose ``stage.json`` names the same inputs, so the workflow can resume.
"""

from __future__ import annotations

import json
import shutil
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

#: seconds between memory samples of a running stage
MEMORY_SAMPLE_S = 0.1


def rss_bytes() -> int:
    """Resident set size of this process (bytes), from /proc (0 where unavailable)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


class PeakMemory:
    """Samples the process's RSS in a thread while active; ``.peak`` in bytes."""

    def __init__(self):
        self.peak = rss_bytes()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.wait(MEMORY_SAMPLE_S):
            self.peak = max(self.peak, rss_bytes())

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, rss_bytes())


class StageRunner:
    """Runs named stages inside RUN_DIR, recording seconds and peak memory of each."""

    def __init__(self, run_dir, quiet: bool = False):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.quiet = quiet
        self.records: dict[str, dict] = {}

    def log(self, msg: str) -> None:
        if not self.quiet:
            print(f"[rooftops reconstruct] {msg}", file=sys.stderr, flush=True)

    def done(self, stage: str, key: dict) -> dict | None:
        """The record of a finished stage run with the same ``key``, else None."""
        path = self.run_dir / stage / "stage.json"
        if not path.exists():
            return None
        try:
            record = json.loads(path.read_text())
        except json.JSONDecodeError:
            return None
        if record.get("key") != key:
            return None
        # a stage whose outputs were deleted since (e.g. a workflow removing a stale mesh) runs again
        if not all((self.run_dir / stage / f).exists() for f in record.get("files", [])):
            return None
        return record

    @contextmanager
    def stage(self, stage: str, key: dict):
        """Yield a temporary folder for the stage's outputs; on success it becomes RUN_DIR/<stage>.

        The yielded dict ``stats`` is filled by the caller and saved in stage.json.
        """
        from rooftops.core.outputs import ALL, atomic_output

        for old in self.run_dir.glob(f".{stage}.tmp*"):  # of a run killed by SIGKILL
            shutil.rmtree(old, ignore_errors=True)
        stats: dict = {}
        self.log(f"{stage} ...")
        t0 = time.perf_counter()
        with atomic_output(self.run_dir / stage, own=ALL) as tmp:  # the stage's folder is replaced as a whole
            try:
                with PeakMemory() as mem:
                    yield tmp, stats
            except BaseException:
                self.log(f"{stage} failed after {time.perf_counter() - t0:.1f} s")
                raise
            files = sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.is_file())
            record = {"key": key, "seconds": round(time.perf_counter() - t0, 3), "peak_rss_gib": round(mem.peak / 2**30, 3),
                      "files": files, "stats": stats}
            (tmp / "stage.json").write_text(json.dumps(record, indent=1))
        self.records[stage] = record
        self.log(f"{stage} done in {record['seconds']:.1f} s (peak {record['peak_rss_gib']:.2f} GiB)")
