"""Surface accuracy of a reconstructed mesh against the true scene mesh.

Tanks and Temples metrics (Knapitsch et al., "Tanks and Temples:
Benchmarking Large-Scale Scene Reconstruction", SIGGRAPH 2017):

- accuracy (precision) at tau: the share of points sampled area-uniformly on
  the reconstruction that lie within tau of the true surface;
- completeness (recall) at tau: the share of points sampled on the true
  surface within tau of the reconstruction;
- F-score at tau: 2 P R / (P + R).

Distances are point-to-surface (Open3D ``RaycastingScene``), not
point-to-point, so the sample density does not bias them.  Coordinates are
recentred in float64 before Open3D's float32.

Restricting to a part of the truth (``true_mask``, e.g. the roof faces):
completeness samples only the masked true faces; accuracy counts only the
reconstruction samples whose nearest true face is masked.  An ``aoi`` box
restricts both sample sets to the box (true scenes often reach far beyond
what the cameras saw).
"""

from __future__ import annotations

import numpy as np

from rooftops.core.mesh import face_areas

#: thresholds (m) of the report
TAUS = (0.05, 0.10, 0.20)
#: surface samples per mesh
N_SAMPLES = 200_000
#: the true-surface samples use seed + TRUE_SEED_OFFSET (independent of the reconstruction's)
TRUE_SEED_OFFSET = 1
#: true faces count as inside an aoi box when their bounding boxes overlap it; samples
#: are then filtered to the box, so at most this many times n_samples are drawn to keep n_samples
AOI_OVERSAMPLE = 8


def tau_key(tau: float) -> str:
    """The key of a threshold in :func:`surface_scores`'s dicts: f"{tau:g}" (0.1 -> "0.1")."""
    return f"{float(tau):g}"


def sample_surface(vertices, faces, n: int, seed: int, face_mask=None, *, return_faces: bool = False):
    """``n`` points drawn area-uniformly on a triangle mesh.

    vertices (k, 3), faces (m, 3), face_mask (m,) bool: sample only these faces.
    Faces are drawn by area (inverse CDF of the cumulative areas), points
    uniformly inside them (square-root barycentrics).  Deterministic for a seed.

    Returns points (n, 3) float64, and with ``return_faces`` also the face
    index (n,) int64 of each point.  A mesh (or mask) of zero area gives (0, 3).
    """
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    area = face_areas(v, f)
    if face_mask is not None:
        area = np.where(np.asarray(face_mask, bool).reshape(-1), area, 0.0)
    cum = np.cumsum(area)
    if len(cum) == 0 or cum[-1] <= 0 or n <= 0:
        empty = np.empty((0, 3))
        return (empty, np.empty(0, np.int64)) if return_faces else empty
    rng = np.random.default_rng(seed)
    face = np.minimum(np.searchsorted(cum, rng.random(n) * cum[-1], side="right"), len(f) - 1)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    a, b, c = (v[f[face, k]] for k in range(3))
    points = (1.0 - s)[:, None] * a + (s * (1.0 - r2))[:, None] * b + (s * r2)[:, None] * c
    return (points, face) if return_faces else points


class _Surface:
    """A triangle mesh in an Open3D RaycastingScene, in coordinates minus ``offset``."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, offset: np.ndarray):
        import open3d as o3d

        self._o3d = o3d
        self.offset = offset
        self.scene = o3d.t.geometry.RaycastingScene()
        self.empty = len(faces) == 0
        if not self.empty:
            self.scene.add_triangles(
                o3d.core.Tensor.from_numpy(np.ascontiguousarray((vertices - offset).astype(np.float32))),
                o3d.core.Tensor.from_numpy(np.ascontiguousarray(np.asarray(faces).astype(np.uint32))),
            )

    def _query(self, points: np.ndarray):
        return self._o3d.core.Tensor.from_numpy(np.ascontiguousarray((points - self.offset).astype(np.float32)))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(n,) distances of points (n, 3) to the surface (inf when it is empty)."""
        if self.empty:
            return np.full(len(points), np.inf)
        return self.scene.compute_distance(self._query(points)).numpy().astype(np.float64)

    def closest(self, points: np.ndarray):
        """(n,) distances and (n,) int64 nearest faces of points (n, 3)."""
        if self.empty:
            return np.full(len(points), np.inf), np.full(len(points), -1, np.int64)
        res = self.scene.compute_closest_points(self._query(points))
        near = res["points"].numpy().astype(np.float64) + self.offset
        return np.linalg.norm(points - near, axis=1), res["primitive_ids"].numpy().astype(np.int64)


