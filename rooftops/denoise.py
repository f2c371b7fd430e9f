"""Feature-preserving normal filtering for noisy (photogrammetric) meshes.

Bilateral filtering of face normals (Zheng et al., "Bilateral normal filtering
for mesh denoising", TVCG 2011) over the faces that share a vertex.  The
filtered normals drive the sharp-edge test and the
curvature tensor, while plane fits keep the measured vertex positions
(moving vertices to match the normals, as Sun et al. 2007 do, folds
triangles at this noise level).  It is not part of the thesis's method: on a noisy mesh
every edge looks "sharp" to a dihedral-angle test, so the sharp-feature
stage needs normals with the noise taken out.  In ``auto`` mode it runs only
on meshes whose median dihedral angle shows such noise; clean meshes pass
through unchanged.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .config import DenoiseConfig
from .topology import dihedral_angles, face_normals, topology, vertex_face_matrix


def _median_dihedral(normals, vertices, faces) -> float:
    topo = topology(faces)
    beta = np.abs(dihedral_angles(normals, vertices, faces, topo))[topo.manifold]
    return float(np.degrees(np.median(beta))) if len(beta) else 0.0


def median_dihedral_deg(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Median unsigned dihedral angle over manifold edges, in degrees."""
    return _median_dihedral(face_normals(vertices, faces)[0], vertices, faces)


def filter_normals(vertices: np.ndarray, faces: np.ndarray, config: DenoiseConfig, scale: float):
    """Face normals for the analysis: (m, 3) unit normals and an info dict.

    The geometric normals when the mesh is clean (or ``mode`` is off),
    bilateral-filtered ones when it is noisy.
    """
    normals, areas = face_normals(vertices, faces)
    med = _median_dihedral(normals, vertices, faces)
    apply = config.mode == "on" or (config.mode == "auto" and med > config.auto_threshold_deg)
    info = {"applied": bool(apply), "median_dihedral_deg": med}
    if not apply:
        return normals, info
    n, m = len(vertices), len(faces)
    vf = vertex_face_matrix(faces, n)
    ff = (vf.T @ vf).tocoo()  # faces sharing at least one vertex (incl. itself)
    i, j = ff.row, ff.col
    centre = vertices[faces].mean(axis=1)
    ds2 = np.einsum("ij,ij->i", centre[i] - centre[j], centre[i] - centre[j])
    ws = areas[j] * np.exp(-ds2 / (2.0 * (config.sigma_spatial * scale) ** 2))
    for it in range(config.normal_iterations):
        if it < config.presmooth_iterations:
            w = ws
        else:
            dn2 = np.einsum("ij,ij->i", normals[i] - normals[j], normals[i] - normals[j])
            w = ws * np.exp(-dn2 / (2.0 * config.sigma_normal**2))
        mat = sp.csr_matrix((w, (i, j)), shape=(m, m))
        normals = mat @ normals
        normals /= np.maximum(np.linalg.norm(normals, axis=1), 1e-300)[:, None]
    info["filtered_median_dihedral_deg"] = _median_dihedral(normals, vertices, faces)
    return normals, info
