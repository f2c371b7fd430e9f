"""Output paths of every command: checked before any work, written atomically.

- :func:`check_output` runs before a command does any work: an output path
  under a file, a file where a folder is expected (or the reverse), or a
  parent that cannot be written raise :class:`OutputError` (the CLI prints one
  ``rooftops: error:`` line and exits 2) instead of a traceback minutes later.
- :func:`atomic_output` yields a temporary folder ``.NAME.tmp-XXXX`` beside
  the target folder; when the block succeeds its items replace the command's
  OWN outputs in the target: the files of :data:`OUTPUTS` of the command (an
  earlier result, including outputs it no longer writes) and those of the
  commands whose results depend on it (:data:`STALE`: ``evaluation.*`` of a
  segment OUTDIR).  Other files in the folder (the user's) are never touched.
  On an exception (``KeyboardInterrupt`` included: the CLI turns SIGTERM into
  one) the temporary folder is removed and the target left as it was.
- :func:`atomic_file` is the same for one file (``.NAME.tmp-XXXX.SUFFIX``).
"""

from __future__ import annotations

import fnmatch
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

#: the outputs each command writes into its folder (glob patterns of names);
#: an earlier run's outputs matching them are replaced or removed
OUTPUTS: dict[str, tuple[str, ...]] = {
    "segment": ("segments.ply", "segments.json", "roofs.json", "roofs.city.json", "roofs.geojson",
                "segments.png", "roofs.png"),
    "join": ("segments.ply", "segments.json", "roofs.json", "buildings.json", "roofs.city.json", "roofs.geojson",
             "roofs_local.geojson", "segments.png", "roofs.png"),
    "evaluate": ("evaluation.json", "evaluation.md", "evaluation.png", "evaluation.html"),
    "summary": ("summary.json", "accuracy.md", "accuracy.html", "accuracy.png", "time_per_stage.png"),
    "tiles": ("tiles.json", "tiles.png", "b[0-9][0-9][0-9]*.ply"),
    "synth": ("images", "gt", "manual_counts.csv", "contact.jpg", "dataset.json"),
}

#: commands whose outputs in the same folder are stale once this command writes a new result
STALE: dict[str, tuple[str, ...]] = {"segment": ("evaluate",), "join": ("evaluate",)}

#: matches every name: the target folder is the command's own as a whole (a reconstruction stage)
ALL = ("*",)


#: the process's umask: temporary items get the modes plain ones would (mkdtemp/mkstemp make them private)
_UMASK = os.umask(0o022)
os.umask(_UMASK)


class OutputError(ValueError):
    """An output path that cannot be written; the message names it."""


def tmp_prefix(target) -> str:
    """Name prefix of the temporary items beside ``target``: ``.NAME.tmp-``."""
    return f".{Path(target).name}.tmp-"


def check_output(path, kind: str = "dir") -> Path:
    """Refuse an output path that cannot be written, before any work is done.

    ``kind`` is ``"dir"`` (an output folder, created when missing) or ``"file"``.
    """
    if kind not in ("dir", "file"):
        raise ValueError(f"kind {kind!r}: expected 'dir' or 'file'")
    path = Path(path)
    if path.exists() or path.is_symlink():
        if kind == "dir" and not path.is_dir():
            raise OutputError(f"{path}: exists and is not a folder (an output folder is expected)")
        if kind == "file" and path.is_dir():
            raise OutputError(f"{path}: is a folder (an output file is expected)")
    # the first existing folder above: created folders and the temporary outputs go there
    parent = path.absolute().parent
    while not parent.exists() and not parent.is_symlink():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: cannot write into {parent} (permission denied)")
    if kind == "dir" and path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: cannot write into this folder (permission denied)")
    if kind == "file" and path.is_file() and not os.access(path.parent, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: cannot replace it (permission denied)")
    return path


@contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM while the outputs are moved in (delivered right after)."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def own_patterns(command: str | None) -> tuple[str, ...]:
    """Name patterns of ``command``'s own outputs (and of the outputs its new result makes stale)."""
    if command is None:
        return ()
    if command not in OUTPUTS:
        raise KeyError(f"{command!r}: not a command of rooftops.core.outputs.OUTPUTS")
    return OUTPUTS[command] + tuple(p for c in STALE.get(command, ()) for p in OUTPUTS[c])


@contextmanager
def atomic_output(target, command: str | None = None, own=()):
    """Yield a temporary folder; on success its items replace the command's outputs in ``target``.

    ``command`` names the entry of :data:`OUTPUTS` (and :data:`STALE`) whose
    earlier outputs in ``target`` are removed; ``own`` adds name patterns
    (:data:`ALL`: the folder is the command's as a whole).  Items written into
    the temporary folder always replace those of the same name.  On an
    exception nothing in ``target`` changes and the temporary folder is removed.
    """
    target = Path(target)
    patterns = own_patterns(command) + tuple(own)
    if target.exists() and not target.is_dir():
        raise OutputError(f"{target}: exists and is not a folder (an output folder is expected)")
    parent = target.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=tmp_prefix(target), dir=parent))
    os.chmod(tmp, 0o777 & ~_UMASK)
    trash = None
    try:
        yield tmp
        with _signals_held():
            new = {p.name for p in tmp.iterdir()}
            if patterns == ALL and not target.exists():
                os.replace(tmp, target)
                return
            target.mkdir(parents=True, exist_ok=True)
            trash = Path(tempfile.mkdtemp(prefix=tmp_prefix(target), dir=parent))
            for item in list(target.iterdir()):
                name = item.name
                replaced_by_new = name in new and (item.is_dir() and not item.is_symlink() or (tmp / name).is_dir())
                stale = name not in new and any(fnmatch.fnmatchcase(name, p) for p in patterns)
                if replaced_by_new or stale:
                    os.replace(item, trash / name)  # out of the way first: a folder cannot be replaced in place
            for name in sorted(new):
                os.replace(tmp / name, target / name)  # a file replaces its namesake in one step
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if trash is not None:
            shutil.rmtree(trash, ignore_errors=True)


@contextmanager
def atomic_file(path):
    """Yield a temporary path beside ``path`` (same suffix); on success it replaces ``path``."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder (an output file is expected)")
    path.absolute().parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=tmp_prefix(path), suffix=path.suffix, dir=path.absolute().parent)
    os.close(fd)
    tmp = Path(name)
    os.chmod(tmp, 0o666 & ~_UMASK)
    try:
        yield tmp
        with _signals_held():
            os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
