import numpy as np
import pytest

from rooftops.core.mesh import MeshError, unique_rows
from rooftops.segment.pipeline import segment_mesh
from rooftops.segment.s1_intake import intake

from .conftest import building


def test_merges_duplicate_vertices_and_maps_dropped_faces():
    # two triangles sharing an edge, written with duplicated vertices, plus a
    # duplicate face and a zero-area face
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0]], float)
    f = np.array([[0, 1, 2], [0, 4, 5], [0, 1, 2], [0, 6, 2]])  # face 3 is degenerate (collinear)
    t = intake(v, f)
    assert len(t.mesh.vertices) == 4  # the degenerate face's own vertex goes too
    assert len(t.mesh.faces) == 2
    assert t.stats["dropped_duplicate_faces"] == 1 and t.stats["dropped_degenerate_faces"] == 1
    assert t.input_to_kept.tolist()[:3] == [0, 1, 0]
    assert 0 <= t.input_to_kept[3] < 2


def test_local_origin_keeps_georeferenced_meshes_exact():
    b = building("gable")
    shift = np.array([155_000.0, 463_000.0, 12.0])  # Dutch RD coordinates
    a = segment_mesh(b.vertices, b.faces)
    c = segment_mesh(b.vertices + shift, b.faces)
    assert np.array_equal(a.segment, c.segment)
    # planes are reported in world coordinates
    n = np.array(c.segments[0]["plane"]["normal"])
    d = c.segments[0]["plane"]["offset"]
    face = np.flatnonzero(c.segment == 0)[0]
    assert abs(n @ (b.vertices[b.faces[face, 0]] + shift) - d) < 1e-6


def test_y_up_input_gives_the_same_segments():
    b = building("hip")
    y_up = b.vertices[:, [0, 2, 1]] * np.array([1, 1, -1])  # z-up -> y-up
    from rooftops.config import SegmentConfig

    a = segment_mesh(b.vertices, b.faces)
    c = segment_mesh(y_up, b.faces, SegmentConfig(up="y"))
    assert np.array_equal(a.segment, c.segment)
    assert np.array_equal(a.roof_plane, c.roof_plane)


@pytest.mark.parametrize(
    "vertices, faces, message",
    [
        (np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]), np.array([[0, 1, 2]]), "NaN"),
        (np.zeros((3, 3)), np.zeros((0, 3), int), "no triangle faces"),
        (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]]), "1 triangle"),
        (np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]), np.array([[0, 1, 2]]), "degenerate"),
        (np.zeros((3, 3)), np.array([[0, 1, 5]]), "do not exist"),
    ],
)
def test_bad_meshes_are_rejected_with_a_clear_message(vertices, faces, message):
    with pytest.raises(MeshError, match=message):
        intake(vertices, faces, name="x.ply")


def test_unique_rows_matches_numpy():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 4, size=(500, 3))
    first, inv = unique_rows(a)
    u, inv2 = np.unique(a, axis=0, return_inverse=True)
    assert np.array_equal(a[first], u)
    assert np.array_equal(inv, inv2.reshape(-1))


def test_forget_drops_cached_data_and_recomputes_it():
    from rooftops.core.mesh import Mesh

    b = building("gable")
    mesh = Mesh(b.vertices, b.faces)
    first = mesh.vertex_face_matrix
    mesh.forget("vertex_face_matrix", "edge_lengths")  # one never computed: no error
    assert "vertex_face_matrix" not in mesh.__dict__
    assert (mesh.vertex_face_matrix != first).nnz == 0
    with pytest.raises(AttributeError, match="not cached derived data"):
        mesh.forget("vertices")


@pytest.mark.parametrize("n", [1, 2, 3, 10, 11, 1000, 1001])
def test_median_is_numpys(n):
    from rooftops.core.mesh import median

    rng = np.random.default_rng(n)
    for x in (rng.normal(size=n) ** 2, rng.integers(0, 4, size=n) * 0.1):
        zero = n - np.count_nonzero(x)
        if zero < n:
            assert median(x, skip=zero) == np.median(x[x > 0])
        assert median(x) == np.median(x)
        y = x.copy()
        assert median(y, overwrite=True) == np.median(x) and np.array_equal(np.sort(y), np.sort(x))
    with pytest.raises(ValueError, match="no values left"):
        median(np.zeros(3), skip=3)
