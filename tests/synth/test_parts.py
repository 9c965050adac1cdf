"""Pieces of the generator: hand model, grasp fitting, motion, presets, sensor effects."""

import numpy as np
import pytest

from showme.synth.generate import GRASP_TYPES, preset
from showme.synth.trajectory import MotionConfig, object_trajectory


def test_bench_preset_is_balanced():
    cfg = preset("bench")
    from showme.synth.objects import load_object

    sizes = [load_object(s.object).size_class for s in cfg.specs]
    assert cfg.sequences == 12 and len(cfg.specs) == 12 and cfg.frames == 300
    assert sizes.count("small") == 6 and sizes.count("large") == 6
    assert [s.texture_class for s in cfg.specs].count("textured") == 6
    assert all([s.grasp_type for s in cfg.specs].count(g) == 4 for g in GRASP_TYPES)
    assert len({tuple(sorted(s.hand_shape.items())) for s in cfg.specs}) >= 4


def test_motion_is_smooth_sees_every_side_and_pauses():
    rng = np.random.default_rng(0)
    cfg = MotionConfig()
    T = object_trajectory(300, np.array([0.0, -1.0, 0.0]), cfg, rng)
    R = T[:, :3, :3]
    # per-frame rotation angle: bounded (smooth, realistic speed) and sometimes ~0 (pauses)
    rel = np.einsum("nji,njk->nik", R[:-1], R[1:])
    ang = np.rad2deg(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert ang.max() < 6.0 and np.percentile(ang, 5) < 0.2
    # the camera direction in the object frame covers all around the object
    view = np.einsum("nji,j->ni", R, [0.0, 0.0, -1.0])
    az = np.degrees(np.arctan2(view[:, 0], view[:, 2]))
    hist, _ = np.histogram(az, bins=8, range=(-180, 180))
    assert (hist > 0).sum() >= 6
    # the object stays in front of the camera, near the optical axis
    assert np.all(T[:, 2, 3] > 0.3) and np.all(np.abs(T[:, :2, 3]) < 0.1)


def test_hand_flexion_curls_towards_the_palm():
    from showme.synth.hand import AnnyHand, HandPose

    h = AnnyHand()
    open_ = h.forward(HandPose(np.zeros((5, 3))))["keypoints"]
    flex = np.zeros((5, 3))
    flex[1:] = np.deg2rad(40)
    closed = h.forward(HandPose(flex))["keypoints"]
    tips = [8, 12, 16, 20]
    assert np.all(closed[tips, 0] < open_[tips, 0] - 0.02)  # palm faces -x
    assert np.allclose(closed[0], open_[0]) and open_.shape == (21, 3)


@pytest.mark.parametrize("grasp", GRASP_TYPES)
def test_grasps_touch_without_penetrating(grasp):
    from showme.synth.grasp import fit_grasp
    from showme.synth.hand import AnnyHand
    from showme.synth.objects import load_object

    g = fit_grasp(AnnyHand(), load_object("006_mustard_bottle").mesh, grasp, np.random.default_rng(3))
    assert g.penetration_mm <= 0.5 and len(g.contacts) >= 3, g.summary()


def test_sensor_effects():
    from showme.synth.render import NoiseBank, motion_blur, realsense_depth_noise

    rng = np.random.default_rng(0)
    bank = NoiseBank(rng, 60, 80)
    depth = np.full((60, 80), 0.5, np.float32)
    depth[:, :40] = 0.0
    noisy = realsense_depth_noise(depth, bank)
    fg = noisy[:, 45:][noisy[:, 45:] > 0]
    assert np.all(noisy[:, :40] == 0) and 0.0002 < np.std(fg) < 0.003 and (noisy[:, 45:] == 0).mean() < 0.05
    assert (noisy[:, 39:41] == 0).mean() > 0.3  # holes at the depth edge
    rgba = np.zeros((40, 40, 4), np.uint8)
    rgba[18:22, 18:22] = 255
    blurred = motion_blur(rgba, np.array([10.0, 0.0]))
    assert (blurred[..., 3] > 0).sum() > (rgba[..., 3] > 0).sum() and blurred[5, 20, 3] == 0
