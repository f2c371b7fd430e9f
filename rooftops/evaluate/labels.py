"""``rooftops evaluate``: scores of a segmentation against ground truth.

Two comparisons:

- :func:`evaluate_labels` — per-face ground-truth roof-plane labels (a
  ``.npy`` array in face order, or a PLY whose faces carry an integer
  property).  When the labelled mesh has the same faces as the predicted one
  its labels and (clean) geometry are used directly; otherwise labels move
  to the predicted faces by closest point (reconstructed meshes).  Scores:
  those of :func:`rooftops.evaluate.metrics.plane_scores`, plus the area-weighted Rand
  index over the faces that are roof in the truth or the prediction.
- :func:`face_states` — per face: in its matched plane, wrong, missed or not
  roof (the colours of ``evaluation.png``).

The thesis's comparison of detected and manually counted planes is
:mod:`rooftops.evaluate.counts`; the report files (``evaluation.json``,
``evaluation.md``, ``evaluation.png``) are written by
:func:`rooftops.evaluate.report.write_report`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rooftops import __version__
from rooftops.config import EvaluateConfig
from rooftops.core.planes import Moments, plane_fit
from rooftops.core.plyio import read_ply
from rooftops.core.topology import face_centres, face_normals
from rooftops.evaluate.metrics import plane_scores, rand_index
from rooftops.export.segmentation import ResultsError, read_outdir_roofs


class EvaluationError(ValueError):
    """The inputs of an evaluation are missing or inconsistent; the message names the file."""


#: the most cells of the (true x predicted planes) overlap table an evaluation builds (8 bytes each)
MAX_TABLE = 50_000_000


@dataclass
class Predicted:
    """A ``rooftops segment`` OUTDIR: the mesh (world coordinates), roof plane per face, roofs.json."""

    path: Path
    vertices: np.ndarray
    faces: np.ndarray
    roof_plane: np.ndarray
    roofs: dict


def read_outdir(outdir) -> Predicted:
    """Read and check an OUTDIR of ``rooftops segment`` (this version's format)."""
    from rooftops.core.mesh import MeshError

    outdir = Path(outdir)
    if not outdir.is_dir():
        raise EvaluationError(f"{outdir}: not a folder (expected the OUTDIR of 'rooftops segment')")
    roofs = read_roofs(outdir)
    ply = outdir / "segments.ply"
    try:
        mesh = read_ply(ply)
        vertices, faces, roof_plane = mesh.vertices, mesh.faces, mesh.face_label("roof_plane")
    except (MeshError, KeyError) as exc:
        raise EvaluationError(str(exc).strip("'\"")) from None
    if len(roof_plane) != len(faces):
        raise EvaluationError(f"{ply}: {len(roof_plane)} roof_plane values for {len(faces)} faces")
    check_labels(roof_plane, f"{ply}: face property 'roof_plane'")
    return Predicted(outdir, vertices, faces, roof_plane, roofs)


def plane_normals(vertices: np.ndarray, faces: np.ndarray, label: np.ndarray) -> dict[int, list]:
    """Area-weighted least-squares plane normal of each label >= 0: {label: (3,)}."""
    on = label >= 0
    if not on.any():
        return {}
    ids, inv = np.unique(label[on], return_inverse=True)
    _, area = face_normals(vertices, faces[on])
    mom = Moments.of_faces(vertices, faces[on], area).reduce(inv, len(ids))
    normal, _, _ = plane_fit(mom.area, mom.first, mom.second)
    return {int(i): n for i, n in zip(ids, normal)}


def check_labels(label: np.ndarray, what: str) -> None:
    """Refuse plane ids below -1 (-1 alone marks "not a roof plane"), naming ``what`` and the first such face.

    Any other integer id is accepted, however large: every table of the
    evaluation is sized by the number of distinct ids, never by their values.
    """
    bad = label < -1
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise EvaluationError(f"{what}: {int(bad.sum())} id(s) below -1 (face {i}: {int(label[i])}); plane ids are "
                              "0 or more, -1 marks a face on no roof plane")


@dataclass
class Truth:
    """Ground truth on the predicted faces: label (m,), face areas (m,), plane normals, how it got there."""

    label: np.ndarray
    area: np.ndarray
    normals: dict
    source: dict


def read_roofs(folder) -> dict:
    try:
        return read_outdir_roofs(folder)
    except ResultsError as exc:
        raise EvaluationError(str(exc)) from None


def read_truth(path, pred: Predicted, config: EvaluateConfig) -> Truth:
    """Ground-truth roof-plane labels for the faces of ``pred``.

    ``path``: ``.npy`` (m,) ints in the predicted mesh's face order, or a
    PLY with the integer face property ``config.label_property``.
    """
    path = Path(path)
    m = len(pred.faces)
    _, pred_area = face_normals(pred.vertices, pred.faces)
    if not path.exists():
        raise EvaluationError(f"{path}: label file not found")
    if path.suffix.lower() == ".npy":
        try:
            label = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise EvaluationError(f"{path}: not a NumPy .npy array ({exc})") from None
        if label.ndim != 1 or not np.issubdtype(label.dtype, np.integer):
            raise EvaluationError(f"{path}: expected a 1-D integer array, got shape {label.shape} of {label.dtype}")
        if len(label) != m:
            raise EvaluationError(f"{path}: {len(label)} labels for the {m} faces of {pred.path / 'segments.ply'}")
        label = label.astype(np.int64)
        check_labels(label, str(path))
        return Truth(label, pred_area, plane_normals(pred.vertices, pred.faces, label), {"labels": str(path), "transfer": "none"})
    if path.suffix.lower() != ".ply":
        raise EvaluationError(f"{path}: labels must be a .npy array or a .ply mesh with a face property")
    from rooftops.core.mesh import MeshError

    try:
        gt = read_ply(path)
        gt_vertices, gt_faces, gt_label = gt.vertices, gt.faces, gt.face_label(config.label_property)
    except (MeshError, KeyError) as exc:
        raise EvaluationError(str(exc).strip("'\"")) from None
    if len(gt_label) != len(gt_faces):
        raise EvaluationError(f"{path}: {len(gt_label)} {config.label_property} values for {len(gt_faces)} faces")
    check_labels(gt_label, f"{path}: face property {config.label_property!r}")
    normals = plane_normals(gt_vertices, gt_faces, gt_label)
    if gt_faces.shape == pred.faces.shape and np.array_equal(gt_faces, pred.faces):
        # the same mesh (perhaps with clean vertex positions): areas of the labelled geometry
        offset = np.linalg.norm(face_centres(gt_vertices, gt_faces) - face_centres(pred.vertices, pred.faces), axis=1)
        _no_overlap(path, pred, offset, config.transfer_max_distance)
        _, area = face_normals(gt_vertices, gt_faces)
        return Truth(gt_label, area, normals, {"labels": str(path), "transfer": "none"})
    label, distance = transfer_labels(gt_vertices, gt_faces, gt_label, pred.vertices, pred.faces, config.transfer_max_distance)
    _no_overlap(path, pred, distance, config.transfer_max_distance)
    source = {
        "labels": str(path), "transfer": "closest point",
        "max_distance": config.transfer_max_distance,
        "median_distance": float(np.median(distance)), "p90_distance": float(np.percentile(distance, 90)),
        "faces_beyond_max_distance": int((distance > config.transfer_max_distance).sum()),
    }
    return Truth(label, pred_area, normals, source)


def _no_overlap(path, pred: Predicted, distance: np.ndarray, max_distance: float) -> None:
    """Refuse ground truth none of whose faces lies within ``max_distance`` of a predicted face (another frame)."""
    if len(distance) and not (distance <= max_distance).any():
        raise EvaluationError(
            f"{path}: no face of {pred.path / 'segments.ply'} lies within transfer_max_distance ({max_distance:g}) "
            f"of the labelled mesh (nearest {float(distance.min()):.4g}, median {float(np.median(distance)):.4g} mesh "
            "units): the meshes do not overlap (another frame or another building?); nothing to score")


def transfer_labels(src_vertices, src_faces, src_label, dst_vertices, dst_faces, max_distance: float):
    """Label (m_dst,) of the source face closest to each destination face's centroid.

    Faces farther than ``max_distance`` from the source surface get -1.
    Returns the labels and the distances (m_dst,).  Uses Open3D's ray-casting
    scene (a BVH) for the closest-point queries.
    """
    import open3d as o3d

    centre = src_vertices.min(axis=0)  # float32 precision near the data
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor((src_vertices - centre).astype(np.float32)), o3d.core.Tensor(src_faces.astype(np.uint32))
    )
    query = (face_centres(dst_vertices, dst_faces) - centre).astype(np.float32)
    hit = scene.compute_closest_points(o3d.core.Tensor(query))
    prim = hit["primitive_ids"].numpy().astype(np.int64)
    distance = np.linalg.norm(hit["points"].numpy() - query, axis=1)
    label = src_label[prim]
    return np.where(distance <= max_distance, label, -1), distance


