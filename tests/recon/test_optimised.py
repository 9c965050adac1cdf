"""fdr and sdf on rendered shapes, with short schedules (the defaults are for 300-frame sequences)."""

import numpy as np
import pytest

from showme.recon.base import get_method

from .conftest import RADIUS, box_surface_distance

def relative_rotation_error(P, truth) -> float:
    """Median rotation error (degrees) of poses ``P`` relative to the first view (which removes the
    shared gauge), against ``truth``."""
    from showme.geometry.rotations import geodesic_distance

    return float(np.degrees(np.median([geodesic_distance(P[i][:3, :3] @ P[0][:3, :3].T,
                                                         truth[i][:3, :3] @ truth[0][:3, :3].T)
                                       for i in range(1, len(P))])))


def perturbed(views, rotate):
    """Copies of ``views`` whose pose rotations are ``rotate(i, R)``, and the true ``4x4`` poses."""
    from showme.recon.views import View

    noisy, truth = [], []
    for i, v in enumerate(views.views):
        T = v.cam_from_obj.copy()
        T[:3, :3] = rotate(i, T[:3, :3])
        noisy.append(View(v.fid, v.K, T, v.classes, v.rgb))
        truth.append(v.cam_from_obj)
    return noisy, truth


FAST = {"stages": [[48, 120, 1.0], [64, 120, 0.0]], "rays": 1024, "log_every": 1000}
SDF_FAST = {**FAST, "fine_samples": 16}  # shape tests: 16 sections over the 24-voxel window (one per 1.5 voxels)


# pose tests: a 200-iteration pose pass, then 200 carving iterations with the poses frozen, both at 64
SDF_POSES = {**SDF_FAST, "refine_poses": True, "lr_pose": 2e-3, "pose_pass_iterations": 200,
             "stages": [[64, 200, 0.0]]}


def fast(method: str) -> dict:
    return dict(SDF_FAST if method == "sdf" else FAST)


@pytest.mark.parametrize("method", ["fdr", pytest.param("sdf", marks=pytest.mark.slow)])
def test_optimised_methods_reconstruct_a_sphere(sphere_views, method):
    res = get_method(method, dict(fast(method), refine_poses=False)).reconstruct(sphere_views, None)
    r = np.linalg.norm(res.mesh.vertices, axis=1)
    assert abs(np.median(r) - RADIUS) < 0.002
    assert np.percentile(np.abs(r - RADIUS), 90) < 0.005
    assert res.info["iterations"] == 240 and not res.interrupted


@pytest.mark.parametrize("method", ["fdr", pytest.param("sdf", marks=pytest.mark.slow)])
def test_optimised_methods_reconstruct_a_box(box_views, method):
    res = get_method(method, dict(fast(method), refine_poses=False)).reconstruct(box_views, None)
    d = box_surface_distance(res.mesh.vertices)
    assert np.median(d) < 0.002 and np.percentile(d, 90) < 0.006


@pytest.mark.slow
def test_sdf_pose_refinement_reduces_a_rotation_error(sphere_views, box_views):
    from showme.geometry.rotations import rotvec_to_matrix
    from showme.recon.views import ViewSet

    rng = np.random.default_rng(0)
    noisy, truth = perturbed(box_views, lambda i, R: rotvec_to_matrix(rng.normal(size=3) * np.radians(1.5)) @ R)
    conf = dict(SDF_POSES, pose_knot_frames=1)
    res = get_method("sdf", conf).reconstruct(ViewSet("box", noisy), None)
    before = relative_rotation_error([v.cam_from_obj for v in noisy], truth)
    after = relative_rotation_error([res.refined_poses[v.fid] for v in noisy], truth)
    assert after < 0.8 * before


@pytest.mark.slow
def test_sdf_pose_refinement_on_time_knots_reduces_a_smooth_drift(box_views):
    """Stage-1 errors are drift: a correction piecewise linear in the frame order (a knot every 4 views)
    undoes a smooth rotation drift of up to 2 degrees."""
    from showme.geometry.rotations import rotvec_to_matrix
    from showme.recon.views import ViewSet

    axis = np.array([0.3, -0.8, 0.5]) / np.linalg.norm([0.3, -0.8, 0.5])
    n = len(box_views.views)
    drift = [rotvec_to_matrix(axis * np.radians(2.0) * np.sin(np.pi * i / (n - 1))) for i in range(n)]
    noisy, truth = perturbed(box_views, lambda i, R: R @ drift[i])
    conf = dict(SDF_POSES, pose_knot_frames=4)
    res = get_method("sdf", conf).reconstruct(ViewSet("box", noisy), None)
    before = relative_rotation_error([v.cam_from_obj for v in noisy], truth)
    after = relative_rotation_error([res.refined_poses[v.fid] for v in noisy], truth)
    assert after < 0.8 * before


def test_ctrl_c_keeps_the_surface_reached_so_far(sphere_views, monkeypatch):
    from showme.recon.fdr import FastDiffRendering

    m = get_method("fdr", dict(FAST))
    real = FastDiffRendering.render_loss
    calls = {"n": 0}

    def interrupted_after_50(self, b, progress):
        calls["n"] += 1
        if calls["n"] > 50:
            raise KeyboardInterrupt
        return real(self, b, progress)

    monkeypatch.setattr(FastDiffRendering, "render_loss", interrupted_after_50)
    res = m.reconstruct(sphere_views, None)
    assert res.interrupted and res.info["iterations"] == 50
    r = np.linalg.norm(res.mesh.vertices, axis=1)
    assert abs(np.median(r) - RADIUS) < 0.004
