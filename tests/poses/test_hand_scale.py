"""The metric scale from the hand: the detector's 3-D keypoints scaled to a hand length, and its error."""

import numpy as np
import pytest

from showme.geometry.transforms import make_transform
from showme.geometry.rotations import rotvec_to_matrix
from showme.poses.hand import (HAND_LENGTH_M, HAND_LENGTH_REL_STD, fixed_shape, fixed_shape_track, hand_length,
                               scaled_to_hand_length)
from showme.poses.hybrid import depth_ratio_spread

K = np.array([[450.0, 0, 320.0], [0, 450.0, 180.0], [0, 0, 1]])


def _hand(length: float) -> np.ndarray:
    """21 keypoints (m) of a flat hand whose middle ray (0, 9, 10, 11, 12) measures ``length``."""
    rng = np.random.default_rng(0)
    pts = rng.normal(0, 0.02, (21, 3))
    pts[0] = 0
    seg = length / 4
    for k, j in enumerate((9, 10, 11, 12)):
        pts[j] = [0.0, (k + 1) * seg, 0.0]
    return pts


def _dets(world: np.ndarray, frames: int = 12) -> tuple[dict, list[str], list[np.ndarray]]:
    """Detections of the hand ``world`` (its true size) in ``frames`` views at 40 cm; each frame's 3-D
    keypoints as the detector gives them (another size: 16 cm)."""
    ids = [f"{i:010d}" for i in range(frames)]
    seen = world * (0.16 / hand_length(world))
    dets, poses = {}, []
    for i, f in enumerate(ids):
        T = make_transform(rotvec_to_matrix(np.radians([10.0 * i, 5.0, 0.0])), np.array([0.01 * i, 0.0, 0.4]))
        X = world @ T[:3, :3].T + T[:3, 3]
        dets[f] = {"px": X[:, :2] / X[:, 2:] * K[0, 0] + K[:2, 2], "world": seen - seen.mean(0), "score": 1.0}
        poses.append(T)
    return dets, ids, poses


def test_hand_length_sums_the_middle_ray():
    assert hand_length(_hand(0.19)) == pytest.approx(0.19)


@pytest.mark.parametrize("length", [HAND_LENGTH_M, 0.21])
def test_the_keypoints_are_scaled_to_the_hand_length_and_the_depth_with_them(length):
    """PnP of a hand shape on its 2-D keypoints puts it at the depth where its size fits: the
    detector's 16-cm hand puts a 21-cm hand at 0.16/0.21 of its depth; scaled to the true length the
    depth is the true 40 cm; the mean adult length comes with its uncertainty, a given one with none."""
    true = _hand(0.21)
    dets, ids, poses = _dets(true)
    centre = np.array([(true.mean(0) @ T[:3, :3].T + T[:3, 3])[2] for T in poses])  # the hand's true depth
    raw = fixed_shape_track(dets, ids, lambda f: K, fixed_shape(dets, ids))  # the shape is centred: its depth
    assert np.array([raw[f][2, 3] for f in ids]) == pytest.approx(centre * 0.16 / 0.21, rel=1e-3)
    scaled, info = scaled_to_hand_length(dets, ids, length)
    assert hand_length(fixed_shape(scaled, ids)) == pytest.approx(length)
    assert info["factor"] == pytest.approx(length / 0.16) and info["detector_length_m"] == pytest.approx(0.16)
    assert info["rel_std"] == (HAND_LENGTH_REL_STD if length == HAND_LENGTH_M else 0.0)
    est = fixed_shape_track(scaled, ids, lambda f: K, fixed_shape(scaled, ids))
    assert np.array([est[f][2, 3] for f in ids]) == pytest.approx(centre * length / 0.21, rel=1e-3)
    # 0 keeps the detector's keypoints as they are
    same, info = scaled_to_hand_length(dets, ids, 0.0)
    assert same is dets and info["factor"] == 1.0 and info["rel_std"] is None


def test_depth_ratio_spread_is_the_spread_of_runs_of_frames():
    ids = [f"{i:010d}" for i in range(50)]
    model = {f: make_transform(np.eye(3), np.array([0.0, 0.0, 2.0])) for f in ids}  # the centre 2 units away
    # the hand 0.4 m away in every frame: the scale is 0.2 m a unit, exactly
    hand = {f: make_transform(np.eye(3), np.array([0.0, 0.0, 0.4])) for f in ids}
    assert depth_ratio_spread(model, hand, [0, 0, 0], ids) == pytest.approx(0.0, abs=1e-12)
    # runs of 10 frames 10% off in turn (+, -, +, -, 0): their log medians' standard error
    off = np.repeat([1.1, 0.9, 1.1, 0.9, 1.0], 10)
    hand = {f: make_transform(np.eye(3), np.array([0.0, 0.0, 0.4 * o])) for f, o in zip(ids, off)}
    logs = np.log(np.array([1.1, 0.9, 1.1, 0.9, 1.0]))
    assert depth_ratio_spread(model, hand, [0, 0, 0], ids) == pytest.approx(np.std(logs, ddof=1) / np.sqrt(5))
    assert depth_ratio_spread(model, hand, None, ids) is None and depth_ratio_spread(model, hand, [0, 0, 0], ids[:6]) is None


def test_showme_info_says_where_the_metric_scale_comes_from(tmp_path):
    from showme.data.poses_file import PosesFile, write_poses
    from showme.data.summary import format_poses_file_summary, poses_file_summary

    poses = {f"{i:010d}": np.eye(4) for i in range(3)}
    scale = {"source": "the hand (an adult's mean hand length, 18.3 cm)", "rel_std": 0.0812}
    line = format_poses_file_summary(poses_file_summary(write_poses(
        tmp_path / "p.json", PosesFile("s", "hybrid", poses, True, info={"scale": scale}))))
    assert "metric scale (from the hand (an adult's mean hand length, 18.3 cm), +-8% 1 sd)" in line
    line = format_poses_file_summary(poses_file_summary(write_poses(
        tmp_path / "q.json", PosesFile("s", "sfm", poses, False, info={}))))
    assert "unknown scale" in line and "from" not in line.split("unknown scale")[1]


def test_the_detections_cache_key_has_sleeve_shades_only_when_it_is_on():
    from showme.poses.hand import DetectionSettings

    off = DetectionSettings().detection()
    on = DetectionSettings.from_dict({"sleeve_shades": True}).detection()
    assert "sleeve_shades" not in off and "hand_length_m" not in off  # the caches made before it stay valid
    assert on.pop("sleeve_shades") is True and on == off
