"""Scores of roof-plane segmentations against ground truth, per mesh face.

Every function takes plain per-face arrays:

``truth`` (m,) int
    true roof-plane id of each face, -1 where the face is not on a roof plane;
``pred`` (m,) int
    predicted roof-plane id of each face, -1 where it is not;
``area`` (m,) float
    face areas (the weights of every score).

Ids need not be contiguous; they are relabelled internally and every result
is reported in terms of the original ids.  Thresholds have no defaults here:
callers pass them from :class:`rooftops.config.EvaluateConfig`, e.g.::

    cfg = EvaluateConfig()
    scores = plane_scores(truth, pred, area, overlap=cfg.overlap,
                          relation=cfg.relation, large_plane_area=cfg.large_plane_area)

Plane scores follow the ISPRS benchmark on 3D building reconstruction
(Rottensteiner et al. 2014, after Rutzinger et al. 2009): planes are matched
by their mutual area overlap, counted as true/false positives and negatives,
and the connected groups of overlapping planes are classified as 1:1, 1:M
(over-segmentation), N:1 (under-segmentation), N:M, 1:0 (missed) and 0:1
(spurious).  :func:`rand_index` is the area-weighted Rand index of the
Princeton segmentation benchmark (Chen, Golovinskiy & Funkhouser 2009).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

#: names of the topological relations, by (number of true, number of predicted) planes
RELATIONS = ("1:1", "1:M", "N:1", "N:M", "1:0", "0:1")


@dataclass(frozen=True)
class Overlap:
    """Areas shared by true and predicted roof planes.

    table (G, P) float
        ``table[i, j]`` = area of the faces with truth ``truth_ids[i]`` and
        pred ``pred_ids[j]``; the -1 labels have no row or column.
    truth_ids (G,) int, pred_ids (P,) int
        the plane ids present (sorted ascending, -1 excluded).
    truth_area (G,) float, pred_area (P,) float
        full area of each plane, including the part the other labelling
        marks -1 (so ``truth_area >= table.sum(axis=1)``).
    """

    table: np.ndarray
    truth_ids: np.ndarray
    pred_ids: np.ndarray
    truth_area: np.ndarray
    pred_area: np.ndarray

    @property
    def roof_area(self) -> float:
        """Area of the faces that are roof in the truth or the prediction (or both)."""
        return float(self.truth_area.sum() + self.pred_area.sum() - self.table.sum())


# --- input checks and relabelling ---------------------------------------------------


def _labels(values, name: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name} must hold integers, got dtype {arr.dtype}")
    return arr.astype(np.int64, copy=False)


def _faces(truth, pred, area, *, roof_labels: bool):
    """Checked (m,) int64, (m,) int64, (m,) float64 arrays."""
    truth, pred = _labels(truth, "truth"), _labels(pred, "pred")
    area = np.asarray(area, dtype=np.float64)
    if area.ndim != 1:
        raise ValueError(f"area must be one-dimensional, got shape {area.shape}")
    if not truth.shape == pred.shape == area.shape:
        raise ValueError(f"truth, pred and area differ in length: {truth.size}, {pred.size}, {area.size}")
    if not np.isfinite(area).all() or (area < 0).any():
        raise ValueError("area must be finite and non-negative")
    if roof_labels:
        for name, lab in (("truth", truth), ("pred", pred)):
            if lab.size and lab.min() < -1:
                raise ValueError(f"{name} holds ids below -1 (only -1 marks 'not a roof plane')")
    return truth, pred, area


def _relabel(labels: np.ndarray):
    """Dense indices 0..k-1 of ``labels`` (m,) and the sorted distinct values (k,).

    Integer labels within [min, min + m] are relabelled by a bincount table
    (O(m)); other labels by sorting.
    """
    if labels.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    lo, hi = int(labels.min()), int(labels.max())
    if hi - lo <= labels.size:
        shifted = labels - lo
        present = np.bincount(shifted, minlength=hi - lo + 1) > 0
        lookup = np.cumsum(present) - 1
        return lookup[shifted], np.flatnonzero(present) + lo
    ids, index = np.unique(labels, return_inverse=True)
    return index.reshape(-1), ids


# --- the overlap table --------------------------------------------------------------


def overlap_table(truth, pred, area) -> Overlap:
    """Area shared by each true and each predicted roof plane.

    Parameters
    ----------
    truth, pred : (m,) int
        plane id per face, -1 = not a roof plane.
    area : (m,) float
        face areas.

    Returns
    -------
    Overlap
        ``table`` (G, P), ``truth_ids`` (G,), ``pred_ids`` (P,),
        ``truth_area`` (G,), ``pred_area`` (P,); see :class:`Overlap`.
    """
    truth, pred, area = _faces(truth, pred, area, roof_labels=True)
    # relabel with -1 included so that index 0 is -1 whenever it occurs
    ti, t_ids = _relabel(truth)
    pi, p_ids = _relabel(pred)
    t_none = bool(t_ids.size) and t_ids[0] == -1
    p_none = bool(p_ids.size) and p_ids[0] == -1
    nt, np_ = t_ids.size, p_ids.size
    full = np.bincount(ti * np_ + pi, weights=area, minlength=nt * np_).reshape(nt, np_)
    # full has a leading -1 row / column where present; pad to always have them
    full = np.pad(full, ((0 if t_none else 1, 0), (0 if p_none else 1, 0)))
    return Overlap(
        table=full[1:, 1:],
        truth_ids=t_ids[1:] if t_none else t_ids,
        pred_ids=p_ids[1:] if p_none else p_ids,
        truth_area=full[1:, :].sum(axis=1),
        pred_area=full[:, 1:].sum(axis=0),
    )


# --- plane scores -------------------------------------------------------------------


def _check_share(value: float, name: str) -> None:
    if not 0.0 < value <= 1.0:
        raise ValueError(f"{name} must be in (0, 1], got {value!r}")


def _match(ov: Overlap, overlap: float):
    """One-to-one matched pairs as (k,) row and (k,) column indices of ``ov.table``.

    Candidates share at least ``overlap`` x the area of each plane (and a
    positive area).  Above 0.5 they are one-to-one already; otherwise pairs
    are accepted greedily by decreasing shared area (ties: lower row, then
    lower column first).
    """
    t = ov.table
    cand = (t > 0) & (t >= overlap * ov.truth_area[:, None]) & (t >= overlap * ov.pred_area[None, :])
    gi, pj = np.nonzero(cand)
    if (
        np.bincount(gi, minlength=t.shape[0]).max(initial=0) <= 1
        and np.bincount(pj, minlength=t.shape[1]).max(initial=0) <= 1
    ):
        return gi, pj
    order = np.lexsort((pj, gi, -t[gi, pj]))
    used_g = np.zeros(t.shape[0], bool)
    used_p = np.zeros(t.shape[1], bool)
    keep = []
    for k in order:  # candidates number at most (G + P) / overlap
        g, p = gi[k], pj[k]
        if not (used_g[g] or used_p[p]):
            used_g[g] = used_p[p] = True
            keep.append(k)
    keep = np.sort(np.asarray(keep, dtype=np.int64))
    return gi[keep], pj[keep]


def _relations(ov: Overlap, relation: float):
    """Connected components of the relation graph.

    Returns component (G + P,) of the true then predicted planes, and per
    component the number of true (c,) and predicted (c,) planes.
    """
    t = ov.table
    G, P = t.shape
    edge = (t > 0) & ((t >= relation * ov.truth_area[:, None]) | (t >= relation * ov.pred_area[None, :]))
    gi, pj = np.nonzero(edge)
    graph = sp.coo_matrix((np.ones(gi.size), (gi, G + pj)), shape=(G + P, G + P))
    n, comp = connected_components(graph, directed=False)
    n_truth = np.bincount(comp[:G], minlength=n)
    n_pred = np.bincount(comp[G:], minlength=n)
    return comp, n_truth, n_pred


def _relation_kind(n_truth: np.ndarray, n_pred: np.ndarray) -> np.ndarray:
    """Index into :data:`RELATIONS` per component, from its (c,) numbers of true and predicted planes.

    Edges only join a true to a predicted plane, so a component without
    predicted planes is a single true plane (1:0), and vice versa (0:1).
    """
    one_t, one_p = n_truth == 1, n_pred == 1
    many_t, many_p = n_truth > 1, n_pred > 1
    return np.select(
        [one_t & one_p, one_t & many_p, many_t & one_p, many_t & many_p, n_pred == 0, n_truth == 0],
        np.arange(len(RELATIONS)),
    )


def _ratio(num: float, den: float) -> float:
    """num / den, 1.0 when den is 0 (nothing to find or nothing found: no error)."""
    return float(num) / float(den) if den else 1.0


def _quality(completeness: float, correctness: float) -> float:
    """1 / (1/C + 1/R - 1), = TP / (TP + FN + FP) when both TP counts agree; 0 when C = R = 0."""
    den = completeness + correctness - completeness * correctness
    return completeness * correctness / den if den > 0 else 0.0


def _normal_table(normals, ids: np.ndarray, name: str) -> np.ndarray:
    """Unit normals (k, 3) of the planes ``ids`` (k,) from a mapping or an array indexed by id."""
    try:
        if isinstance(normals, Mapping):
            out = np.array([np.asarray(normals[int(i)], float) for i in ids], float).reshape(-1, 3)
        else:
            out = np.asarray(normals, float)
            if out.ndim != 2 or out.shape[1] != 3:
                raise ValueError(f"{name} must have shape (n, 3), got {out.shape}")
            out = out[ids]
    except (KeyError, IndexError) as exc:
        raise ValueError(f"{name} lacks the normal of a matched plane ({exc})") from None
    length = np.linalg.norm(out, axis=1)
    if (length == 0).any() or not np.isfinite(length).all():
        raise ValueError(f"{name} holds zero or non-finite normals of matched planes")
    return out / length[:, None]


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (k,) in degrees between the lines of unit vectors a (k, 3) and b (k, 3), 0..90."""
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    dot = np.abs(np.einsum("ij,ij->i", a, b))
    return np.degrees(np.arctan2(cross, dot))


