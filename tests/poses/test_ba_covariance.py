"""The focal length's uncertainty from a bundle adjustment, on COLMAP's synthetic models with known noise."""

import numpy as np
import pytest

pycolmap = pytest.importorskip("pycolmap")

from showme.poses.ba_covariance import focal_std, reprojection_variance  # noqa: E402

F_TRUE = 450.0


def _adjusted_model(noise_px: float, seed: int, model: str = "PINHOLE"):
    """A 20-frame synthetic model (300 points) with ``noise_px`` of image noise, its focal length started
    20 px off and refined by a bundle adjustment."""
    o = pycolmap.SyntheticDatasetOptions()
    o.num_rigs, o.num_frames_per_rig, o.num_points3D = 1, 20, 300
    o.sensor_from_rig_translation_stddev = o.sensor_from_rig_rotation_stddev = 0.0
    o.camera_width, o.camera_height = 640, 360
    pinhole = model == "PINHOLE"
    o.camera_model_id = pycolmap.CameraModelId.PINHOLE if pinhole else pycolmap.CameraModelId.SIMPLE_PINHOLE
    o.camera_params = [F_TRUE, F_TRUE, 320.0, 180.0] if pinhole else [F_TRUE, 320.0, 180.0]
    pycolmap.set_random_seed(seed)
    rec = pycolmap.synthesize_dataset(o)
    n = pycolmap.SyntheticNoiseOptions()
    n.point2D_stddev = noise_px
    pycolmap.synthesize_noise(n, rec)
    cam_id = next(iter(rec.cameras.keys()))
    rec.cameras[cam_id].params = [F_TRUE + 20, F_TRUE + 20, 320.0, 180.0] if pinhole else [F_TRUE + 20, 320.0, 180.0]
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_principal_point = False
    config = pycolmap.BundleAdjustmentConfig()
    for i in rec.reg_image_ids():
        config.add_image(i)
    pycolmap.create_default_ceres_bundle_adjuster(opts, config, rec).solve()
    return rec, cam_id


def test_the_reprojection_noise_is_measured():
    for noise in (0.5, 2.0):
        rec, _ = _adjusted_model(noise, seed=0)
        assert np.sqrt(reprojection_variance(rec)[0]) == pytest.approx(noise, rel=0.05)


def test_focal_errors_agree_with_the_reported_uncertainty():
    """Over 16 models the errors of the refined focal lengths, in units of their reported standard
    deviation, have an RMS near 1; the deviation grows with the image noise."""
    z, sigmas = [], {}
    for seed in range(16):
        for noise in (0.5, 2.0):
            rec, cid = _adjusted_model(noise, seed)
            sx, sy = focal_std(rec, cid)
            fx, fy = rec.cameras[cid].params[:2]
            sigmas.setdefault(noise, []).append(sx)
            if noise == 2.0:
                z += [(fx - F_TRUE) / sx, (fy - F_TRUE) / sy]
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.6 < rms < 1.6, rms
    ratio = np.median(np.array(sigmas[2.0]) / np.array(sigmas[0.5]))
    assert ratio == pytest.approx(4.0, rel=0.1)


def test_one_focal_length_gives_one_deviation_and_other_models_are_refused():
    rec, cid = _adjusted_model(1.0, seed=3, model="SIMPLE_PINHOLE")
    sx, sy = focal_std(rec, cid)
    assert sx == sy and 0 < sx < 5
    rec.cameras[cid].model = pycolmap.CameraModelId.SIMPLE_RADIAL
    rec.cameras[cid].params = [F_TRUE, 320.0, 180.0, 0.0]
    with pytest.raises(ValueError, match="PINHOLE"):
        focal_std(rec, cid)
