"""Area-weighted plane fits from accumulated moments."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Moments:
    """Area moments per region, enough for an exact area-weighted plane fit.

    area (r,), first (r, 3) = ∫x dA, second (r, 3, 3) = ∫x xᵀ dA
    """

    area: np.ndarray
    first: np.ndarray
    second: np.ndarray

    @staticmethod
    def of_faces(triangles: np.ndarray, areas: np.ndarray) -> "Moments":
        """Exact moments of triangles (m, 3, 3)."""
        centre = triangles.mean(axis=1)
        second = (areas / 12.0)[:, None, None] * (
            9.0 * np.einsum("mi,mj->mij", centre, centre) + np.einsum("mki,mkj->mij", triangles, triangles)
        )
        return Moments(areas.copy(), areas[:, None] * centre, second)

    def reduce(self, label: np.ndarray, n: int) -> "Moments":
        """Sum face moments per label (0..n-1)."""
        area = np.bincount(label, weights=self.area, minlength=n)
        first = np.stack([np.bincount(label, weights=self.first[:, d], minlength=n) for d in range(3)], axis=1)
        upper = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
        six = np.stack([np.bincount(label, weights=self.second[:, i, j], minlength=n) for i, j in upper], axis=1)
        second = six[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(n, 3, 3)
        return Moments(area, first, second)


def plane_fit(area, first, second):
    """Area-weighted least-squares planes from moments (broadcasts over leading axes).

    Returns unit normal (..., 3), centroid (..., 3) and RMS distance (...).
    """
    area = np.maximum(np.asarray(area, float), 1e-300)
    mu = first / area[..., None]
    cov = second / area[..., None, None] - mu[..., :, None] * mu[..., None, :]
    w, v = np.linalg.eigh(cov)
    return v[..., :, 0], mu, np.sqrt(np.maximum(w[..., 0], 0.0))