def _side(ids, areas, best_ids, best_share, matched):
    """Per-plane report entries (lists of plain dicts)."""
    return [
        {"id": i, "area": a, "best": b, "share": s, "matched": m}
        for i, a, b, s, m in zip(ids.tolist(), areas.tolist(), best_ids, best_share.tolist(), matched)
    ]


def plane_scores(
    truth,
    pred,
    area,
    *,
    overlap: float,
    relation: float,
    large_plane_area: float,
    truth_normals=None,
    pred_normals=None,
) -> dict:
    """ISPRS-style scores of predicted roof planes against true ones.

    Parameters
    ----------
    truth, pred, area : (m,) int, (m,) int, (m,) float
        as for :func:`overlap_table`: plane id per face (-1 = not a roof plane), face areas.
    overlap : float in (0, 1]
        true plane g and predicted plane p *match* when their shared area is
        at least ``overlap`` x area(g) and at least ``overlap`` x area(p)
        (areas are the planes' full areas).  Above 0.5 matches are one-to-one
        by construction; at or below 0.5 they are made one-to-one greedily,
        largest shared area first.
    relation : float in (0, 1]
        g and p are *related* when their shared area is at least
        ``relation`` x area(g) or at least ``relation`` x area(p).
    large_plane_area : float
        planes with area strictly greater than this are also scored alone.
    truth_normals, pred_normals : mapping id -> (3,), or (n, 3) array indexed by id, optional
        plane normals (any length, any sign).  Give both or neither.

    Returns
    -------
    dict of plain Python values (JSON-serialisable):

    ``n_truth``, ``n_pred``
        numbers of true / predicted planes (G, P).
    ``tp``, ``fn``, ``fp``
        matched pairs, unmatched true planes, unmatched predicted planes.
    ``completeness``, ``correctness``, ``quality``
        TP/(TP+FN), TP/(TP+FP), TP/(TP+FN+FP).  A zero denominator gives
        1.0 (no true planes: nothing missed; no predicted planes: nothing
        wrong; both: perfect).
    ``large``
        dict with ``area`` (the threshold), ``n_truth`` / ``n_pred`` (planes
        of area > threshold), ``tp_truth`` (large true planes matched to any
        predicted plane), ``tp_pred`` (large predicted planes matched to any
        true plane), ``fn`` = n_truth - tp_truth, ``fp`` = n_pred - tp_pred,
        ``completeness`` = tp_truth / n_truth, ``correctness`` = tp_pred /
        n_pred (1.0 when the count is 0) and ``quality`` = 1 / (1/C + 1/R - 1)
        (which equals TP/(TP+FN+FP) when the two TP counts agree; 0.0 when
        C = R = 0).
    ``relations``
        dict ``{"1:1", "1:M", "N:1", "N:M", "1:0", "0:1"} -> count`` of the
        connected components of the bipartite relation graph (1:M: one true
        plane, several predicted = over-segmentation; N:1 = under-
        segmentation; 1:0 a true plane related to nothing = missed; 0:1 a
        predicted plane related to nothing = spurious).  A 1:1 group need
        not be a match (its overlap may be below ``overlap``).
    ``relation_groups``
        list of ``{"kind", "truth": [ids], "pred": [ids]}``, one per component.
    ``accuracy``
        area-weighted face accuracy: of the faces that are roof in the truth
        or the prediction, the area share whose predicted plane is the matched
        partner of their true plane.  Faces that are -1 in both are left out;
        a face of true plane g is wrong when its pred is -1, when g is
        unmatched, or when its pred is not g's partner; a face with truth -1
        and a pred plane is wrong.  1.0 when no face is roof in either.
    ``matches``
        list of ``{"truth", "pred", "overlap"}`` (shared area), by true id.
    ``normal_errors``
        list of ``{"truth", "pred", "angle_deg"}`` per matched pair: the
        angle between the two plane normals, orientation-insensitive
        (0..90 degrees); empty without normals.
    ``normal_error_median``, ``normal_error_p90``
        median and 90th percentile (linear interpolation) of those angles;
        None without normals or without matches.
    ``truth_planes``, ``pred_planes``
        per plane ``{"id", "area", "best", "share", "matched"}``: ``best`` the
        id of the plane of the other labelling sharing most area with it
        (None when it shares none; ties: the lower id), ``share`` that shared
        area / the plane's own area (0.0 when none or when its area is 0),
        ``matched`` the id of its partner or None.
    ``parameters``
        the ``overlap``, ``relation`` and ``large_plane_area`` used.
    """
    _check_share(overlap, "overlap")
    _check_share(relation, "relation")
    if (truth_normals is None) != (pred_normals is None):
        raise ValueError("give both truth_normals and pred_normals, or neither")

    ov = overlap_table(truth, pred, area)
    t = ov.table
    G, P = t.shape
    gi, pj = _match(ov, overlap)
    tp = int(gi.size)
    partner_of_truth = np.full(G, -1)
    partner_of_truth[gi] = pj
    partner_of_pred = np.full(P, -1)
    partner_of_pred[pj] = gi

    # large planes
    big_t = ov.truth_area > large_plane_area
    big_p = ov.pred_area > large_plane_area
    n_big_t, n_big_p = int(big_t.sum()), int(big_p.sum())
    tp_big_t = int((big_t & (partner_of_truth >= 0)).sum())
    tp_big_p = int((big_p & (partner_of_pred >= 0)).sum())
    c_big, r_big = _ratio(tp_big_t, n_big_t), _ratio(tp_big_p, n_big_p)

    # topological relations
    comp, n_in_t, n_in_p = _relations(ov, relation)
    kind = _relation_kind(n_in_t, n_in_p)
    counts = np.bincount(kind, minlength=len(RELATIONS))
    all_ids = np.concatenate([ov.truth_ids, ov.pred_ids]).tolist()
    members = np.argsort(comp, kind="stable")
    bounds = np.searchsorted(comp[members], np.arange(len(kind) + 1))
    groups = []
    for c in range(len(kind)):
        nodes = members[bounds[c] : bounds[c + 1]]
        groups.append(
            {
                "kind": RELATIONS[kind[c]],
                "truth": [all_ids[k] for k in nodes if k < G],
                "pred": [all_ids[k] for k in nodes if k >= G],
            }
        )

    # area-weighted face accuracy
    matched_area = float(t[gi, pj].sum())
    roof_area = ov.roof_area
    accuracy = matched_area / roof_area if roof_area > 0 else 1.0

    # normals of matched pairs
    normal_errors, median, p90 = [], None, None
    if truth_normals is not None:
        t_ids, p_ids = ov.truth_ids[gi], ov.pred_ids[pj]
        angles = _angles_deg(
            _normal_table(truth_normals, t_ids, "truth_normals"), _normal_table(pred_normals, p_ids, "pred_normals")
        )
        normal_errors = [
            {"truth": a, "pred": b, "angle_deg": c} for a, b, c in zip(t_ids.tolist(), p_ids.tolist(), angles.tolist())
        ]
        if tp:
            median = float(np.median(angles))
            p90 = float(np.percentile(angles, 90))

    # per-plane lists
    def best(tab, own_area, other_ids):
        if tab.shape[1] == 0:
            return [None] * tab.shape[0], np.zeros(tab.shape[0])
        k = tab.argmax(axis=1)
        shared = tab[np.arange(tab.shape[0]), k]
        share = np.divide(shared, own_area, out=np.zeros_like(shared), where=own_area > 0)
        ids = [b if s > 0 else None for b, s in zip(other_ids[k].tolist(), shared.tolist())]
        return ids, share

    def partner_ids(partner, other_ids):
        return [other_ids[k] if k >= 0 else None for k in partner.tolist()]

    t_best, t_share = best(t, ov.truth_area, ov.pred_ids)
    p_best, p_share = best(t.T, ov.pred_area, ov.truth_ids)
    pred_list, truth_list = ov.pred_ids.tolist(), ov.truth_ids.tolist()

    return {
        "n_truth": G,
        "n_pred": P,
        "tp": tp,
        "fn": G - tp,
        "fp": P - tp,
        "completeness": _ratio(tp, G),
        "correctness": _ratio(tp, P),
        "quality": _ratio(tp, G + P - tp),
        "large": {
            "area": float(large_plane_area),
            "n_truth": n_big_t,
            "n_pred": n_big_p,
            "tp_truth": tp_big_t,
            "tp_pred": tp_big_p,
            "fn": n_big_t - tp_big_t,
            "fp": n_big_p - tp_big_p,
            "completeness": c_big,
            "correctness": r_big,
            "quality": _quality(c_big, r_big),
        },
        "relations": dict(zip(RELATIONS, counts.tolist())),
        "relation_groups": groups,
        "accuracy": accuracy,
        "matches": [
            {"truth": truth_list[g], "pred": pred_list[p], "overlap": a}
            for g, p, a in zip(gi.tolist(), pj.tolist(), t[gi, pj].tolist())
        ],
        "normal_errors": normal_errors,
        "normal_error_median": median,
        "normal_error_p90": p90,
        "truth_planes": _side(ov.truth_ids, ov.truth_area, t_best, t_share, partner_ids(partner_of_truth, pred_list)),
        "pred_planes": _side(ov.pred_ids, ov.pred_area, p_best, p_share, partner_ids(partner_of_pred, truth_list)),
        "parameters": {
            "overlap": float(overlap),
            "relation": float(relation),
            "large_plane_area": float(large_plane_area),
        },
    }