def point_to_surface(points, vertices, faces):
    """Distances (n,) of points (n, 3) to a triangle mesh (k, 3) / (m, 3) and the
    nearest face (n,) int64 of each (-1 and inf for an empty mesh)."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    used = v[f.ravel()] if len(f) else v
    offset = (used.min(axis=0) + used.max(axis=0)) / 2.0 if len(used) else np.zeros(3)
    return _Surface(v, f, offset).closest(np.asarray(points, np.float64).reshape(-1, 3))


def _in_box(points: np.ndarray, box: np.ndarray) -> np.ndarray:
    return np.all((points >= box[0]) & (points <= box[1]), axis=1)


def surface_scores(
    recon_vertices,
    recon_faces,
    true_vertices,
    true_faces,
    taus=TAUS,
    *,
    true_mask=None,
    aoi=None,
    n_samples: int = N_SAMPLES,
    seed: int = 0,
) -> dict:
    """Accuracy, completeness and F-score of a reconstruction per distance threshold.

    recon_vertices (n, 3), recon_faces (m, 3): the reconstructed mesh
    true_vertices (n', 3), true_faces (m', 3): the true surface
    taus      : thresholds (m)
    true_mask : optional (m',) bool true faces scored (e.g. roofs; see the module docstring)
    aoi       : optional (2, 3) min / max box both sample sets are restricted to
    n_samples : samples per surface; seed: their seed (the truth uses seed + TRUE_SEED_OFFSET)

    Returns a JSON-ready dict: ``tau`` [k] (m); ``accuracy``, ``completeness``
    and ``fscore``, each {f"{tau:g}": share 0..1} (keys "0.05", "0.1", "0.2");
    ``accuracy_median`` / ``completeness_median`` and ``accuracy_mean`` /
    ``completeness_mean`` (m: distances of the reconstruction samples to the
    truth and back), ``recon_samples`` / ``true_samples`` (samples counted).
    Empty sample sets (or an empty reconstruction) give shares 0 and
    distances None.
    """
    rv = np.asarray(recon_vertices, np.float64).reshape(-1, 3)
    rf = np.asarray(recon_faces, np.int64).reshape(-1, 3)
    tv = np.asarray(true_vertices, np.float64).reshape(-1, 3)
    tf = np.asarray(true_faces, np.int64).reshape(-1, 3)
    taus = [float(t) for t in np.atleast_1d(taus)]
    box = None if aoi is None else np.asarray(aoi, np.float64).reshape(2, 3)
    mask = None if true_mask is None else np.asarray(true_mask, bool).reshape(-1)
    if mask is not None and len(mask) != len(tf):
        raise ValueError(f"true_mask has {len(mask)} entries for {len(tf)} true faces")
    used = tv[tf.ravel()] if len(tf) else tv
    offset = (used.min(axis=0) + used.max(axis=0)) / 2.0 if len(used) else np.zeros(3)
    truth = _Surface(tv, tf, offset)
    recon = _Surface(rv, rf, offset)

    # reconstruction -> truth (accuracy)
    recon_mask = None
    if box is not None and len(rf):
        recon_mask = _faces_touching(rv, rf, box)
    p_r = _samples(rv, rf, n_samples, seed, recon_mask, box)
    d_r, near = truth.closest(p_r)
    if mask is not None:
        d_r = d_r[(near >= 0) & mask[np.maximum(near, 0)]]

    # truth -> reconstruction (completeness)
    true_sel = mask
    if box is not None and len(tf):
        touch = _faces_touching(tv, tf, box)
        true_sel = touch if true_sel is None else (true_sel & touch)
    p_t = _samples(tv, tf, n_samples, seed + TRUE_SEED_OFFSET, true_sel, box)
    d_t = recon.distance(p_t)

    def share(d, tau):
        return float(np.mean(d < tau)) if len(d) else 0.0

    acc = [share(d_r, t) for t in taus]
    comp = [share(d_t, t) for t in taus]
    f = [2.0 * p * r / (p + r) if p + r > 0 else 0.0 for p, r in zip(acc, comp)]
    keys = [tau_key(t) for t in taus]
    return {
        "tau": taus,
        "accuracy": dict(zip(keys, acc)),
        "completeness": dict(zip(keys, comp)),
        "fscore": dict(zip(keys, f)),
        "accuracy_median": _statistic(np.median, d_r),
        "completeness_median": _statistic(np.median, d_t),
        "accuracy_mean": _statistic(np.mean, d_r),
        "completeness_mean": _statistic(np.mean, d_t),
        "recon_samples": len(d_r),
        "true_samples": len(d_t),
    }


def _statistic(fn, d: np.ndarray) -> float | None:
    """fn(d) of distances (n,) as a float; None when empty or not finite (JSON has no inf)."""
    value = float(fn(d)) if len(d) else float("nan")
    return value if np.isfinite(value) else None


def _faces_touching(vertices: np.ndarray, faces: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(m,) bool: faces whose bounding box overlaps ``box`` (2, 3)."""
    tri = vertices[faces]
    return np.all((tri.min(axis=1) <= box[1]) & (tri.max(axis=1) >= box[0]), axis=1)


def _samples(vertices, faces, n, seed, face_mask, box) -> np.ndarray:
    """``n`` area-uniform samples (fewer if ``box`` cuts them), restricted to ``box`` when given.

    With a box, the faces touching it are sampled with oversampling (at most
    AOI_OVERSAMPLE x n draws) and the first n samples inside the box are kept.
    """
    if box is None:
        return sample_surface(vertices, faces, n, seed, face_mask)
    area = face_areas(vertices, faces)
    if face_mask is not None:
        area = area * face_mask
    total = area.sum()
    if total <= 0:
        return np.empty((0, 3))
    # the share inside the box, estimated from a first draw, sets the oversampling
    probe = sample_surface(vertices, faces, n, seed, face_mask)
    inside = _in_box(probe, box).mean()
    if inside <= 0:
        return np.empty((0, 3))
    factor = min(AOI_OVERSAMPLE, int(np.ceil(1.0 / inside)))
    pts = probe if factor == 1 else sample_surface(vertices, faces, n * factor, seed, face_mask)
    return pts[_in_box(pts, box)][:n]