def evaluate_labels(outdir, labels, config: EvaluateConfig = EvaluateConfig()) -> dict:
    """Per-plane scores of OUTDIR's roof planes against ground-truth labels."""
    pred = read_outdir(outdir)
    truth = read_truth(labels, pred, config)
    n_truth, n_pred = (len(np.unique(x[x >= 0])) for x in (truth.label, pred.roof_plane))
    if n_truth * n_pred > MAX_TABLE:
        raise EvaluationError(
            f"{labels}: {n_truth} distinct true plane ids against {n_pred} predicted planes on {len(pred.faces)} faces: "
            f"the overlap table would hold {n_truth * n_pred:.3g} cells (at most {MAX_TABLE:.0e}); "
            "are these plane labels (not face or vertex ids)?")
    pred_normals = plane_normals(pred.vertices, pred.faces, pred.roof_plane)
    scores = plane_scores(
        truth.label, pred.roof_plane, truth.area,
        overlap=config.overlap, relation=config.relation, large_plane_area=config.large_plane_area,
        truth_normals=truth.normals, pred_normals=pred_normals,
    )
    roofish = (truth.label >= 0) | (pred.roof_plane >= 0)
    scores["rand_index"] = rand_index(truth.label[roofish], pred.roof_plane[roofish], truth.area[roofish]) if roofish.any() else 1.0
    b = pred.roofs["building"]
    return {
        "rooftops_version": __version__,
        "kind": "labels",
        "predicted": str(pred.path),
        "truth": truth.source,
        "faces": int(len(pred.faces)),
        "roof_type": b["roof_type"],
        "exact_count": scores["n_truth"] == scores["n_pred"],
        "scores": scores,
        "_faces": (pred, truth),  # for the picture; not written
    }