# --- Rand index ---------------------------------------------------------------------


def rand_index(truth, pred, area) -> float:
    """Area-weighted Rand index of two face labellings (Chen et al. 2009).

    The probability that two faces drawn independently (with replacement)
    with probability proportional to their area are treated consistently:
    in one segment in both labellings, or in different segments in both.
    With the contingency n_ij normalised to sum 1, row sums a_i and column
    sums b_j::

        RI = 1 - sum a_i^2 - sum b_j^2 + 2 sum n_ij^2

    Every label, -1 included, is a segment of its own (callers choose which
    faces to pass).  Invariant to relabelling; 1.0 for identical partitions.

    Parameters
    ----------
    truth, pred : (m,) int
        segment id per face.
    area : (m,) float
        face areas; their sum must be positive.

    Returns
    -------
    float in [0, 1]
    """
    truth, pred, area = _faces(truth, pred, area, roof_labels=False)
    total = float(area.sum())
    if not total > 0:
        raise ValueError("the total area must be positive")
    ti, t_ids = _relabel(truth)
    pi, p_ids = _relabel(pred)
    n = sp.csr_matrix((area / total, (ti, pi)), shape=(t_ids.size, p_ids.size))
    n.sum_duplicates()
    sq = n.multiply(n)
    # sum_i (a_i^2 - sum_j n_ij^2) = probability that a pair is together in truth, apart in pred;
    # summed per row so that a row with a single entry contributes exactly 0
    split = np.asarray(n.sum(axis=1)).ravel() ** 2 - np.asarray(sq.sum(axis=1)).ravel()
    joined = np.asarray(n.sum(axis=0)).ravel() ** 2 - np.asarray(sq.sum(axis=0)).ravel()
    return float(np.clip(1.0 - split.sum() - joined.sum(), 0.0, 1.0))


