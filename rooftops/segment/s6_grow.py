"""Triangle region growing (ALGORITHM.md §4).

A triangle is a seed when (a) its three vertices share cluster c, (b) it has
two sharp vertices (value: the third vertex's cluster), or (c) two vertices
share c and the third is sharp.  A region grows from an unlabelled seed:
across every non-sharp edge e of its triangles, the neighbour t' joins when
its vertex opposite e is sharp or in the region's cluster (and, optionally,
its normal is within an angle of the seed's: a noisy crease whose curvature
band has a gap then does not let a region leak onto the next plane).  Seeds are
taken flattest first (lowest curvature of their vertices), ties in face order,
so regions start inside planes rather than on creases; triangles left unlabelled join the neighbouring region whose
normal agrees best.

The growth is one compiled pass (numba): a breadth-first search from each seed
in turn over the faces it may take.
"""

from __future__ import annotations

import numba
import numpy as np

from rooftops.config import GrowConfig
from rooftops.core.mesh import Mesh
from rooftops.core.order import stable_argsort
from rooftops.core.topology import Topology


def seed_values(faces: np.ndarray, cluster: np.ndarray) -> np.ndarray:
    """(m,) cluster value of each seed triangle, -1 for non-seeds (cluster (n,) < 0: sharp)."""
    return _seed_values(np.ascontiguousarray(faces, dtype=np.int64), np.asarray(cluster, dtype=np.int64))


@numba.njit(cache=True, nogil=True, parallel=True)
def _seed_values(faces, cluster):
    value = np.full(len(faces), -1, dtype=np.int64)
    for f in numba.prange(len(faces)):
        a, b, c = cluster[faces[f, 0]], cluster[faces[f, 1]], cluster[faces[f, 2]]
        ns = (a < 0) + (b < 0) + (c < 0)
        if ns == 0:
            if a == b and b == c:
                value[f] = a
        elif ns == 2:
            value[f] = max(a, max(b, c))  # the one non-sharp value
        elif ns == 1:
            # the two non-sharp values agree
            x, y = (b, c) if a < 0 else ((a, c) if b < 0 else (a, b))
            if x == y:
                value[f] = x
    return value


def opposite_vertices(faces: np.ndarray, topo: Topology) -> np.ndarray:
    """(m, 3) vertex of the neighbour across slot k opposite the shared edge (-1 if none)."""
    return _opposite(np.ascontiguousarray(faces, dtype=np.int64), topo.neighbour, topo.face_edges)


@numba.njit(cache=True, nogil=True, parallel=True)
def _crossings(nb, face_edges, sharp_edge, opp, cluster):
    """(m, 3) whether growth may cross each slot (a neighbour, no sharp edge between), and
    the cluster of the vertex across it (-2: no neighbour; -1: a sharp vertex)."""
    passable = np.empty(nb.shape, dtype=np.bool_)
    across = np.empty(nb.shape, dtype=np.int64)
    for f in numba.prange(len(nb)):
        for k in range(3):
            passable[f, k] = nb[f, k] >= 0 and not sharp_edge[face_edges[f, k]]
            across[f, k] = cluster[opp[f, k]] if opp[f, k] >= 0 else -2
    return passable, across


@numba.njit(cache=True, nogil=True, parallel=True)
def _opposite(faces, nb, face_edges):
    out = np.full(nb.shape, -1, dtype=np.int64)
    for f in numba.prange(len(faces)):
        for k in range(3):
            g = nb[f, k]
            if g >= 0:
                slot = 0
                while slot < 2 and face_edges[g, slot] != face_edges[f, k]:
                    slot += 1
                out[f, k] = faces[g, slot]
    return out


