"""Feature-preserving mesh denoising for noisy (photogrammetric) meshes.

Bilateral filtering of face normals (Zheng et al., "Bilateral normal filtering
for mesh denoising", TVCG 2011) over the faces that share a vertex, followed
by the vertex update of Sun et al. (2007) that moves vertices to agree with
the filtered normals.  It is not part of the thesis's method: on a noisy mesh
every edge looks "sharp" to a dihedral-angle test, so the sharp-feature
stage needs normals with the noise taken out.  In ``auto`` mode it runs only
on meshes whose median dihedral angle shows such noise; clean meshes pass
through unchanged.  The output keeps the input vertices; only the geometry
used for analysis is filtered.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .config import DenoiseConfig
from .topology import dihedral_angles, face_normals, topology, vertex_face_matrix


def median_dihedral_deg(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Median unsigned dihedral angle over manifold edges, in degrees."""
    normals, _ = face_normals(vertices, faces)
    topo = topology(faces)
    beta = np.abs(dihedral_angles(normals, vertices, faces, topo))[topo.manifold]
    return float(np.degrees(np.median(beta))) if len(beta) else 0.0


def denoise_mesh(vertices: np.ndarray, faces: np.ndarray, config: DenoiseConfig, scale: float):
    """Return (filtered vertices (n, 3), info dict)."""
    med = median_dihedral_deg(vertices, faces)
    apply = config.mode == "on" or (config.mode == "auto" and med > config.auto_threshold_deg)
    info = {"applied": bool(apply), "median_dihedral_deg": med}
    if not apply:
        return vertices, info
    n, m = len(vertices), len(faces)
    vf = vertex_face_matrix(faces, n)
    ff = (vf.T @ vf).tocoo()  # faces sharing at least one vertex (incl. itself)
    i, j = ff.row, ff.col
    normals, areas = face_normals(vertices, faces)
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
    # vertex update: x_i += 1/|F_i| sum_f n_f (n_f . (c_f - x_i))
    rows, cols = vf.nonzero()
    degree = np.bincount(rows, minlength=n).astype(float)
    x = vertices.copy()
    for _ in range(config.vertex_iterations):
        c = x[faces].mean(axis=1)
        proj = np.einsum("ij,ij->i", normals[cols], c[cols] - x[rows])
        step = np.zeros_like(x)
        np.add.at(step, rows, normals[cols] * proj[:, None])
        x = x + step / np.maximum(degree, 1)[:, None]
    info["filtered_median_dihedral_deg"] = median_dihedral_deg(x, faces)
    return x, info
