"""The vectorised mesh walk of the geodesic neighbourhoods against a plain per-vertex walk."""

from collections import deque

import numpy as np
import pytest

from rooftops.core.mesh import Mesh
from rooftops.core.topology import vertex_adjacency
from rooftops.segment import s4_curvature
from rooftops.segment.s4_curvature import _walk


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


def check(mesh, starts, steps, radius):
    got = _walk(mesh, starts, steps, radius)
    assert got.shape == (len(starts), len(mesh.vertices))
    assert np.all(got.data == 1.0) and got.data.dtype == np.float32
    want = reference_walk(mesh, starts, steps, radius)
    for r, row in enumerate(want):
        assert got.indices[got.indptr[r]:got.indptr[r + 1]].tolist() == row


@pytest.mark.parametrize("radius", [1.2, 2.5, 4.0])
@pytest.mark.parametrize("block", [1, 50, 1 << 24])
def test_walk_matches_reference(monkeypatch, radius, block):
    monkeypatch.setattr(s4_curvature, "WALK_BLOCK", block)
    v, f = grid()
    mesh = Mesh(v, f, scale=1.0)
    starts = np.arange(0, len(v), 7)
    check(mesh, starts, 64, radius)
    check(mesh, starts, 2, radius)  # the step limit


def test_walk_high_degree():
    v, f = fan()
    mesh = Mesh(v, f, scale=1.0)
    check(mesh, np.arange(len(v)), 64, 1.5)
    check(mesh, np.arange(len(v)), 64, 0.5)  # only the centre and itself
    check(mesh, np.array([3]), 1, 5.0)