def grow_regions(
    mesh: Mesh,
    classes: np.ndarray,
    *,
    sharp_edges: np.ndarray,
    normals: np.ndarray | None = None,
    seed_score: np.ndarray | None = None,
    max_normal_angle_deg: float = 15.0,
    leftover_max_iterations: int = 1000,
) -> tuple[np.ndarray, np.ndarray]:
    """Region label per face (m,) and each region's cluster value (r,).

    classes : (n,) vertex cluster, -1 on sharp vertices
    sharp_edges : (e,) bool over ``mesh.topology.edges``; growth does not cross them
    normals : (m, 3) face normals (to place leftovers and for the angle test); geometric if None
    seed_score : (m,) optional; seeds are taken in increasing score (e.g. the
        curvature of their vertices: flattest first), ties in face order
    max_normal_angle_deg : if > 0, a triangle also needs its normal within
        this angle of the seed triangle's normal to join (our addition; 0
        gives the thesis's rule exactly)
    leftover_max_iterations : passes of the leftover assignment at most
    """
    GrowConfig(max_normal_angle_deg=max_normal_angle_deg, leftover_max_iterations=leftover_max_iterations)
    faces, topo = mesh.faces, mesh.topology
    cluster = np.asarray(classes)
    sharp_edge = np.asarray(sharp_edges, dtype=bool)
    normals = mesh.face_normals if normals is None else normals
    if cluster.shape != (len(mesh.vertices),) or sharp_edge.shape != (len(topo.edges),):
        raise ValueError(f"grow_regions: classes (n,) and sharp_edges (e,), got {cluster.shape}, {sharp_edge.shape}")
    max_leftover_iterations = leftover_max_iterations
    nb = topo.neighbour
    opp = opposite_vertices(faces, topo)
    passable, opp_cluster = _crossings(nb, topo.face_edges, sharp_edge, opp, np.asarray(cluster, dtype=np.int64))
    seeds = seed_values(faces, cluster)
    min_cos = np.cos(np.radians(max_normal_angle_deg)) if max_normal_angle_deg > 0 else -2.0
    order = np.flatnonzero(seeds >= 0)
    if seed_score is not None:
        order = order[stable_argsort(seed_score[order])]
    label, values = _grow(nb, passable, opp_cluster, seeds, order, np.ascontiguousarray(normals, dtype=np.float64),
                          min_cos)
    values = list(values)
    label, values = _assign_leftovers(label, values, nb, passable, normals, max_leftover_iterations)
    return label, np.asarray(values, dtype=np.int64)


@numba.njit(cache=True, nogil=True)
def _grow(nb, passable, opp_cluster, seeds, order, normals, min_cos):
    """Regions grown from the seeds in ``order``: each a breadth-first search over the
    unlabelled faces across passable edges whose opposite vertex is sharp (-1) or of the
    seed's cluster (and, with ``min_cos`` > -2, whose normal is within the angle of the
    seed's).  The set a region takes does not depend on the search order."""
    m = len(nb)
    label = np.full(m, -1, dtype=np.int64)
    values = np.empty(len(order), dtype=np.int64)
    queue = np.empty(m, dtype=np.int64)
    r = 0
    for s in order:
        if label[s] >= 0:
            continue
        c = seeds[s]
        values[r] = c
        label[s] = r
        head, tail = 0, 1
        queue[0] = s
        while head < tail:
            f = queue[head]
            head += 1
            for k in range(3):
                g = nb[f, k]
                if g < 0 or not passable[f, k] or label[g] >= 0:
                    continue
                oc = opp_cluster[f, k]
                if oc != -1 and oc != c:
                    continue
                if min_cos > -2.0 and (normals[g, 0] * normals[s, 0] + normals[g, 1] * normals[s, 1]
                                       + normals[g, 2] * normals[s, 2]) < min_cos:
                    continue
                label[g] = r
                queue[tail] = g
                tail += 1
        r += 1
    return label, values[:r]


def _assign_leftovers(label, values, nb, passable, normals, max_iterations):
    """Unlabelled faces join the labelled neighbour whose normal agrees best.

    Non-sharp neighbours are preferred; faces with no labelled neighbour at all
    form new regions, one per connected component.
    """
    for across_sharp in (False, True):
        allowed = passable if not across_sharp else nb >= 0
        for _ in range(max_iterations):
            todo = np.flatnonzero(label < 0)
            if len(todo) == 0:
                return label, values
            cand = nb[todo]
            ok = allowed[todo] & (cand >= 0)
            cand_label = np.where(ok, label[np.maximum(cand, 0)], -1)
            score = np.einsum("ij,ikj->ik", normals[todo], normals[np.maximum(cand, 0)])
            score = np.where(cand_label >= 0, score, -np.inf)
            best = np.argmax(score, axis=1)
            has = np.isfinite(score[np.arange(len(todo)), best])
            if not has.any():
                break
            label[todo[has]] = cand_label[np.arange(len(todo)), best][has]
    todo = np.flatnonzero(label < 0)
    if len(todo):
        import scipy.sparse as sp
        from scipy.sparse.csgraph import connected_components

        f, k = np.nonzero(nb[todo] >= 0)
        g = nb[todo][f, k]
        inside = label[g] < 0
        pos = np.full(len(label), -1)
        pos[todo] = np.arange(len(todo))
        graph = sp.coo_matrix((np.ones(int(inside.sum())), (f[inside], pos[g[inside]])), shape=(len(todo), len(todo)))
        ncomp, comp = connected_components(graph, directed=False)
        label[todo] = len(values) + comp
        values = values + [-1] * ncomp
    return label, values
