"""Area-weighted uniform sampling of triangle surfaces (seeded, deterministic)."""

from __future__ import annotations

import numpy as np


def sample_triangles(
    vertices: np.ndarray, faces: np.ndarray, count: int, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` points uniformly distributed over the surface (probability ∝ area).

    Args:
        vertices: ``Vx3``; faces: ``Fx3`` vertex indices.
    Returns:
        points ``count x 3`` and their unit face normals ``count x 3``.
    Raises:
        ValueError: the surface has zero area.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cross = np.cross(b - a, c - a)
    dbl_area = np.linalg.norm(cross, axis=1)
    total = dbl_area.sum()
    if not np.isfinite(total) or total <= 0:
        raise ValueError("the surface has zero area")
    rng = np.random.default_rng(seed)
    cdf = np.cumsum(dbl_area) / total
    idx = np.searchsorted(cdf, rng.random(count), side="right")
    idx = np.minimum(idx, len(F) - 1)
    r1 = np.sqrt(rng.random(count))
    r2 = rng.random(count)
    wa, wb, wc = 1.0 - r1, r1 * (1.0 - r2), r1 * r2
    pts = wa[:, None] * a[idx] + wb[:, None] * b[idx] + wc[:, None] * c[idx]
    with np.errstate(invalid="ignore", divide="ignore"):
        normals = cross[idx] / dbl_area[idx, None]
    normals = np.nan_to_num(normals)
    return pts, normals


def subsample_points(
    points: np.ndarray, normals: np.ndarray | None, count: int, seed: int = 0
) -> tuple[np.ndarray, np.ndarray | None]:
    """A seeded random subset of ``count`` rows (all of them when there are fewer)."""
    points = np.asarray(points, dtype=np.float64)
    if len(points) <= count:
        return points, normals
    idx = np.sort(np.random.default_rng(seed).choice(len(points), size=count, replace=False))
    return points[idx], None if normals is None else np.asarray(normals)[idx]
