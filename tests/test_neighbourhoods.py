"""The compiled walk of the geodesic neighbourhoods (rooftops.core.geodesic) against a plain per-vertex walk."""

from collections import deque

import numpy as np
import pytest

from rooftops.core.geodesic import GeodesicBalls
from rooftops.core.mesh import Mesh
from rooftops.core.topology import vertex_adjacency


def reference_walk(mesh, starts, steps, radius):
    """Row by row: breadth-first from each start, at most ``steps`` edges, through
    vertices u with ``|x_u - x_start|² <= radius²``."""
    v = mesh.vertices
    adj = vertex_adjacency(mesh.topology.edges, len(v)).tocsr()
    rows = []
    for s in starts:
        depth = {int(s): 0}
        queue = deque([int(s)])
        while queue:
            a = queue.popleft()
            if depth[a] == steps:
                continue
            for b in adj.indices[adj.indptr[a]:adj.indptr[a + 1]]:
                d = v[b] - v[s]
                if int(b) not in depth and not (d @ d > radius * radius):
                    depth[int(b)] = depth[a] + 1
                    queue.append(int(b))
        rows.append(sorted(depth))
    return rows


def grid(nx=30, ny=20, seed=0, noise=0.3):
    x, y = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float), indexing="ij")
    rng = np.random.default_rng(seed)
    v = np.c_[x.ravel(), y.ravel(), noise * rng.standard_normal(nx * ny)]
    i = np.arange(nx - 1)[:, None] * ny + np.arange(ny - 1)
    i = i.ravel()
    f = np.r_[np.c_[i, i + ny, i + 1], np.c_[i + 1, i + ny, i + ny + 1]]
    # a second sheet folded over the first: the balls near the fold catch it
    v2 = v.copy()
    v2[:, 2] += 1.5
    return np.r_[v, v2], np.r_[f, f[:, ::-1] + nx * ny]


def fan(k=40):
    """A vertex of k neighbours among vertices of 3: wider than the neighbour table."""
    t = np.linspace(0, 2 * np.pi, k, endpoint=False)
    v = np.r_[[[0.0, 0.0, 0.0]], np.c_[np.cos(t), np.sin(t), np.zeros(k)]]
    f = np.c_[np.zeros(k, dtype=int), 1 + np.arange(k), 1 + (np.arange(k) + 1) % k]
    return v, f


def reference_balls(mesh, starts, steps, radius, sheet):
    """The Euclidean ball (KD-tree) of each start, or its walk where the ball holds a vertex
    whose ``sheet`` normal points away from the start's."""
    from scipy.spatial import cKDTree

    tree = cKDTree(mesh.vertices)
    walked = reference_walk(mesh, starts, steps, radius)
    rows = []
    for s, walk in zip(starts, walked):
        ball = sorted(tree.query_ball_point(mesh.vertices[s], radius))
        rows.append(walk if (sheet[ball] @ sheet[s] < 0).any() else ball)
    return rows


def check(mesh, starts, steps, radius, sheet=None):
    adj = vertex_adjacency(mesh.topology.edges, len(mesh.vertices))
    balls = GeodesicBalls(mesh.vertices, mesh.topology.edges, radius, steps=steps, sheet=sheet)
    got = balls.members(starts)
    assert got.shape == (len(starts), len(mesh.vertices))
    assert np.all(got.data == 1.0) and got.data.dtype == np.float32
    want = reference_walk(mesh, starts, steps, radius) if sheet is None else \
        reference_balls(mesh, starts, steps, radius, sheet)
    for r, row in enumerate(want):
        assert got.indices[got.indptr[r]:got.indptr[r + 1]].tolist() == row
    # the sums and counts are those of the members
    values = np.random.default_rng(0).random((len(mesh.vertices), 4))
    sums, count = balls.sums(starts, values)
    assert np.allclose(sums, got @ values) and np.array_equal(count, np.diff(got.indptr))
    # with the ring: the ball and the start's 1-ring, however far its vertices lie
    ringed_balls = GeodesicBalls(mesh.vertices, mesh.topology.edges, radius, steps=steps, ring=True, sheet=sheet)
    ringed = ringed_balls.members(starts)
    union = (got + adj.tocsr()[starts].astype(np.float32)).tocsr()
    union.data[:] = 1.0
    assert abs(ringed - union).nnz == 0
    held = ringed_balls.cover(starts)
    assert np.array_equal(held, np.bincount(ringed.indices, minlength=len(mesh.vertices)) > 0)


@pytest.mark.parametrize("radius", [1.2, 2.5, 4.0])
def test_walk_matches_reference(radius):
    v, f = grid()
    mesh = Mesh(v, f, scale=1.0)
    starts = np.arange(0, len(v), 7)
    check(mesh, starts, 64, radius)
    check(mesh, starts, 2, radius)  # the step limit
    # the Euclidean ball where it holds one sheet, the walk where it catches the folded one
    sheet = mesh.vertex_face_matrix @ mesh.face_normals
    check(mesh, starts, 64, radius, sheet)
    check(mesh, starts, 2, radius, sheet)



def test_walk_of_many_starts_in_parallel_chunks():
    v, f = grid(nx=100, ny=50)  # 10,000 vertices: several chunks of starts on each thread
    mesh = Mesh(v, f, scale=1.0)
    check(mesh, np.arange(len(v))[::-1], 64, 2.5)
    check(mesh, np.arange(len(v))[::-1], 64, 2.5, mesh.vertex_face_matrix @ mesh.face_normals)


def test_walk_high_degree():
    v, f = fan()
    mesh = Mesh(v, f, scale=1.0)
    check(mesh, np.arange(len(v)), 64, 1.5)
    check(mesh, np.arange(len(v)), 64, 0.5)  # only the centre and itself
    check(mesh, np.array([3]), 1, 5.0)


def test_best_plane_is_the_first_least_cost_ball():
    """Each vertex takes, of the balls that hold it, the one of the least residual plus
    squared distance to its plane; ties go to the first ball; -1 where none holds it."""
    v, f = grid(noise=0.0)
    mesh = Mesh(v, f, scale=1.0)
    balls = GeodesicBalls(v, mesh.topology.edges, 2.5)
    starts = np.arange(0, len(v) // 2, 37)  # the lower sheet only: the upper is held by none
    rng = np.random.default_rng(1)
    mu, normal = rng.normal(size=(len(starts), 3)), rng.normal(size=(len(starts), 3))
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    residual = np.round(rng.random(len(starts)), 1)  # ties
    got = balls.best(starts, v, mu, normal, residual)
    w = balls.members(starts).T.tocsr()
    for u in range(len(v)):
        balls = w.indices[w.indptr[u]:w.indptr[u + 1]]
        if not len(balls):
            assert got[u] == -1
            continue
        cost = residual[balls] + np.einsum("ij,ij->i", v[u] - mu[balls], normal[balls]) ** 2
        assert got[u] == balls[np.flatnonzero(cost == cost.min())[0]]
