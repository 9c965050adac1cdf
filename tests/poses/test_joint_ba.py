"""The joint bundle adjustment (SfM points, hand keypoints, pose-graph links, smooth motion) on
problems with a known answer."""

import numpy as np

from showme.geometry.rotations import geodesic_distance
from showme.geometry.transforms import invert, make_transform
from showme.poses.hybrid import triangulate_keypoints
from showme.poses.joint_ba import JointBAConfig, Observations, joint_bundle_adjust, log_rotation, rodrigues

K = np.array([[500.0, 0, 320], [0, 500, 180], [0, 0, 1]])


def _trajectory(F=90):
    a = np.linspace(0, 2.0, F)
    R = rodrigues(np.stack([0.3 * np.sin(a), a, 0 * a], 1))
    t = np.stack([0.02 * np.sin(a), 0 * a, 0.45 + 0 * a], 1)
    return np.stack([make_transform(r, x) for r, x in zip(R, t)])


def _project(T, X):
    Xc = X @ T[:3, :3].T + T[:3, 3]
    return np.stack([500 * Xc[:, 0] / Xc[:, 2] + 320, 500 * Xc[:, 1] / Xc[:, 2] + 180], 1)


def _rot_err(A, B):
    return np.rad2deg(geodesic_distance(A[:, :3, :3], B[:, :3, :3]))


def _perturb(T, rng, deg=4.0, m=0.01):
    out = T.copy()
    out[:, :3, :3] = rodrigues(rng.normal(0, np.deg2rad(deg), (len(T), 3))) @ T[:, :3, :3]
    out[:, :3, 3] += rng.normal(0, m, (len(T), 3))
    return out


def test_rodrigues_and_log_are_inverse():
    rng = np.random.default_rng(0)
    w = rng.normal(0, 1.0, (50, 3))
    assert np.allclose(log_rotation(rodrigues(w)), w * (np.linalg.norm(w, axis=1, keepdims=True) < np.pi), atol=1e-9)
    R = rodrigues(w)
    assert np.allclose(np.einsum("nij,nkj->nik", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(rodrigues(np.zeros((1, 3)))[0], np.eye(3))


def test_sfm_and_hand_observations_recover_the_poses_and_reject_a_wrong_detection():
    rng = np.random.default_rng(1)
    T = _trajectory()
    F = len(T)
    pts = rng.normal(0, 0.03, (200, 3))
    shape = rng.normal(0, 0.04, (21, 3))
    sf, sp, suv = [], [], []
    for f in range(F):
        if 30 <= f < 50:  # SfM misses these frames: the hand and the motion carry them
            continue
        vis = rng.choice(len(pts), 40, replace=False)
        sf += [f] * 40
        sp += list(vis)
        suv.append(_project(T[f], pts[vis]) + rng.normal(0, 0.5, (40, 2)))
    hand_uv = np.stack([_project(T[f], shape) + rng.normal(0, 3.0, (21, 2)) for f in range(F)])
    hand_uv[5] = rng.uniform(0, 600, (21, 2))  # a wrong detection
    hand_uv[60] = np.nan  # no detection
    obs = Observations(np.array(sf), np.array(sp), np.vstack(suv), pts + rng.normal(0, 0.002, pts.shape), hand_uv,
                       shape + rng.normal(0, 0.003, shape.shape), np.tile(K, (F, 1, 1)))
    T0 = _perturb(T, rng)
    P, shape_out, info = joint_bundle_adjust(T0, obs, JointBAConfig(max_nfev=60))
    before, after = _rot_err(T0, T), _rot_err(P, T)
    assert after.mean() < 0.35 * before.mean(), (before.mean(), after.mean())
    assert after[30:50].mean() < 2.0  # frames without SfM
    assert info["round0"]["hand_outlier_frames"] >= 1  # frame 5's detection
    assert np.sqrt(np.mean(np.sum((shape_out - shape) ** 2, axis=1))) < 0.005


def test_pose_graph_links_recover_a_trajectory():
    rng = np.random.default_rng(2)
    T = _trajectory(60)
    i = np.arange(59)
    j = i + 1
    M = np.stack([T[a] @ invert(T[b]) for a, b in zip(i, j)])  # exact cam_i_from_cam_j
    F = len(T)
    obs = Observations(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 3)),
                       np.full((F, 21, 2), np.nan), np.zeros((21, 3)), np.tile(K, (F, 1, 1)), i, j, M)
    T0 = _perturb(T, rng, 3.0, 0.005)
    T0[0] = T[0]  # the links fix the motion; the first pose the gauge (held by the smooth prior only)
    P, _, _ = joint_bundle_adjust(T0, obs, JointBAConfig(max_nfev=80))
    # compare relative motions (the gauge is free)
    rel_est = np.stack([P[a] @ invert(P[0]) for a in range(F)])
    rel_gt = np.stack([T[a] @ invert(T[0]) for a in range(F)])
    assert np.median(_rot_err(rel_est, rel_gt)) < 0.5
    assert _rot_err(np.stack([T0[a] @ invert(T0[0]) for a in range(F)]), rel_gt).mean() > 2.0


def test_triangulate_keypoints_finds_the_shape():
    rng = np.random.default_rng(3)
    T = _trajectory(40)
    shape = rng.normal(0, 0.04, (21, 3))
    uv = np.stack([_project(t, shape) + rng.normal(0, 1.0, (21, 2)) for t in T])
    uv[3] += 80.0  # one frame badly off: down-weighted
    uv[7, 4] = np.nan
    X = triangulate_keypoints(T, uv, np.tile(K, (len(T), 1, 1)))
    assert np.abs(X - shape).max() < 0.004
    few = np.full_like(uv, np.nan)
    few[:3] = uv[:3]
    assert triangulate_keypoints(T, few, np.tile(K, (len(T), 1, 1))) is None
