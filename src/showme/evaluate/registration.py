"""Point-cloud registration for scoring: trimmed ICP (optionally with scale; Open3D's ICP within a
correspondence distance set by the trim) and a coarse global registration (PCA axes, 24
orientations, scale from the RMS radii: the prediction's units need not be the GT's) to start it."""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree

from showme.geometry.clouds import surface_tree
from showme.geometry.transforms import make_sim3, transform_points


def icp(
    src: np.ndarray,
    dst: np.ndarray,
    init: np.ndarray | None = None,
    with_scale: bool = False,
    iterations: int = 60,
    trim: float = 0.9,
    dst_tree: cKDTree | None = None,
    rounds: int = 6,
) -> tuple[np.ndarray, float]:
    """Trimmed point-to-point ICP of ``src`` (``Nx3``) onto ``dst`` (``Mx3``).

    In each of ``rounds`` rounds the correspondence distance is the ``trim`` quantile of the source
    points' nearest-destination distances (robust to partial overlap whatever the units), and
    Open3D's point-to-point ICP (Umeyama, with scale when ``with_scale``) runs
    ``iterations / rounds`` iterations within it. Returns the Sim(3) ``4x4`` mapping src into dst
    and the RMS distance of the ``trim`` closest pairs (same units as the points).
    """
    from showme.geometry.registration import icp_point_to_point, point_cloud

    M = np.eye(4) if init is None else np.asarray(init, dtype=np.float64).copy()
    tree = dst_tree if dst_tree is not None else surface_tree(dst)
    target = point_cloud(dst)
    rounds = max(1, min(rounds, iterations))
    for _ in range(rounds):
        d, _ = tree.query(transform_points(M, src), workers=-1)
        radius = float(np.quantile(d, trim)) if trim < 1 else float(d.max())
        if radius <= 0:
            break
        M = icp_point_to_point(src, target, M, radius, with_scale, max(1, iterations // rounds)).transform
    d, _ = tree.query(transform_points(M, src), workers=-1)
    kept = np.sort(d)[: max(3, int(trim * len(d)))]
    return M, float(np.sqrt(np.mean(kept**2)))


def _proper_axis_rotations() -> list[np.ndarray]:
    """The 24 rotations that map the coordinate axes onto signed coordinate axes."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            P = np.zeros((3, 3))
            for r, (c, s) in enumerate(zip(perm, signs)):
                P[r, c] = s
            if np.linalg.det(P) > 0:
                out.append(P)
    return out


def global_registration(
    src: np.ndarray, dst: np.ndarray, with_scale: bool = True, sample: int = 3000, seed: int = 0
) -> np.ndarray:
    """A coarse Sim(3) from ``src`` to ``dst`` without any initial guess.

    Aligns the principal axes in each of the 24 axis-to-axis orientations,
    scale from the RMS radii (when ``with_scale``), refines each with a short
    ICP on ``sample`` points, and keeps the one with the lowest trimmed RMS.
    """
    rng = np.random.default_rng(seed)
    s_idx = rng.choice(len(src), size=min(sample, len(src)), replace=False)
    d_idx = rng.choice(len(dst), size=min(sample, len(dst)), replace=False)
    S, D = src[s_idx], dst[d_idx]
    ms, md = S.mean(0), D.mean(0)
    _, _, Vs = np.linalg.svd(S - ms, full_matrices=False)
    _, _, Vd = np.linalg.svd(D - md, full_matrices=False)
    Vs = Vs * np.sign(np.linalg.det(Vs))
    Vd = Vd * np.sign(np.linalg.det(Vd))
    scale = 1.0
    if with_scale:
        scale = float(np.sqrt(((D - md) ** 2).sum(1).mean() / max(((S - ms) ** 2).sum(1).mean(), 1e-30)))
    tree = surface_tree(D)
    best, best_rms = np.eye(4), np.inf
    for P in _proper_axis_rotations():
        R = Vd.T @ P @ Vs
        init = make_sim3(scale, R, md - scale * R @ ms)
        M, rms = icp(S, D, init, with_scale=with_scale, iterations=15, dst_tree=tree, rounds=3)
        if rms < best_rms:
            best, best_rms = M, rms
    return best