# --- plane counts per model ---------------------------------------------------------


def count_scores(detected, manual) -> dict:
    """Compare the number of planes detected per model with a manual count.

    Parameters
    ----------
    detected, manual : (k,) int
        planes per model, found automatically and counted by hand.

    Returns
    -------
    dict with ``n_models`` (k), ``detected`` and ``manual`` (the totals),
    ``ratio`` = sum(detected) / sum(manual) (1.0 when both are 0, inf when
    only the manual total is 0), ``exact`` (models with detected ==
    manual) and ``mean_min_max`` = mean over models of min(d, m) / max(d, m)
    (1.0 for a model where both are 0).  The ratio of totals lets misses and
    extra planes of different models cancel; ``mean_min_max`` does not.

    Raises
    ------
    ValueError
        when the arrays are not one-dimensional, differ in length, are empty,
        hold non-integer values or negative counts.
    """
    d, m = np.asarray(detected), np.asarray(manual)
    if d.ndim != 1 or m.ndim != 1:
        raise ValueError("detected and manual must be one-dimensional")
    if d.shape != m.shape:
        raise ValueError(f"detected and manual differ in length: {d.size} and {m.size}")
    if d.size == 0:
        raise ValueError("no models given")
    for name, x in (("detected", d), ("manual", m)):
        if not (
            np.issubdtype(x.dtype, np.integer) or (np.issubdtype(x.dtype, np.floating) and (x == np.round(x)).all())
        ):
            raise ValueError(f"{name} must hold whole counts")
        if (x < 0).any():
            raise ValueError(f"{name} holds negative counts")
    d, m = d.astype(np.int64), m.astype(np.int64)
    sd, sm = int(d.sum()), int(m.sum())
    if sm:
        ratio = sd / sm
    else:
        ratio = 1.0 if sd == 0 else float("inf")
    hi = np.maximum(d, m)
    per_model = np.divide(np.minimum(d, m), hi, out=np.ones(d.shape), where=hi > 0)
    return {
        "n_models": int(d.size),
        "detected": sd,
        "manual": sm,
        "ratio": ratio,
        "exact": int((d == m).sum()),
        "mean_min_max": float(per_model.mean()),
    }
