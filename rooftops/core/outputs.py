"""Atomic outputs: results appear in their folder complete or not at all."""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_outdir(outdir):
    """Yield a temporary folder; on success move its files into ``outdir``.

    On an exception the temporary folder is removed and ``outdir`` untouched.
    """
    outdir = Path(outdir)
    parent = outdir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.", dir=parent))
    try:
        yield tmp
        outdir.mkdir(parents=True, exist_ok=True)
        for item in tmp.iterdir():
            os.replace(item, outdir / item.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
