import numpy as np
import pytest

from rooftops.core.mesh import Mesh
from rooftops.core.topology import dihedral_angles, face_normals, topology


def roof():
    """A ridge along x: two faces per slope, convex at the ridge."""
    v = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 1], [0, 1, 1], [0, 2, 0], [2, 2, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3], [3, 2, 5], [3, 5, 4]])
    return v, f


def test_edges_neighbours_and_boundary():
    v, f = roof()
    t = topology(f)
    assert len(t.edges) == 9
    assert (t.edge_count == 2).sum() == 3 and (t.edge_count == 1).sum() == 6
    # every manifold edge is seen from both faces
    for face in range(4):
        for k in range(3):
            g = t.neighbour[face, k]
            if g >= 0:
                assert face in t.neighbour[g]


def test_non_manifold_edge_is_not_a_neighbour():
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    t = topology(f)
    assert (t.edge_count == 3).sum() == 1
    assert (t.neighbour == -1).sum() == 9


def test_dihedral_sign_convex_ridge_and_concave_valley():
    v, f = roof()
    n, _ = face_normals(v, f)
    t = topology(f)
    beta = dihedral_angles(n, v, f, t)
    ridge = np.flatnonzero((t.edges == [2, 3]).all(axis=1) | (t.edges == [3, 2]).all(axis=1))
    assert np.isclose(beta[ridge], np.pi / 2)
    v2 = v.copy()
    v2[[2, 3], 2] = -1  # now a valley
    n2, _ = face_normals(v2, f)
    assert np.isclose(dihedral_angles(n2, v2, f, t)[ridge], -np.pi / 2)
    # coplanar edges bend by 0
    assert np.allclose(beta[t.manifold & (np.abs(beta) < 1)], 0, atol=1e-6)


def test_face_normals_are_numpys_cross_products():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(60, 3))
    f = rng.permutation(60).reshape(20, 3)
    normals, areas = face_normals(v, f)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.allclose(normals * (2 * areas)[:, None], cross)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)


def test_index_arrays_are_int32_and_index_like_int64():
    """The topology is kept while a mesh lives: its index arrays are int32 where they fit."""
    v, f = roof()
    t = topology(f)
    for name in ("edges", "face_edges", "edge_count", "edge_faces", "neighbour"):
        assert getattr(t, name).dtype == np.int32, name
    # gathers through them give the faces and edges the geometry expects
    assert np.array_equal(f[t.edge_faces[t.edge_count == 2]].shape, (3, 2, 3))
    assert set(map(tuple, t.edges[t.face_edges[0]].tolist())) == {(0, 1), (1, 2), (0, 2)}


@pytest.mark.parametrize("share", [0.0, 0.3, 1.0])
def test_split_topology_is_the_topology_of_the_split_faces(share):
    from rooftops.core.topology import split_topology
    from rooftops.segment.s3_sharp import enrich
    from rooftops.synth.buildings import building_mesh

    b = building_mesh("dormer", target_faces=6000, seed=0)
    mesh = Mesh(b.vertices, b.faces)
    sharp = np.random.default_rng(1).random(len(mesh.vertices)) < share ** (1 / 3)
    split = np.flatnonzero(sharp[mesh.faces].all(axis=1))
    faces = enrich(mesh, sharp).faces
    want = topology(faces)
    got = split_topology(mesh.topology, mesh.faces, split, len(mesh.vertices))
    for name in ("edges", "face_edges", "edge_count", "edge_faces", "neighbour"):
        assert np.array_equal(getattr(got, name), getattr(want, name)), name
        assert getattr(got, name).dtype == getattr(want, name).dtype, name


def test_edge_cosines_are_those_of_the_two_face_normals():
    from rooftops.core.topology import edge_cosines
    from rooftops.synth.buildings import building_mesh

    b = building_mesh("gable", target_faces=3000, seed=0)
    mesh = Mesh(b.vertices, b.faces)
    topo, normals = mesh.topology, mesh.face_normals
    cos = edge_cosines(normals, topo)
    ef = topo.edge_faces[topo.manifold]
    assert np.array_equal(cos[topo.manifold], np.einsum("ij,ij->i", normals[ef[:, 0]], normals[ef[:, 1]]))
    assert np.isnan(cos[~topo.manifold]).all()
