import numpy as np

from showme.geometry.rotations import geodesic_distance, rotation_about_axis
from showme.geometry.transforms import make_transform
from showme.poses.smoothing import smooth_poses


def test_smoother_rejects_outliers_fills_gaps_and_reduces_noise():
    rng = np.random.default_rng(0)
    frames = [f"{i:010d}" for i in range(60)]
    gt = {f: make_transform(rotation_about_axis([0, 1, 0.2], 0.03 * i), [0.01 * np.sin(i / 9), 0, 0.5])
          for i, f in enumerate(frames)}
    noisy = {}
    for i, f in enumerate(frames):
        R = rotation_about_axis(rng.normal(size=3), np.deg2rad(2.0)) @ gt[f][:3, :3]
        noisy[f] = make_transform(R, gt[f][:3, 3] + rng.normal(0, 0.004, 3))
    noisy[frames[20]] = make_transform(rotation_about_axis([1, 0, 0], np.deg2rad(60)) @ gt[frames[20]][:3, :3],
                                       gt[frames[20]][:3, 3])
    for k in (30, 31, 32):
        noisy[frames[k]] = None
    out, n_out = smooth_poses(noisy, frames)
    assert n_out == 1 and all(out[f] is not None for f in frames)

    def err(P, f):
        return np.rad2deg(geodesic_distance(P[f][:3, :3], gt[f][:3, :3]))

    kept = [f for f in frames if noisy[f] is not None and f != frames[20]]
    assert np.mean([err(out, f) for f in kept]) < 0.7 * np.mean([err(noisy, f) for f in kept])
    assert err(out, frames[20]) < 5 and max(err(out, frames[k]) for k in (30, 31, 32)) < 5
