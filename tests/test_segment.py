"""Segmentation of building meshes with exact per-face plane labels (ISSUE: >= 50,000 faces,
densely and unevenly triangulated), clean and with Gaussian vertex noise of 0.5 % of the
building size."""

import numpy as np
import pytest

from rooftops.config import SegmentConfig
from rooftops.segment.pipeline import segment_mesh
from rooftops.synth.buildings import ARCHETYPES

from .conftest import NOISE, building, plane_scores, segmented


@pytest.mark.parametrize("archetype", ARCHETYPES)
def test_clean_buildings(archetype):
    b = building(archetype)
    assert len(b.faces) >= 50_000
    seg = segmented(archetype)
    on_roof, cover = plane_scores(b, seg.segment)
    assert on_roof == b.n_planes
    assert cover.min() >= 0.95
    # the roof rules (ALGORITHM.md §6, rooftops.roofs) find exactly the true planes
    assert int(seg.roof_plane.max()) + 1 == b.n_planes


# Where the noisy case does not reach the bar yet (see README, "Known limits"):
# one of the dormers' small planes (2.8 m², a few triangles wide at this noise) is lost.
NOISY_SHORT = {"dormer"}


@pytest.mark.parametrize(
    "archetype",
    [pytest.param(a, marks=pytest.mark.xfail(reason="noisy dormer below the bar", strict=True)) if a in NOISY_SHORT else a for a in ARCHETYPES],
)
def test_noisy_buildings(archetype):
    b = building(archetype, NOISE)
    seg = segmented(archetype, NOISE)
    on_roof, cover = plane_scores(b, seg.segment, building(archetype).vertices)
    assert on_roof == b.n_planes
    # the noise moves the border faces: the worst plane's cover depends on the K-means
    # sample (noisy mansard, SegmentConfig seeds 0-11: 0.934-0.950, mean 0.946, and the
    # same before the intake's renumbering: 0.934-0.950, mean 0.946)
    assert cover.min() >= 0.93


def test_deterministic():
    b = building("dormer")
    a = segment_mesh(b.vertices, b.faces, SegmentConfig(seed=5))
    c = segment_mesh(b.vertices, b.faces, SegmentConfig(seed=5))
    assert np.array_equal(a.segment, c.segment) and np.array_equal(a.roof_plane, c.roof_plane)


def test_outputs_follow_the_input_faces():
    b = building("gable")
    # append a duplicate and a degenerate face: outputs keep one label per input face
    faces = np.concatenate([b.faces, b.faces[:1], [[0, 0, 1]]])
    seg = segment_mesh(b.vertices, faces)
    assert len(seg.segment) == len(faces)
    assert seg.segment[-2] == seg.segment[0]
    assert (seg.segment >= 0).all()
    assert sum(s["faces"] for s in seg.segments) == len(faces)


def test_the_segmentation_does_not_depend_on_the_order_of_the_input():
    """Intake renumbers the mesh along a space-filling curve, its faces by their vertices: the
    same surface given with its vertices and faces shuffled gets the same segments and roof
    planes, face for face, down to their numbers."""
    b = building("dormer", NOISE)
    rng = np.random.default_rng(3)
    vperm, fperm = rng.permutation(len(b.vertices)), rng.permutation(len(b.faces))
    rank = np.empty_like(vperm)
    rank[vperm] = np.arange(len(vperm))
    a = segment_mesh(b.vertices, b.faces)
    c = segment_mesh(b.vertices[vperm], rank[b.faces][fperm])
    assert np.array_equal(a.segment[fperm], c.segment) and np.array_equal(a.roof_plane[fperm], c.roof_plane)
    assert a.segments == c.segments


def test_stage_options_are_the_config_fields_with_their_defaults():
    """Every stage takes its config section's fields as keywords, with the same defaults."""
    import inspect
    from dataclasses import fields

    from rooftops import config as c
    from rooftops.roofs.planes import find_roof_planes
    from rooftops.segment import s1_intake, s2_denoise, s3_sharp, s4_curvature, s5_classify, s6_grow, s7_merge

    stages = [
        (s1_intake.intake, c.IntakeConfig), (s2_denoise.filter_normals, c.DenoiseConfig),
        (s3_sharp.enriched_mesh, c.SharpConfig), (s4_curvature.curvature_tensor, c.CurvatureConfig),
        (s5_classify.classify_vertices, c.ClassifyConfig), (s6_grow.grow_regions, c.GrowConfig),
        (s7_merge.merge_regions, c.MergeConfig), (find_roof_planes, c.RoofConfig),
    ]
    for stage, cls in stages:
        params = inspect.signature(stage).parameters
        for f in fields(cls):
            p = params[f.name]
            assert p.kind is p.KEYWORD_ONLY and p.default == f.default, (stage.__name__, f.name)


def test_mesh_caches_derived_data_and_shares_it_with_moved_vertices():
    from rooftops.core.mesh import Mesh

    b = building("gable")
    mesh = Mesh(b.vertices, b.faces)
    assert mesh.topology is mesh.topology and mesh.face_areas is mesh.face_areas
    assert not mesh.vertices.flags.writeable and not mesh.face_normals.flags.writeable
    moved = mesh.with_vertices(mesh.vertices * 2.0)
    assert moved.topology is mesh.topology and moved.median_edge_length == mesh.median_edge_length
    assert np.allclose(moved.face_areas, 4.0 * mesh.face_areas)


def test_load_kernels_starts_the_thread_pool_in_a_fresh_process():
    import subprocess
    import sys

    # numba.threading_layer() raises until a parallel kernel has run
    code = ("import numba; from rooftops.segment.pipeline import load_kernels; t = load_kernels(); "
            "print(numba.threading_layer(), t >= 0, load_kernels() < t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    layer, ran, second_faster = out.stdout.split()
    assert layer in ("omp", "workqueue", "tbb") and ran == "True" and second_faster == "True"


def test_load_kernels_segments_the_small_gables():
    """The start-up segmentation runs every stage on the built-in gable: two roof planes."""
    from rooftops.segment.pipeline import _small_gable, load_kernels, segment_mesh

    assert load_kernels() > 0
    vertices, faces = _small_gable(0.0)
    assert faces.shape == (1058, 3)
    assert len(segment_mesh(vertices, faces).roofs.planes) == 2
