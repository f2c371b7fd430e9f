"""Planarity guard on or off: scores on the test building meshes (clean and noisy).

For each setting prints, per archetype, the segments lying mostly on roof planes
against the true count, and the smallest share of a true plane in its best
segment.  The default (config.MergeConfig.guard) is the better one.  Not a test.

    .venv/bin/python benchmarks/guard_choice.py
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rooftops.config import load_config  # noqa: E402
from rooftops.segment.pipeline import segment_mesh  # noqa: E402
from rooftops.synth.buildings import ARCHETYPES  # noqa: E402
from tests.conftest import NOISE, building, plane_scores  # noqa: E402

for guard in ("true", "false"):
    exact = 0
    for noise in (0.0, NOISE):
        for a in ARCHETYPES:
            b = building(a, noise)
            seg = segment_mesh(b.vertices, b.faces, load_config(overrides=[f"merge.guard={guard}"]))
            on, cover = plane_scores(b, seg.segment, building(a).vertices)
            exact += on == b.n_planes
            print(f"guard={guard:5s} noise={noise:.3f} {a:12s} planes {b.n_planes} found {on:2d} min cover {cover.min():.3f}", flush=True)
    print(f"guard={guard}: exact counts {exact}/{2 * len(ARCHETYPES)}\n", flush=True)
