import numpy as np

from rooftops.core.mesh import Mesh
from rooftops.core.topology import face_normals
from rooftops.segment.s3_sharp import (
    enrich,
    enriched_mesh,
    sharp_features,
    undo_enrichment,
)


def box():
    import trimesh

    m = trimesh.creation.box()
    return np.asarray(m.vertices, float), np.asarray(m.faces)


def test_cube_edges_are_sharp_diagonals_are_not():
    v, f = box()
    n, _ = face_normals(v, f)
    s = sharp_features(Mesh(v, f), normals=n, angle_deg=25)
    assert s.edge.sum() == 12  # the cube's edges, not the 6 face diagonals
    assert s.vertex.all()


def test_boundary_edges_are_sharp():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    n, _ = face_normals(v, f)
    s = sharp_features(Mesh(v, f), normals=n)
    assert s.edge.sum() == 4 and s.vertex.all()


def test_enrichment_splits_all_sharp_triangles_and_undo_restores_faces():
    v, f = box()
    enr, normals, sharp = enriched_mesh(Mesh(v, f))
    areas = enr.face_areas
    assert enr.n_added == 12  # every cube triangle has three sharp corners
    assert len(enr.faces) == 36
    assert not sharp.vertex[len(v):].any()  # the centroids are not sharp
    # area-majority vote back to the input faces
    labels = enr.parent.copy()  # every sub-triangle labelled by its parent
    out = undo_enrichment(labels, areas, enr.parent, len(f))
    assert np.array_equal(out, np.arange(12))


def test_undo_takes_the_label_with_most_area():
    parent = np.array([0, 1, 0, 0])
    labels = np.array([5, 7, 6, 6])
    areas = np.array([3.0, 1.0, 1.0, 1.5])
    assert undo_enrichment(labels, areas, parent, 2).tolist() == [5, 7]
    areas = np.array([1.0, 1.0, 1.0, 1.5])
    assert undo_enrichment(labels, areas, parent, 2).tolist() == [6, 7]


def test_enrich_nothing_to_do():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0], [0.5, 0.5, 0]])
    f = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    e = enrich(Mesh(v, f), np.array([True, True, True, True, False]))
    assert e.n_added == 0 and len(e.faces) == 4
