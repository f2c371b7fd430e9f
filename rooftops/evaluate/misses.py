"""Where unmatched true roof planes go: the cause of every miss.

:func:`miss_causes` follows each true plane that :func:`~rooftops.evaluate.metrics.plane_scores`
left unmatched back through the segmentation (plain per-face arrays, like
the scores):

``non-roof``
    the plane has a segment of its own (half of the plane is in it and it is
    half this plane) but the roof rules classed that segment otherwise; the
    rules it failed are named (see :attr:`rooftops.roofs.planes.RoofPlanes.rules`);
``joined``
    it is the smaller part of a segment or roof plane dominated by another
    true plane *parallel* to it (a step, a lower annex, a second level of a
    flat roof), or its own segment was joined with another into one roof plane;
``absorbed``
    it is the smaller part of a segment dominated by a true plane of another
    orientation, or by faces that are not roof at all (a dormer cheek taken
    in by the main slope, a bay roof by its wall);
``split``
    no segment holds half of it (over-segmentation, or scattered faces).
"""

from __future__ import annotations

import numpy as np

#: the causes, in the order of the tables
CAUSES = ("non-roof", "absorbed", "joined", "split")


def _table(a: np.ndarray, b: np.ndarray, area: np.ndarray):
    """Shared areas of labels a (m,) >= 0 and b (m,) >= 0: (ids_a, ids_b, dense table)."""
    ua, ia = np.unique(a, return_inverse=True)
    ub, ib = np.unique(b, return_inverse=True)
    t = np.zeros((len(ua), len(ub)))
    np.add.at(t, (ia, ib), area)
    return ua, ub, t


def miss_causes(
    truth,
    segment,
    segment_class,
    segment_plane,
    area,
    scores: dict,
    *,
    truth_normals: dict,
    rules: dict | None = None,
    parallel_deg: float = 10.0,
    classes=("roof", "wall", "ground", "object", "other"),
) -> list[dict]:
    """The cause of every unmatched true plane, one record each.

    truth         : (m,) true roof-plane id per face, -1 elsewhere
    segment       : (m,) segment id per face, 0..k-1
    segment_class : (k,) class index per segment (into ``classes``)
    segment_plane : (k,) roof-plane id per segment, -1 off roof planes
    area          : (m,) face areas
    scores        : the :func:`~rooftops.evaluate.metrics.plane_scores` result of
        ``truth`` against ``segment_plane[segment]``
    truth_normals : true plane id -> (3,) normal
    rules         : rule name -> (k,) bool, True where a segment passes (the
        roof rules of :class:`~rooftops.roofs.planes.RoofPlanes`)
    parallel_deg  : two true planes within this angle count as parallel

    Returns ``{"truth", "area", "cause", "segment", "class", "failed", "by"}``
    per unmatched true plane, in the order of ``scores["truth_planes"]``:
    ``failed`` the rules its own segment failed (``non-roof``), ``by`` the
    true plane that dominates the segment it went into (None for non-roof
    faces or ``split``).
    """
    truth, segment, area = np.asarray(truth), np.asarray(segment), np.asarray(area, float)
    segment_class, segment_plane = np.asarray(segment_class), np.asarray(segment_plane)
    # every face in the segment table; non-roof truth is one extra row (id -1)
    t_ids, s_ids, tab = _table(truth, segment, area)
    t_area, s_area = tab.sum(axis=1), tab.sum(axis=0)
    pred = segment_plane[segment]
    p_on = pred >= 0
    p_ids, pp_ids, ptab = _table(truth[p_on], pred[p_on], area[p_on])
    row = {int(g): i for i, g in enumerate(t_ids)}
    prow = {int(g): i for i, g in enumerate(p_ids)}
    cos_par = np.cos(np.radians(parallel_deg))

    def dominant(column: np.ndarray, ids: np.ndarray, g: int):
        """The id with most area in ``column`` other than g (None when that is non-roof)."""
        col = column.copy()
        col[ids == g] = -1.0
        h = int(ids[int(np.argmax(col))])
        return None if h < 0 else h

    def parallel(g, h):
        if h is None or g not in truth_normals or h not in truth_normals:
            return False
        a, b = np.asarray(truth_normals[g], float), np.asarray(truth_normals[h], float)
        return abs(a @ b) / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-300) >= cos_par

    out = []
    for rec in scores["truth_planes"]:
        if rec["matched"] is not None:
            continue
        g = int(rec["id"])
        r = row[g]
        s = int(np.argmax(tab[r]))
        share_g, share_s = tab[r, s] / max(t_area[r], 1e-300), tab[r, s] / max(s_area[s], 1e-300)
        seg_id = int(s_ids[s])
        cls = classes[int(segment_class[seg_id])]
        item = {"truth": g, "area": float(rec["area"]), "segment": seg_id, "class": cls, "failed": [], "by": None}
        if share_g < 0.5:
            item["cause"] = "split"
        elif share_s >= 0.5:
            if cls != "roof":
                item["cause"] = "non-roof"
                item["failed"] = [name for name, ok in (rules or {}).items() if not bool(ok[seg_id])]
            else:
                # its own roof segment, joined into a roof plane that another true plane dominates
                item["cause"] = "joined"
                p = int(segment_plane[seg_id])
                if g in prow:
                    item["by"] = dominant(ptab[:, int(np.searchsorted(pp_ids, p))], p_ids, g)
        else:
            h = dominant(tab[:, s], t_ids, g)
            item["by"] = h
            item["cause"] = "joined" if parallel(g, h) else "absorbed"
        out.append(item)
    return out


def cause_table(misses: list[dict], bins=(5.0, 2.0)) -> list[dict]:
    """Counts of misses by area bin (>= bins[0], bins[1]..bins[0], < bins[1] m²) and cause."""
    edges = [np.inf, *bins, 0.0]
    rows = []
    for hi, lo in zip(edges[:-1], edges[1:]):
        inside = [m for m in misses if lo <= m["area"] < hi]
        label = f">= {lo:g} m²" if hi == np.inf else (f"< {hi:g} m²" if lo == 0 else f"{lo:g}-{hi:g} m²")
        row = {"area": label, "unmatched": len(inside)}
        row.update({c: sum(m["cause"] == c for m in inside) for c in CAUSES})
        rows.append(row)
    return rows
