"""Normal-cycle curvature on analytic surfaces (>= 20,000 vertices)."""

from dataclasses import asdict

import numpy as np
import pytest

from rooftops.config import CurvatureConfig, SharpConfig
from rooftops.core.mesh import Mesh
from rooftops.core.topology import topology
from rooftops.segment.s3_sharp import sharp_features
from rooftops.segment.s4_curvature import curvature_tensor


def run(v, f, config=CurvatureConfig()):
    t = topology(f)
    scale = np.median(np.linalg.norm(v[t.edges[:, 0]] - v[t.edges[:, 1]], axis=1))
    mesh = Mesh(v, f, scale=scale)
    s = sharp_features(mesh, angle_deg=SharpConfig().angle_deg)
    return curvature_tensor(mesh, sharp_edges=s.edge, **asdict(config)), scale


def sphere(radius=2.0):
    import trimesh

    m = trimesh.creation.icosphere(6, radius=radius)  # 40,962 vertices
    return np.asarray(m.vertices), np.asarray(m.faces)


def cylinder(radius=2.0, nt=400, nz=100, length=8.0, jitter=0.0, seed=0):
    th = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    z = np.linspace(0, length, nz)
    T, Z = np.meshgrid(th, z)
    T[1::2] += np.pi / nt  # staggered rows: a non-aligned triangulation
    if jitter:
        rng = np.random.default_rng(seed)
        T = T + rng.uniform(-jitter, jitter, T.shape) * 2 * np.pi / nt
    v = np.stack([radius * np.cos(T), radius * np.sin(T), Z], -1).reshape(-1, 3)
    idx = np.arange(nt * nz).reshape(nz, nt)
    a, b, c, d = idx[:-1], np.roll(idx[:-1], -1, 1), idx[1:], np.roll(idx[1:], -1, 1)
    f = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)])
    return v, f


def plane(n=150, seed=0):
    rng = np.random.default_rng(seed)
    from scipy.spatial import Delaunay

    xy = np.concatenate([rng.uniform(0, 10, size=(n * n, 2)), [[0, 0], [10, 0], [10, 10], [0, 10]]])
    tri = Delaunay(xy)
    return np.c_[xy, np.zeros(len(xy))], tri.simplices


@pytest.mark.parametrize("neighbourhood", ["geodesic", "ring"])
def test_sphere(neighbourhood):
    R = 2.0
    v, f = sphere(R)
    c, _ = run(v, f, CurvatureConfig(neighbourhood=neighbourhood))
    assert len(v) >= 20_000
    assert np.median(np.abs(c.k_min * R - 1)) <= 0.05
    assert np.median(np.abs(c.k_max * R - 1)) <= 0.05
    # the normal-direction eigenvector is the surface normal
    assert np.median(np.abs(np.einsum("ij,ij->i", c.normal, v / R))) > 0.999


def test_cylinder_values_and_directions():
    R = 2.0
    v, f = cylinder(R, jitter=0.3)
    c, _ = run(v, f)
    inner = (v[:, 2] > 1.0) & (v[:, 2] < 7.0)  # away from the open ends
    assert inner.sum() >= 20_000
    assert np.median(np.abs(c.k_max[inner] * R - 1)) <= 0.05
    assert np.median(np.abs(c.k_min[inner])) * R <= 0.05
    axis_err = np.degrees(np.arccos(np.clip(np.abs(c.d_min[inner, 2]), 0, 1)))
    circ = np.stack([-v[inner, 1], v[inner, 0], np.zeros(inner.sum())], 1) / R
    circ_err = np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", c.d_max[inner], circ)), 0, 1)))
    assert np.median(axis_err) <= 5 and np.median(circ_err) <= 5


def test_plane_is_flat():
    v, f = plane()
    c, scale = run(v, f)
    assert len(v) >= 20_000
    assert np.median(np.abs(c.k_max)) * scale < 1e-9


def test_agrees_with_meshlab_principal_curvatures():
    """Cross-check against pymeshlab's principal curvature (quadric fitting) on a cylinder."""
    import pymeshlab

    R = 2.0
    v, f = cylinder(R)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=f))
    values = []
    for which in ("Min Curvature", "Max Curvature"):  # meshlab's sign convention may differ from ours
        ms.compute_curvature_principal_directions_per_vertex(method="Quadric Fitting", curvcolormethod=which)
        values.append(np.abs(ms.current_mesh().vertex_scalar_array()))
    ml = np.maximum(*values)
    c, _ = run(v, f)
    inner = (v[:, 2] > 1.0) & (v[:, 2] < 7.0)
    ours = np.abs(c.k_max[inner])
    assert np.median(np.abs(ours - ml[inner]) / ml[inner]) < 0.05
