"""How well a COLMAP model's bundle adjustment constrains its focal lengths.

The covariance of a camera's refined parameters from the Gauss-Newton approximation of the bundle
adjustment at its optimum (pycolmap's BA covariance: the points eliminated by the Schur complement, the
camera poses and the other cameras marginalised), scaled by the model's own reprojection noise (the
residuals' variance per image coordinate, over the model's degrees of freedom). It says how far the focal
length could move for the same image evidence; systematic errors (a moving hand, masks' edges) are not in
it, so it is a lower bound on the real error.
"""

from __future__ import annotations

import numpy as np


def reprojection_variance(rec) -> tuple[float, int]:
    """The residuals' variance per image coordinate (px^2) over the degrees of freedom of ``rec``'s
    bundle adjustment (2 per observation, less 6 per registered image, 3 per point and 7 for the gauge),
    and the number of observations."""
    ids = list(rec.reg_image_ids())
    sq, n_obs = 0.0, 0
    for i in ids:
        image = rec.images[i]
        obs = [(p.xy, p.point3D_id) for p in image.points2D if p.has_point3D()]
        if not obs:
            continue
        uv = np.array([o[0] for o in obs], dtype=np.float64)
        X = np.array([rec.points3D[o[1]].xyz for o in obs], dtype=np.float64)
        M = np.asarray(image.cam_from_world().matrix())
        Xc = X @ M[:3, :3].T + M[:3, 3]
        proj = np.asarray(image.camera.img_from_cam(Xc), dtype=np.float64)
        ok = np.isfinite(proj).all(axis=1)
        sq += float(((proj[ok] - uv[ok]) ** 2).sum())
        n_obs += int(ok.sum())
    dof = 2 * n_obs - 6 * len(ids) - 3 * len(rec.points3D) + 7
    return (sq / dof if dof > 0 else float("nan")), n_obs


def focal_std(rec, camera_id: int) -> tuple[float, float] | None:
    """The standard deviations (pixels) of camera ``camera_id``'s focal lengths in ``rec`` (a
    ``pycolmap.Reconstruction`` of PINHOLE or SIMPLE_PINHOLE cameras, after its bundle adjustment):
    ``(sigma_fx, sigma_fy)`` (the same twice for one focal length), the principal point held as COLMAP's
    mapper holds it. None when the covariance cannot be estimated (too few observations, a singular
    problem)."""
    import pycolmap

    cam = rec.cameras[camera_id]
    if cam.model.name not in ("PINHOLE", "SIMPLE_PINHOLE"):
        raise ValueError(f"focal_std takes PINHOLE or SIMPLE_PINHOLE cameras, not {cam.model.name}")
    var, n_obs = reprojection_variance(rec)
    if not np.isfinite(var) or n_obs < 10:
        return None
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_focal_length, opts.refine_principal_point, opts.refine_extra_params = True, False, False
    config = pycolmap.BundleAdjustmentConfig()
    for i in rec.reg_image_ids():
        config.add_image(i)
    # the minimal gauge (the first camera's pose and the scale held): a focal length does not depend on it
    config.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
    adjuster = pycolmap.create_default_ceres_bundle_adjuster(opts, config, rec)
    cov = pycolmap.estimate_ba_covariance(pycolmap.BACovarianceOptions(), rec, adjuster)
    if cov is None:
        return None
    block = cov.get_other_params_cov(rec.cameras[camera_id].params)  # the focal part (the rest is held)
    if block is None:
        return None
    d = np.sqrt(np.clip(np.diag(np.asarray(block, dtype=np.float64)), 0, None) * var)
    if not np.isfinite(d).all() or len(d) == 0:
        return None
    return (float(d[0]), float(d[1] if len(d) > 1 else d[0]))
