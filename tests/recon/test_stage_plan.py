"""Stages with their own settings, and sdf's pose pass (poses refined first, then frozen while it carves)."""

import numpy as np
import pytest

from showme.errors import ShowmeError
from showme.recon.base import get_method

SMALL = {"rays": 512, "log_every": 1000}
SDF_SMALL = {**SMALL, "fine_samples": 8}


def test_a_stage_override_applies_to_that_stage_only(sphere_views):
    """``lr_sdf`` 0 for a stage leaves the field where the hull put it; without the override the same
    iterations move it; the method's configuration is its own again afterwards."""
    start = get_method("fdr", dict(SMALL, stages=[[32, 0, 0.0]]))
    start.reconstruct(sphere_views, None)
    frozen = get_method("fdr", dict(SMALL, stages=[[32, 30, 0.0, {"lr_sdf": 0.0}]]))
    frozen.reconstruct(sphere_views, None)
    moved = get_method("fdr", dict(SMALL, stages=[[32, 30, 0.0]]))
    moved.reconstruct(sphere_views, None)
    assert np.array_equal(frozen.grid.sdf_volume(), start.grid.sdf_volume())
    assert np.abs(moved.grid.sdf_volume() - start.grid.sdf_volume()).max() > 1e-4
    assert frozen.conf.lr_sdf == moved.conf.lr_sdf > 0


def test_each_stage_decays_its_step_by_its_own_lr_decay(sphere_views, monkeypatch):
    """A stage's ``lr_decay`` applies to that stage: a stage without one keeps a constant SDF step even
    after a stage that decays (sdf's carving after its pose pass is the reverse case)."""
    from showme.recon.row_tables import RowAdam

    steps = []
    real = RowAdam.step

    def record(self, *a, **k):
        steps.append(self.param_groups[0]["lr"])
        return real(self, *a, **k)

    monkeypatch.setattr(RowAdam, "step", record)
    m = get_method("fdr", dict(SMALL, lr_decay=1.0, stages=[[32, 10, 0.0, {"lr_decay": 0.1}], [32, 10, 0.0]]))
    m.reconstruct(sphere_views, None)
    first, second = np.array(steps[:10]), np.array(steps[10:])
    assert len(steps) == 20
    assert first[-1] == pytest.approx(0.1 * first[0]) and np.all(np.diff(first) < 0)
    assert np.all(second == first[0])  # the configuration's lr_decay 1: no decay
    steps.clear()
    m = get_method("fdr", dict(SMALL, lr_decay=0.1, stages=[[32, 10, 0.0, {"lr_decay": 1.0}], [32, 10, 0.0]]))
    m.reconstruct(sphere_views, None)
    first, second = np.array(steps[:10]), np.array(steps[10:])
    assert np.all(first == first[0])
    assert second[0] == pytest.approx(first[0]) and second[-1] == pytest.approx(0.1 * first[0])


def test_an_unknown_setting_in_a_stage_is_a_clear_error(sphere_views):
    with pytest.raises(ShowmeError, match="lr_sfd"):
        get_method("fdr", dict(SMALL, stages=[[32, 10, 0.0, {"lr_sfd": 0.0}]])).reconstruct(sphere_views, None)


def test_sdf_plans_a_pose_pass_only_when_it_refines_poses():
    pass_conf = {"window_voxels": 3.0}
    m = get_method("sdf", {"stages": [[96, 500, 1.0]], "pose_pass_iterations": 300, "pose_pass": pass_conf})
    plan = m.stage_plan()
    assert plan == [(96, 300, 1.0, pass_conf), (96, 500, 1.0, {"lr_decay": 1.0})]  # carving_after_pass
    own = get_method("sdf", {"stages": [[96, 500, 1.0, {"lr_decay": 0.5}]], "carving_after_pass": {"lr_decay": 1.0,
                                                                                                    "w_mask": 0.2}})
    assert own.stage_plan()[1] == (96, 500, 1.0, {"lr_decay": 0.5, "w_mask": 0.2})  # the stage's own win
    assert m.pose_stage_count(plan) == 1
    fixed = get_method("sdf", {"stages": [[96, 500, 1.0]], "refine_poses": False})
    assert fixed.stage_plan() == [(96, 500, 1.0, {})]
    no_pass = get_method("sdf", {"stages": [[64, 100, 0.0], [96, 500, 0.0]], "pose_pass_iterations": 0})
    assert len(no_pass.stage_plan()) == 2 and no_pass.pose_stage_count(no_pass.stage_plan()) == 1


def test_sdf_poses_do_not_move_after_the_pose_pass(box_views, monkeypatch):
    """The poses at the end of the pose pass (snapshotted when the carving stage begins) are the poses
    written, and the pass did move them; the sharpness restarts at the carving stage's own value."""
    from showme.recon.sdf import NeuSGrid

    snapshots, sharpness = [], []
    real = NeuSGrid.begin_stage

    def snapshot(self, changed):
        snapshots.append(self.poses.refined().copy())
        real(self, changed)
        sharpness.append(float(self.log_s.detach().exp()) * self.grid.lat.voxel)

    monkeypatch.setattr(NeuSGrid, "begin_stage", snapshot)
    conf = dict(SDF_SMALL, refine_poses=True, lr_pose=2e-3, pose_knot_frames=1, pose_pass_iterations=20,
                stages=[[32, 20, 0.0]])
    m = get_method("sdf", conf)
    res = m.reconstruct(box_views, None)
    assert len(snapshots) == 1
    moved = max(np.abs(snapshots[0][i] - v.cam_from_obj).max() for i, v in enumerate(box_views.views))
    assert moved > 1e-5
    for i, v in enumerate(box_views.views):
        np.testing.assert_array_equal(res.refined_poses[v.fid], snapshots[0][i])
    assert abs(sharpness[0] - m.conf.init_sharpness) < 1e-4  # 0.5 per voxel, not the pass's 2


def test_a_stage_runs_with_its_own_settings_object_and_the_methods_stay(sphere_views):
    m = get_method("fdr", {"stages": [[24, 3, 0.0, {"lr_decay": 0.5}], [24, 3, 0.0]], "rays": 64,
                             "coarse_samples": 16})
    before = m.conf
    seen = []
    real = type(m).begin_stage

    def spy(self, changed):
        seen.append((self.stage.lr_decay, changed))
        real(self, changed)

    type(m).begin_stage = spy
    try:
        m.reconstruct(sphere_views, None)
    finally:
        type(m).begin_stage = real
    assert m.conf is before and m.conf.lr_decay == 1.0
    assert seen == [(1.0, True)]  # the second stage: the method's own settings, changed from the first's
