import numpy as np
import pytest

from showme.evaluate.rigid import evaluate_rigid, relative_pose_errors, relative_pose_quality
from showme.geometry.rotations import geodesic_distance, rotation_about_axis
from showme.geometry.transforms import camera_center, make_sim3, make_transform
from tests.conftest import random_rotation


def turntable(n=24, radius=0.5, sweep_deg=360.0):
    out = {}
    for k in range(n):
        R = rotation_about_axis([0, 1, 0.2], np.deg2rad(sweep_deg) * k / n)
        out[f"{k:010d}"] = make_transform(R, [0.0, 0.0, radius])
    return out


def in_other_frame(gt, S):
    s = np.cbrt(np.linalg.det(S[:3, :3]))
    return {f: make_transform((T @ S)[:3, :3] / s, (T @ S)[:3, 3] / s) for f, T in gt.items()}


def test_perfect_estimate():
    gt = turntable()
    r = evaluate_rigid(gt, gt, metric_scale=True)
    assert r["rot_err_deg"] == pytest.approx(0, abs=1e-5) and r["trans_err_m"] == pytest.approx(0, abs=1e-9)
    assert r["detection_rate"] == 100.0
    assert all(v == 100.0 for v in r["rel_pose_quality"].values())


def test_unknown_scale_is_aligned_with_a_similarity():
    gt = turntable()
    est = in_other_frame(gt, make_sim3(0.2, rotation_about_axis([1, 0, 0], 1.0), [1.0, 2.0, 3.0]))
    r = evaluate_rigid(est, gt, metric_scale=False)
    assert r["alignment"]["scale"] == pytest.approx(0.2)
    assert r["rot_err_deg"] < 1e-4 and r["trans_err_m"] < 1e-9
    assert r["rel_pose_quality"]["2cm_4deg"] == 100.0
    # the same estimate taken as metric cannot be fixed by a rigid alignment
    assert evaluate_rigid(est, gt, metric_scale=True)["trans_err_m"] > 0.05


def test_one_frame_rotated_15deg():
    # a 30-degree sweep: camera baselines under 0.26 m, so the 15-degree error moves the
    # relative translations by less than 7 cm (within 10 cm, beyond 5 cm)
    gt = turntable(12, sweep_deg=30.0)
    est = dict(gt)
    bad = "0000000004"
    T = est[bad].copy()
    T[:3, :3] = rotation_about_axis([0, 0, 1], np.deg2rad(15)) @ T[:3, :3]
    est[bad] = T
    rot, _ = relative_pose_errors(np.stack([est[f] for f in sorted(gt)]), np.stack([gt[f] for f in sorted(gt)]))
    k = sorted(gt).index(bad)
    assert np.allclose(np.rad2deg(rot[k, np.arange(12) != k]), 15.0, atol=1e-6)
    assert np.allclose(np.rad2deg(rot[np.arange(12) != k, k]), 15.0, atol=1e-6)
    # pairs through that frame: wrong at 10 deg, right at 20 deg when the translation is fine
    est[bad] = make_transform(T[:3, :3], -T[:3, :3] @ camera_center(gt[bad]))  # keep its centre
    r = relative_pose_quality(est, gt)
    n = 12
    through = 2 * (n - 1)
    total = n * (n - 1)
    _, trans = relative_pose_errors(np.stack([est[f] for f in sorted(gt)]), np.stack([gt[f] for f in sorted(gt)]))
    assert r["5cm_10deg"] == pytest.approx(100.0 * (total - through) / total)
    assert r["10cm_20deg"] == 100.0
    assert trans.max() <= 0.1  # the pairs through the frame fail at 10 deg by their rotation alone


def test_missing_frames_count_as_wrong_pairs():
    gt = turntable(10)
    est = dict(gt)
    est["0000000003"] = None
    del est["0000000007"]
    r = evaluate_rigid(est, gt, metric_scale=True)
    assert r["detection_rate"] == 80.0
    assert r["rel_pose_quality"]["2cm_4deg"] == pytest.approx(100.0 * 8 * 7 / 90)
    assert r["rot_err_deg"] == pytest.approx(0, abs=1e-5)


def test_pair_subset_is_seeded_and_close(rng):
    gt = {f"{k:010d}": make_transform(random_rotation(rng), rng.normal(0, 0.05, 3) + [0, 0, 0.5]) for k in range(60)}
    est = {}
    for f, T in gt.items():
        noise = make_transform(rotation_about_axis(rng.normal(size=3), np.deg2rad(abs(rng.normal(0, 3)))),
                               rng.normal(0, 0.01, 3))
        est[f] = noise @ T
    full = relative_pose_quality(est, gt)
    sub1 = relative_pose_quality(est, gt, max_pairs=2000, seed=3)
    sub2 = relative_pose_quality(est, gt, max_pairs=2000, seed=3)
    assert sub1 == sub2 and sub1["subset"] and not full["subset"]
    for key in ("2cm_4deg", "5cm_10deg", "10cm_20deg"):
        assert abs(sub1[key] - full[key]) < 4.0


def test_relative_errors_match_direct_computation(rng):
    n = 7
    E = np.stack([make_transform(random_rotation(rng), rng.normal(size=3)) for _ in range(n)])
    G = np.stack([make_transform(random_rotation(rng), rng.normal(size=3)) for _ in range(n)])
    rot, trans = relative_pose_errors(E, G, scale=1.3)
    for j in range(n):
        for i in range(n):
            Qe = E[j] @ np.linalg.inv(E[i])
            Qg = G[j] @ np.linalg.inv(G[i])
            assert rot[j, i] == pytest.approx(geodesic_distance(Qe[:3, :3], Qg[:3, :3]), abs=1e-6)
            assert trans[j, i] == pytest.approx(np.linalg.norm(1.3 * Qe[:3, 3] - Qg[:3, 3]), abs=1e-9)
