"""Shared fixtures: synthetic building meshes with exact plane labels, built in code."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"

#: faces requested per test building (each comes out at >= 50,000)
TEST_FACES = 70_000
NOISE = 0.005  # 0.5 % of the building size


@functools.lru_cache(maxsize=None)
def building(archetype: str, noise: float = 0.0, seed: int = 1):
    from rooftops.synth.buildings import building_mesh

    return building_mesh(archetype, target_faces=TEST_FACES, seed=seed, noise=noise)


@functools.lru_cache(maxsize=None)
def segmented(archetype: str, noise: float = 0.0, seed: int = 1):
    from rooftops.segment.pipeline import segment_mesh

    b = building(archetype, noise, seed)
    return segment_mesh(b.vertices, b.faces)


def plane_scores(b, segment: np.ndarray, clean_vertices=None):
    """Number of segments lying mostly on true roof planes, and per true plane
    the share of its area in its best-matching segment.

    Areas are those of the clean geometry (noise inflates triangle areas).
    """
    from rooftops.core.topology import face_normals

    _, area = face_normals(b.vertices if clean_vertices is None else clean_vertices, b.faces)
    k = int(segment.max()) + 1
    table = np.zeros((k, b.n_planes + 1))
    np.add.at(table, (segment, b.plane + 1), area)
    on_roof = int((table.argmax(axis=1) >= 1).sum())
    cover = table[:, 1:].max(axis=0) / table[:, 1:].sum(axis=0)
    return on_roof, cover


@pytest.fixture
def tmp_out(tmp_path):
    return tmp_path / "out"
