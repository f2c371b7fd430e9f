"""The same buildings at other densities and noise levels give the same roof planes (issue 15).

Every archetype is meshed unevenly at four boundary spacings (median edges of about
9-13 cm with 2 cm of Gaussian vertex noise, 20-27 cm with 1 and 3 cm, 29-37 cm with 1, 2
and 3 cm, 40-55 cm with 1 and 3 cm), and evenly at the issue's 40 cm with 1, 2 and 3 cm,
segmented with the defaults and scored per plane.  (The uneven meshing gives a polygon up
to 1.6x the spacing's edges: the dormer slopes of the 40-55 cm row are meshed at about
1 m.)  The thresholds come from
what the mesh shows (its median edge, the noise measured on it), so no setting is tuned
per density.  The whole grid (edges of 5-7 cm too, 300k-700k faces, and every noise of
1, 2, 3 cm) is ``benchmarks/density_grid.py``; real buildings at 10 and 25 cm are
``benchmarks/real_roofs.py``.

Known limits, strict xfails (they fail today and must be looked at when they pass):
the dormer's 2.8 m² slopes at 52 cm median edges (their own edges about 1 m; the
issue asks for 40 cm) are 5-9 triangles each.  Under the 20 edge² (5.3 m²) of the area rule, they pass it as
well-determined planes (RoofConfig.small_plane_normal_error_deg): at 1 cm noise three of
them do (5 / 6 planes, 2 / 6 before the rule and the release rule's mode start); the
fourth is 5 triangles; at 3 cm noise the growing finds three of them whole, but the
merging keeps one (the others, 7-9 faces with a face of their cheek, are no
well-determined planes) and no 9 noisy triangles determine a normal to 3° in the roof
rules (2 / 6).  (At 37 cm edges the dormer got 5 / 6 at 2 cm noise and 3 / 6 at 3 cm
and evenly at 40 cm 2 / 6, 2 / 6 and 4 / 6 at 1, 2 and 3 cm,
until the merging's guard trusted well-determined small planes on their robust fits: two
slopes of one dormer, 15 and 19 faces, merged unguarded and the clean-up's width rule,
2 A / P on a zigzag border, joined them to the roof.)  (The flat roof's 0.35 m
parapet cap, one triangle wide at 27 cm edges, passed with its inner wall as a 76° plane at 3
cm noise until the width rule measured footprints: RoofConfig.min_width.)  (The
dormer slopes at 21 cm edges, 18 triangles each, were merged into the main roof by the
face-count clean-up until a well-determined small plane was let stand: MergeConfig.
small_plane_normal_error_deg.)
"""

import numpy as np
import pytest

from rooftops.config import EvaluateConfig
from rooftops.core.topology import face_normals
from rooftops.evaluate.metrics import plane_scores
from rooftops.segment.pipeline import segment_mesh
from rooftops.synth.buildings import ARCHETYPES, building_polygons
from rooftops.synth.polymesh import mesh_polygons

UNEVEN = [(0.28, 0.02), (0.6, 0.01), (0.6, 0.03), (0.8, 0.01), (0.8, 0.02), (0.8, 0.03), (1.15, 0.01),
          (1.15, 0.03)]  # (boundary spacing m, noise m)
EVEN = [(0.5, 0.01), (0.5, 0.02), (0.5, 0.03)]  # every polygon at the spacing: median edges of 40 cm
KNOWN = {("dormer", 1.15, 0.01): "a dormer slope of 5 triangles, under the 6 of a plane fit (5 / 6)",
         ("dormer", 1.15, 0.03): "9 triangles at 3 cm noise: the slopes' normal errors exceed 3° (2 / 6)"}


def _cases():
    for a in ARCHETYPES:
        for settings, uneven in ((UNEVEN, True), (EVEN, False)):
            for spacing, noise in settings:
                reason = KNOWN.get((a, spacing, noise)) if uneven else None
                marks = [pytest.mark.xfail(reason=reason, strict=True)] if reason else []
                yield pytest.param(a, spacing, noise, uneven, marks=marks,
                                   id=f"{a}-{spacing}-{noise}" + ("" if uneven else "-even"))


@pytest.mark.parametrize("archetype, spacing, noise, uneven", list(_cases()))
def test_same_planes_at_every_density(archetype, spacing, noise, uneven):
    polys, n_planes, _ = building_polygons(archetype, margin=3.0)
    v, f, face_poly = mesh_polygons(polys, spacing, seed=0, uneven=uneven)
    plane = np.array([p.plane for p in polys])[face_poly]
    noisy = v + np.random.default_rng(1).normal(scale=noise, size=v.shape)
    seg = segment_mesh(noisy, f)
    _, area = face_normals(v, f)
    ev = EvaluateConfig()
    s = plane_scores(plane, seg.roof_plane, area, overlap=ev.overlap, relation=ev.relation,
                     large_plane_area=ev.large_plane_area)
    assert s["n_truth"] == n_planes
    assert s["tp"] == s["n_pred"] == n_planes, (seg.params["resolved"]["median_edge_length"], s["relations"])