# --- per-face states (the picture of a label evaluation) ----------------------------

MATCHED, WRONG, MISSED, NOT_ROOF = 0, 1, 2, 3
STATE_COLOURS = np.array([[60, 170, 75], [215, 50, 40], [245, 150, 30], [175, 175, 175]], dtype=np.uint8)


def face_states(truth: np.ndarray, pred: np.ndarray, matches: list) -> np.ndarray:
    """(m,) per face: MATCHED (in the matched partner of its true plane), WRONG
    (predicted roof elsewhere), MISSED (true roof, predicted not roof), NOT_ROOF."""
    # the matched partner of each face's true plane (-2: none), through the sorted matched ids: no
    # table is sized by the ids' values (they may be as large as 1e12)
    truth = np.asarray(truth, dtype=np.int64)
    ids = np.array([m["truth"] for m in matches], dtype=np.int64)
    partner = np.array([m["pred"] for m in matches], dtype=np.int64)
    order = np.argsort(ids)
    ids, partner = ids[order], partner[order]
    want = np.full(len(truth), -2, dtype=np.int64)
    if len(ids):
        k = np.minimum(np.searchsorted(ids, truth), len(ids) - 1)
        hit = (truth >= 0) & (ids[k] == truth)
        want[hit] = partner[k[hit]]
    state = np.full(len(truth), NOT_ROOF, dtype=np.int64)
    state[(pred >= 0) | (truth >= 0)] = WRONG
    state[(truth >= 0) & (pred < 0)] = MISSED
    state[(pred >= 0) & (pred == want)] = MATCHED
    return state
