"""Region growing: the seed cases and the growth rule of ALGORITHM.md §4."""

from collections import deque

import numpy as np

from rooftops.core.mesh import Mesh
from rooftops.core.topology import face_normals, topology
from rooftops.segment.s6_grow import grow_regions, opposite_vertices, seed_values


def test_seed_cases():
    faces = np.array([[0, 1, 2], [3, 4, 0], [3, 0, 5], [6, 1, 7], [3, 4, 8]])
    cluster = np.array([2, 2, 2, -1, -1, 2, 1, 3, 5])
    # (a) all in cluster 2; (b) two sharp -> third's value; (c) two in 2 + sharp;
    # three different clusters -> no seed; (b) with the third in cluster 5
    assert seed_values(faces, cluster).tolist() == [2, 2, 2, -1, 5]


def reference_growing(faces, topo, sharp_edge, cluster):
    """Straightforward per-triangle implementation of ALGORITHM.md §4 (no leftovers)."""
    opp = opposite_vertices(faces, topo)
    seeds = seed_values(faces, cluster)
    label = -np.ones(len(faces), int)
    r = 0
    for s in range(len(faces)):
        if seeds[s] < 0 or label[s] >= 0:
            continue
        c = seeds[s]
        label[s] = r
        queue = deque([s])
        while queue:
            t = queue.popleft()
            for k in range(3):
                u = topo.neighbour[t, k]
                if u < 0 or sharp_edge[topo.face_edges[t, k]] or label[u] >= 0:
                    continue
                v = opp[t, k]
                if cluster[v] == -1 or cluster[v] == c:
                    label[u] = r
                    queue.append(u)
        r += 1
    return label


def grid(n=40, seed=0):
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.arange(n), np.arange(n))
    v = np.c_[xs.ravel(), ys.ravel(), np.zeros(n * n)].astype(float)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    f = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return v, f, rng


def test_matches_the_reference_rule_exactly():
    v, f, rng = grid()
    topo = topology(f)
    normals, _ = face_normals(v, f)
    for trial in range(3):
        cluster = rng.integers(0, 3, size=len(v))
        cluster[rng.random(len(v)) < 0.15] = -1  # sharp vertices
        sharp_edge = rng.random(len(topo.edges)) < 0.1
        ours, _ = grow_regions(
            Mesh(v, f), cluster, sharp_edges=sharp_edge, normals=normals, leftover_max_iterations=0, max_normal_angle_deg=0.0
        )
        ref = reference_growing(f, topo, sharp_edge, cluster)
        grown = ref >= 0
        assert np.array_equal(ours[grown], ref[grown])


def test_growth_stops_at_sharp_edges_and_leftovers_are_assigned():
    v, f, _ = grid(20)
    topo = topology(f)
    normals, _ = face_normals(v, f)
    cluster = np.zeros(len(v), int)
    # a sharp line across the middle of the grid
    mid = (np.abs(v[topo.edges[:, 0], 0] - 9.5) < 0.6) & (np.abs(v[topo.edges[:, 1], 0] - 9.5) < 0.6)
    sharp_edge = mid & (v[topo.edges[:, 0], 0] != v[topo.edges[:, 1], 0])
    sharp_edge |= topo.edge_count == 1
    label, values = grow_regions(Mesh(v, f), cluster, sharp_edges=sharp_edge, normals=normals, max_normal_angle_deg=0.0)
    assert (label >= 0).all()
    centre_x = v[f].mean(axis=1)[:, 0]
    assert len(np.unique(label[centre_x < 9])) == 1 and len(np.unique(label[centre_x > 10])) == 1
    assert label[centre_x < 9][0] != label[centre_x > 10][0]
