"""Vertex classification by K-means on curvature (ALGORITHM.md §3).

Plain arrays in, a label array out (scikit-image style): cluster id per
vertex, -1 for sharp vertices.

The K-means is Lloyd's algorithm from greedy k-means++ seeds (what
scikit-learn's ``KMeans`` runs), the assignments by ``scipy.cluster.vq.vq``:
importing scikit-learn costs every process about 2.4 s (it loads scipy.stats
and pandas), more than the whole segmentation of a small building.
"""

from __future__ import annotations

import numpy as np

from rooftops.config import ClassifyConfig
from rooftops.core.mesh import unique_rows

#: K-means is fitted on at most this many vertices (then applied to all)
FIT_SAMPLE = 20_000


def kmeans(x: np.ndarray, k: int, *, n_init: int = 1, max_iter: int = 100, tol: float = 1e-4,
           seed: int = 0) -> np.ndarray:
    """Centres (k, d) of the K-means of the points ``x`` (n, d), k <= n.

    Greedy k-means++ seeding (Arthur and Vassilvitskii 2007: each centre the
    best of 2 + ln k draws weighted by the squared distance to the nearest
    centre), then Lloyd iterations until the centres move less than ``tol``
    times the mean variance of ``x`` (squared, summed; scikit-learn's rule) or
    ``max_iter``; an emptied cluster keeps its centre.  Of ``n_init`` runs the
    one of the least inertia.  Deterministic in ``seed``.
    """
    from scipy.cluster.vq import vq

    x = np.asarray(x, dtype=float)
    n, d = x.shape
    rng = np.random.default_rng(seed)
    trials = 2 + int(np.log(k))
    stop = tol * float(np.mean(np.var(x, axis=0)))
    best, best_inertia = None, np.inf
    for _ in range(n_init):
        chosen = [int(rng.integers(n))]
        d2 = np.einsum("ij,ij->i", x - x[chosen[0]], x - x[chosen[0]])
        for _ in range(1, k):
            cum = np.cumsum(d2)
            cand = np.minimum(np.searchsorted(cum, rng.random(trials) * cum[-1]), n - 1)
            diff = x[None, :, :] - x[cand][:, None, :]
            trial = np.minimum(d2[None, :], np.einsum("tij,tij->ti", diff, diff))  # (trials, n)
            pick = int(np.argmin(trial.sum(axis=1)))
            chosen.append(int(cand[pick]))
            d2 = trial[pick]
        centres = x[chosen]
        for _ in range(max_iter):
            label, _ = vq(x, centres, check_finite=False)
            count = np.bincount(label, minlength=k)
            moved = np.stack([np.bincount(label, weights=x[:, j], minlength=k) for j in range(d)], axis=1)
            moved = np.where(count[:, None] > 0, moved / np.maximum(count, 1)[:, None], centres)
            shift = float(np.sum((moved - centres) ** 2))
            centres = moved
            if shift <= stop:
                break
        inertia = float(np.sum(vq(x, centres, check_finite=False)[1] ** 2))
        if inertia < best_inertia:
            best, best_inertia = centres, inertia
    return best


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
    from scipy.cluster.vq import vq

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
    means = kmeans(fit, k, n_init=config.n_init, max_iter=config.max_iter, seed=seed)
    raw = vq(x, means, check_finite=False)[0].astype(np.int64)
    counts = np.bincount(raw, minlength=k).astype(float)
    # regularisation: single-linkage merge of centres closer than the tolerance
    if config.merge_tolerance > 0:
        group = fcluster(linkage(means, method="single"), t=config.merge_tolerance, criterion="distance") - 1
    else:
        group = np.arange(k)
    g = group.max() + 1
    weight = np.bincount(group, weights=counts, minlength=g)
    centres = np.stack(
        [np.bincount(group, weights=counts * means[:, d], minlength=g) for d in range(2)], axis=1
    ) / np.maximum(weight, 1)[:, None]
    order = np.argsort(np.linalg.norm(centres, axis=1), kind="stable")
    rank = np.empty(g, dtype=np.int64)
    rank[order] = np.arange(g)
    cluster[idx] = rank[group[raw]]
    return cluster, centres[order]
