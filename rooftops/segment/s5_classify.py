"""Vertex classification by K-means on curvature (ALGORITHM.md §3).

Plain arrays in, a label array out (scikit-image style): cluster id per
vertex, -1 for sharp vertices.
"""

from __future__ import annotations

import numpy as np

from rooftops.config import ClassifyConfig
from rooftops.core.mesh import unique_rows

#: K-means is fitted on at most this many vertices (then applied to all)
FIT_SAMPLE = 20_000


def classify_vertices(
    features: np.ndarray,
    sharp_vertices: np.ndarray,
    *,
    clusters: int = 5,
    merge_tolerance: float = 0.04,
    n_init: int = 1,
    max_iter: int = 100,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """K-means then cluster regularisation.

    features : (n, 2) dimensionless (|K_min|, |K_max|) (curvature x radius)
    sharp_vertices : (n,) bool, sharp vertices (left unclassified)
    clusters, merge_tolerance, n_init, max_iter : :class:`~rooftops.config.ClassifyConfig`
    seed     : K-means random seed
    Returns cluster (n,) int64 (-1 on sharp vertices; ids ordered by the
    centres' distance from 0, so the flattest cluster is 0) and centres (k', 2).
    """
    from scipy.cluster.hierarchy import fcluster, linkage
    from sklearn.cluster import KMeans

    config = ClassifyConfig(clusters=clusters, merge_tolerance=merge_tolerance, n_init=n_init, max_iter=max_iter)
    features = np.asarray(features, dtype=float)
    sharp = np.asarray(sharp_vertices, dtype=bool)
    if features.ndim != 2 or features.shape[1] != 2 or sharp.shape != (len(features),):
        raise ValueError(f"classify_vertices: features (n, 2) and sharp_vertices (n,), got {features.shape}, {sharp.shape}")
    cluster = np.full(len(features), -1, dtype=np.int64)
    idx = np.flatnonzero(~sharp)
    if len(idx) == 0:
        return cluster, np.zeros((0, 2))
    x = features[idx]
    rng = np.random.default_rng(seed)
    fit = x if len(x) <= FIT_SAMPLE else x[rng.choice(len(x), FIT_SAMPLE, replace=False)]
    k = int(min(config.clusters, len(unique_rows(np.round(fit, 12))[0])))
    if k <= 1:
        cluster[idx] = 0
        return cluster, x.mean(axis=0, keepdims=True)
    km = KMeans(n_clusters=k, random_state=seed, n_init=config.n_init, max_iter=config.max_iter).fit(fit)
    raw = km.predict(x)
    counts = np.bincount(raw, minlength=k).astype(float)
    # regularisation: single-linkage merge of centres closer than the tolerance
    if config.merge_tolerance > 0:
        group = fcluster(linkage(km.cluster_centers_, method="single"), t=config.merge_tolerance, criterion="distance") - 1
    else:
        group = np.arange(k)
    g = group.max() + 1
    weight = np.bincount(group, weights=counts, minlength=g)
    centres = np.stack(
        [np.bincount(group, weights=counts * km.cluster_centers_[:, d], minlength=g) for d in range(2)], axis=1
    ) / np.maximum(weight, 1)[:, None]
    order = np.argsort(np.linalg.norm(centres, axis=1), kind="stable")
    rank = np.empty(g, dtype=np.int64)
    rank[order] = np.arange(g)
    cluster[idx] = rank[group[raw]]
    return cluster, centres[order]
