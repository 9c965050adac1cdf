"""Point-cloud registration through Open3D (``open3d-cpu``): FPFH features, RANSAC global registration
on them, and ICP (point-to-point with an optional scale; point-to-plane with a robust kernel over a
shrinking correspondence radius).

Every function takes and returns numpy arrays (``Nx3`` points in one unit, metres in this project;
``4x4`` transforms that map the source into the destination frame); the Open3D objects stay inside.
Open3D's random generator is seeded before each RANSAC, so a call gives the same answer every time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from showme.errors import ShowmeError


def _o3d():
    try:
        import open3d as o3d
    except ImportError as e:  # pragma: no cover - installed by scripts/setup.sh
        raise ShowmeError(f"open3d is not installed ({e})", None, "run scripts/setup.sh (it installs open3d-cpu)") from None
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def point_cloud(points: np.ndarray, normals: np.ndarray | None = None):
    """An Open3D ``PointCloud`` of ``points`` ``Nx3`` (and unit ``normals`` ``Nx3``)."""
    o3d = _o3d()
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64)))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals, dtype=np.float64))
    return pc


def fpfh_features(points: np.ndarray, normals: np.ndarray, radius: float, max_nn: int = 100) -> np.ndarray:
    """``Nx33`` FPFH descriptors (Rusu et al., ICRA 2009) of ``points`` with unit ``normals`` over
    neighbourhoods of ``radius`` (at most ``max_nn`` neighbours)."""
    o3d = _o3d()
    if len(points) == 0:
        return np.zeros((0, 33))
    feat = o3d.pipelines.registration.compute_fpfh_feature(
        point_cloud(points, normals), o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    return np.asarray(feat.data).T.copy()


@dataclass
class Registration:
    """A registration's ``transform`` (``4x4``, source into destination), its ``fitness`` (share of
    source points with a destination point within the inlier distance) and ``inlier_rmse`` (same unit
    as the points)."""

    transform: np.ndarray
    fitness: float
    inlier_rmse: float


def _result(res) -> Registration:
    return Registration(np.asarray(res.transformation, dtype=np.float64).copy(), float(res.fitness),
                        float(res.inlier_rmse))


def ransac_registration(src: np.ndarray, src_feat: np.ndarray, dst: np.ndarray, dst_feat: np.ndarray,
                        inlier_dist: float, iterations: int = 100000, confidence: float = 0.999,
                        edge_ratio: float = 0.9, mutual: bool = False, seed: int = 0) -> Registration:
    """The rigid transform of ``src`` onto ``dst`` without an initial guess: Open3D's
    ``registration_ransac_based_on_feature_matching`` over the nearest neighbours of the descriptors
    (``Nx33``), 3-point hypotheses whose edge lengths agree within ``edge_ratio`` and whose pairs lie
    within ``inlier_dist`` after the fit, at most ``iterations`` (stopping at ``confidence``)."""
    o3d = _o3d()
    reg = o3d.pipelines.registration
    if len(src) < 3 or len(dst) < 3:
        return Registration(np.eye(4), 0.0, float("inf"))
    fs, fd = reg.Feature(), reg.Feature()
    fs.data = np.ascontiguousarray(src_feat.T, dtype=np.float64)
    fd.data = np.ascontiguousarray(dst_feat.T, dtype=np.float64)
    o3d.utility.random.seed(int(seed))
    res = reg.registration_ransac_based_on_feature_matching(
        point_cloud(src), point_cloud(dst), fs, fd, mutual, inlier_dist,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(edge_ratio), reg.CorrespondenceCheckerBasedOnDistance(inlier_dist)],
        reg.RANSACConvergenceCriteria(int(iterations), float(confidence)))
    return _result(res)


def icp_point_to_point(src: np.ndarray, dst, init: np.ndarray | None, max_dist: float | list[float],
                       with_scale: bool = False, iterations: int = 30) -> Registration:
    """Point-to-point ICP of ``src`` onto ``dst`` (``Mx3``, or a :func:`point_cloud` built once) from
    ``init``, pairs within ``max_dist``; a list of distances runs one ICP after the other (coarse to
    fine), ``iterations`` each. With ``with_scale`` the transform is a similarity (Umeyama)."""
    o3d = _o3d()
    reg = o3d.pipelines.registration
    S, D = point_cloud(src), dst if not isinstance(dst, np.ndarray) else point_cloud(dst)
    T = np.eye(4) if init is None else np.asarray(init, dtype=np.float64)
    res = None
    for d in np.atleast_1d(max_dist):
        res = reg.registration_icp(S, D, float(d), T, reg.TransformationEstimationPointToPoint(with_scale),
                                   reg.ICPConvergenceCriteria(max_iteration=int(iterations)))
        T = np.asarray(res.transformation)
    return _result(res)


def shrinking_radii(start: float, final: float, steps: int, levels: int) -> tuple[np.ndarray, int]:
    """A solver's schedule of ``steps`` steps over radii shrinking from ``start`` to ``final`` (one step a
    radius), as ``levels`` radii (geometric, at most ``steps``) of ``steps // levels`` steps each: the
    ``radii`` and ``iterations`` of :func:`icp_point_to_plane`."""
    levels = max(1, min(int(levels), int(steps)))
    return np.geomspace(start, final, levels), max(1, int(steps) // levels)


def icp_point_to_plane(src: np.ndarray, dst, init: np.ndarray | None, radii: np.ndarray | list[float],
                       tukey_k: float | None = None, iterations: int = 1) -> Registration:
    """Point-to-plane ICP of ``src`` onto ``dst`` (a :func:`point_cloud` with normals) from ``init``:
    for each correspondence radius in ``radii`` (e.g. shrinking), ``iterations`` Gauss-Newton steps
    with Tukey's biweight of constant ``tukey_k`` on the point-to-plane residuals (``None``: least
    squares)."""
    o3d = _o3d()
    reg = o3d.pipelines.registration
    S = point_cloud(src)
    est = (reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=float(tukey_k))) if tukey_k
           else reg.TransformationEstimationPointToPlane())
    T = np.eye(4) if init is None else np.asarray(init, dtype=np.float64)
    res = None
    for r in np.atleast_1d(radii):
        res = reg.registration_icp(S, dst, float(r), T, est, reg.ICPConvergenceCriteria(max_iteration=int(iterations)))
        T = np.asarray(res.transformation)
    return _result(res)
