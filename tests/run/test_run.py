"""`showme run`: a video the test encodes from a synthetic sequence, in; a coloured mesh, poses, masks
and a report, out; reruns reuse the stages; bad videos give a message and their exit code."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from showme.cli import app
from showme.errors import ShowmeError
from showme.run.pipeline import EXIT_NO_HAND, EXIT_STATIC, RunConfig, run_pipeline

runner = CliRunner()
FPS = 12.0  # 60 frames = 5 s of the generator's motion: about one turn of the object
# a wide-angle camera (0.7 x the release camera's focal length, a 91 deg horizontal field of view, the object
# held 0.7 x as far away), so that the default intrinsics (70 deg) are 45% off and perspective is strong
FOCAL_SCALE = 0.7


def _write_video(path, frames, fps=FPS):
    import cv2

    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    for f in frames:
        vw.write(cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2BGR))
    vw.release()
    return path


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    """A 60-frame 480x270 mp4 of a synthetic sequence (cracker box, power grasp, photo background) seen by a
    wide-angle camera."""
    from showme.data import open_sequence
    from showme.synth.generate import HAND_SHAPES, SequenceSpec, SynthConfig, generate_dataset

    d = tmp_path_factory.mktemp("video")
    cfg = SynthConfig(sequences=1, frames=60, width=480, height=270, fps=FPS, depth_noise=False, motion_blur=False,
                      background="photo",
                      focal_scale=FOCAL_SCALE, specs=[SequenceSpec("003_cracker_box", "textured", "power", HAND_SHAPES[0], 1, 0)])
    (seq_dir,) = generate_dataset(d / "data", cfg)
    seq = open_sequence(seq_dir)
    return _write_video(d / "video.mp4", [seq.rgb(f) for f in seq.frame_ids]), seq


def _hand_length(seq) -> float:
    """The person's hand length (m, from the GT keypoints), given to the runs as a user who measured it would:
    the mesh's metric scale otherwise comes from an adult's mean hand (18.3 cm +- 7%), and at F@5mm that
    prior's error, not the intrinsics, would decide the comparison below (this video's hand is smaller)."""
    from showme.evaluate.hand import gt_hand_length

    return round(gt_hand_length(seq.gt_joints(), every=10), 4)


def _fscore(out, seq, free_scale: bool = False) -> float:
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction

    rec = json.loads((out / "run.json").read_text())
    metric = rec["stages"]["poses"]["metric_scale"]
    # the mesh is in the frame of the estimated poses: scored after a global registration refined by ICP
    # (with a scale too for a mesh without metric scale, or with free_scale: the shape alone)
    r = evaluate_reconstruction(out / "mesh.ply", seq.ho_mesh(), ReconEvalConfig(
        align="icp", icp_scale=free_scale or not metric, pred_units="m" if metric else "none", samples=50_000))
    return r["fscore_5mm"]


def _rotation_error(out, seq) -> float:
    """Mean rotation error (degrees) of the run's poses against the GT (the 60 frames are imported 1:1)."""
    from showme.data.poses_file import read_poses
    from showme.evaluate.rigid import evaluate_rigid

    pf = read_poses(out / "poses.json")
    est = dict(zip(seq.frame_ids, (pf.poses[f] for f in sorted(pf.poses))))
    return evaluate_rigid(est, seq.gt_poses(), metric_scale=pf.metric_scale)["rot_err_deg"]


@pytest.fixture(scope="module")
def default_run(video, tmp_path_factory):
    """``showme run`` (vh) of the video with no intrinsics given: (output folder, run record, F@5mm, rotation
    error in degrees)."""
    path, seq = video
    out = tmp_path_factory.mktemp("default_run") / "out"
    rec = run_pipeline(path, out, RunConfig(recon="vh", preview=False, poses_conf={"hand_length_m": _hand_length(seq)}))
    f, rot = _fscore(out, seq), _rotation_error(out, seq)
    print(f"\nshowme run, no intrinsics given ({rec['stages']['intrinsics']['source']}): "
          f"rotation error {rot:.1f} deg, F@5mm {f:.1f}%")
    return out, rec, f, rot


@pytest.mark.slow
def test_video_in_mesh_out_and_rerun_reuses(video, default_run):
    path, seq = video
    out, rec, f, rot = default_run
    st = rec["stages"]
    assert st["import"]["frames"] == 60 and st["masks"]["source"].startswith("static-background")
    assert st["intrinsics"]["source"].startswith(("default", "refined"))
    assert st["poses"]["posed"] == 60 and st["poses"]["metric_scale"] is True
    for name in ("mesh.ply", "mesh.glb", "poses.json", "index.html", "figures/turntable_mesh.png",
                 "figures/frames_masks.png", "figures/camera_path.png"):
        assert (out / name).is_file(), name
    assert len(list((out / "sequence" / "masks").glob("*.png"))) == 60
    import trimesh

    mesh = trimesh.load(out / "mesh.ply", process=False)
    colours = np.asarray(mesh.visual.vertex_colors)[:, :3]
    assert colours.std() > 5  # coloured from the frames, not one flat grey
    # metric scale from the hand: about the size of the scan (cracker box and hand, ~25 cm)
    assert 0.1 < np.ptp(mesh.vertices, axis=0).max() < 0.6
    # `pytest tests/run -s`: F@5mm 47.9-49.9%, rotation error 6.1-6.3 deg (with three development runs); 48.5%,
    # 6.2 deg with the hand's length given (2026-12-24)
    assert f > 30
    assert rot < 15
    # the decompose stage: done (its files and figures there), or failed with its reason and the mesh kept
    if st["decompose"]["status"] == "done":
        for name in ("decompose/object.ply", "decompose/hand.obj", "decompose/contacts.json",
                     "figures/decompose_frames.png", "figures/decompose_turntable.png"):
            assert (out / name).is_file(), name
    else:
        assert st["decompose"]["status"] == "failed" and st["decompose"]["error"]
    again = run_pipeline(path, out, RunConfig(recon="vh", preview=False, poses_conf={"hand_length_m": _hand_length(seq)}))
    assert again["stages"]["mesh"]["seconds"] == st["mesh"]["seconds"]  # nothing redone
    assert again["stages"]["decompose"] == st["decompose"]


@pytest.mark.slow
def test_true_intrinsics_give_better_poses(video, default_run, tmp_path):
    path, seq = video
    K = seq.intrinsics()
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "--recon", "vh", "--no-preview",
                            "--fx", str(K.fx), "--fy", str(K.fy), "--cx", str(K.cx), "--cy", str(K.cy),
                            "--hand-length-cm", str(100 * _hand_length(seq))])
    assert r.exit_code == 0, r.output
    rec = json.loads((out / "run.json").read_text())
    assert rec["stages"]["intrinsics"]["source"] == "given"
    assert rec["config"]["hand_length_m"] == pytest.approx(_hand_length(seq))
    assert rec["stages"]["poses"]["scale_from_prior"] is False and "hand length given" in rec["stages"]["poses"]["scale"]
    assert rec["stages"]["intrinsics"]["fx"] == pytest.approx(K.fx)
    f, rot = _fscore(out, seq), _rotation_error(out, seq)
    f0, rot0 = default_run[2], default_run[3]
    shape, shape0 = _fscore(out, seq, free_scale=True), _fscore(default_run[0], seq, free_scale=True)
    print(f"\nshowme run, true intrinsics: rotation error {rot:.1f} deg, F@5mm {f:.1f}% ({shape:.1f}% with "
          f"ICP's scale) (no intrinsics given: {rot0:.1f} deg, {f0:.1f}% ({shape0:.1f}%))")
    # `pytest tests/run -m slow -s` (2026-12-24, the hand's length given): rotation error 1.5 against 6.2 deg,
    # F@5mm with ICP's scale 53.8 against 52.1%; the metric F@5mm 36.6 against 48.5%: the hand's scale, 15%
    # and 10% too large (its reported error +-11-12%), decides that one, and before the hand-length prior the
    # two errors cancelled (57.2-58.4 against 47.9-49.9% in four earlier runs); through --hand-length-cm
    # (2026-12-24, f217ab6): 2.4 against 6.0 deg, 54.9 against 54.1% with ICP's scale, 32.7 against 53.6% metric
    assert rot < rot0 and shape > 30 and f > 30


def test_unreadable_video(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00\x01not a video" * 100)
    r = runner.invoke(app, ["run", str(bad), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and "cannot open the video" in r.output and "broken.mp4" in r.output


def test_video_without_a_hand(tmp_path):
    from skimage import data as skdata

    bg = skdata.astronaut()[:270, :480]
    frames = []
    for k in range(20):  # a red disc moving over a photograph: motion, but no hand
        f = bg.copy()
        yy, xx = np.mgrid[:270, :480]
        f[(yy - 135) ** 2 + (xx - 100 - 12 * k) ** 2 < 40 ** 2] = (220, 30, 30)
        frames.append(f)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(_write_video(tmp_path / "nohand.mp4", frames)), "--out", str(out)])
    assert r.exit_code == EXIT_NO_HAND and "no hand found" in r.output
    assert len(list((out / "sequence" / "rgb").glob("*.png"))) == 20  # the import is kept
    assert json.loads((out / "run.json").read_text())["stages"]["masks"]["status"] == "failed"


def test_mostly_static_video(video, tmp_path):
    _, seq = video
    still = seq.rgb(seq.frame_ids[10])
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(_write_video(tmp_path / "still.mp4", [still] * 20)), "--out", str(out),
                            "--recon", "vh"])
    assert r.exit_code == EXIT_STATIC and "hardly change" in r.output
    assert (out / "sequence" / "import.json").is_file()


def test_run_sfm_settings_reach_sfm_and_the_hybrids_unless_the_user_set_them():
    from showme.poses.base import get_method
    from showme.poses.sfm import VIDEO_SFM
    from showme.run.pipeline import _sfm_settings, video_method
    from showme.poses.base import REGISTRY

    # the run's methods take their video preset unless the user named a preset
    assert video_method("hybrid", REGISTRY) == "hybrid-video" and video_method("sfm", REGISTRY) == "sfm-video"
    assert video_method("hybrid-rgb", REGISTRY) == "hybrid-rgb" and video_method("hand-fixed", REGISTRY) == "hand-fixed"
    assert _sfm_settings("sfm", {}, True) == {"static_filter": True}
    assert _sfm_settings("sfm", {"static_filter": False}, True)["static_filter"] is False
    conf = _sfm_settings("hybrid-video", {"sfm.abs_pose_min_num_inliers": 40}, True)
    hybrid = get_method("hybrid-video", conf).conf
    assert hybrid.sfm == {**VIDEO_SFM, "static_filter": True, "abs_pose_min_num_inliers": 40}
    # the sequence's own masks: no static-pixel filter; a method without SfM is left alone
    assert get_method("hybrid", _sfm_settings("hybrid", {}, False)).conf.sfm["static_filter"] is False
    assert _sfm_settings("hybrid", {"sfm": {"static_filter": True}}, False) == {"sfm": {"static_filter": True}}
    assert _sfm_settings("hand-fixed", {"x": 1}, True) == {"x": 1}
    # the filter the user set for the poses' SfM, in any of its spellings, is the focal-length run's too
    from showme.run.pipeline import _user_static_filter

    assert _user_static_filter({}) is None and _user_static_filter({"sfm": {"max_num_features": 9}}) is None
    for conf in ({"static_filter": False}, {"sfm.static_filter": False}, {"sfm": {"static_filter": False}}):
        assert _user_static_filter(conf) is False




def test_a_stage_key_changes_with_a_methods_defaults_not_only_with_the_users_settings(monkeypatch):
    from showme.recon.sdf import NeuSGrid
    from showme.run.pipeline import method_settings, stage_key

    assert method_settings("recon", "sdf-video", {})["stages"] == [[192, 400, 0.0]]
    assert method_settings("recon", "sdf-video", {"stages": [[64, 10, 0.0]]})["stages"] == [[64, 10, 0.0]]
    assert method_settings("poses", "hybrid", {"sfm.static_filter": True})["sfm"]["static_filter"] is True

    def key():
        return stage_key("upstream", method="sdf-video", conf={}, settings=method_settings("recon", "sdf-video", {}))

    before = key()
    assert key() == before
    # a new version whose preset runs other iterations: the run's mesh is computed again, not reused
    monkeypatch.setitem(NeuSGrid.presets, "video", {**NeuSGrid.presets["video"], "stages": [[192, 999, 0.0]]})
    assert key() != before


def test_the_poses_stage_reuses_the_intrinsics_stages_sfm_only_when_its_focal_length_was_kept(tmp_path):
    from showme.run.pipeline import RunRecord, _reused_sfm

    kept = tmp_path / "poses_sfm_focal.json"
    kept.write_text("{}")
    rec = RunRecord(tmp_path, RunConfig())
    rec.data["stages"]["intrinsics"] = {"status": "done", "sfm_file": str(kept)}
    assert _reused_sfm("hybrid-video", {"sfm.static_filter": True}, rec) == {"sfm.static_filter": True,
                                                                            "sfm_file": str(kept)}
    # the user's own sfm settings, a method that does not take the file, or no kept run: sfm runs again
    assert "sfm_file" not in _reused_sfm("hybrid-video", {"sfm.features": "xfeat"}, rec)
    assert "sfm_file" not in _reused_sfm("hybrid-video", {"sfm": {"overlap": 5}}, rec)
    assert "sfm_file" not in _reused_sfm("sfm-video", {}, rec)
    assert "sfm_file" not in _reused_sfm("hand-fixed", {}, rec)
    rec.data["stages"]["intrinsics"] = {"status": "done", "sfm_file": None}
    assert _reused_sfm("hybrid-video", {}, rec) == {}
    kept.unlink()
    rec.data["stages"]["intrinsics"] = {"status": "done", "sfm_file": str(kept)}
    assert _reused_sfm("hybrid-video", {}, rec) == {}


def test_a_hand_length_given_reaches_the_poses_and_a_wrong_one_is_refused(tmp_path, monkeypatch, capsys):
    from showme.data.poses_file import PosesFile
    from showme.run import pipeline
    from showme.run.pipeline import RunRecord, _poses, check_hand_length

    check_hand_length(None, "sfm-video")
    check_hand_length(0.185, "hybrid-video")
    check_hand_length(0.185, "hand-fixed")
    for wrong, words in ((18.5, "1850 cm is not a person's"), (0.0019, "0.19 cm is not a person's")):
        with pytest.raises(ShowmeError, match=words):
            check_hand_length(wrong, "hybrid-video")
    with pytest.raises(ShowmeError, match="takes no metric scale from the hand"):
        check_hand_length(0.185, "sfm-video")
    # from the command line: refused before anything is imported (metres given where centimetres are asked)
    r = runner.invoke(app, ["run", str(tmp_path / "any.mp4"), "--out", str(tmp_path / "out"), "--hand-length-cm",
                            "0.185"])
    assert r.exit_code == 2 and "is not a person's" in r.output and "--hand-length-cm 18.5" in r.output
    assert not (tmp_path / "out" / "sequence").exists()

    seen = []

    def estimate(seq, method, path, conf, force):
        seen.append(dict(conf))
        given = conf.get("hand_length_m") is not None
        scale = {"source": "the hand", "rel_std": 0.02 if given else 0.07,
                 "hand_scale": {"rel_std": 0.0 if given else 0.07}}
        return PosesFile("s", method, {"0": np.eye(4)}, True, info={"scale": scale}), path

    monkeypatch.setattr("showme.poses.run.estimate_poses", estimate)
    for length, prior in ((0.195, False), (None, True)):
        rec = RunRecord(tmp_path / str(length), RunConfig(hand_length_m=length))
        _poses(None, tmp_path, RunConfig(hand_length_m=length), rec, "k", "hybrid-video")
        assert seen[-1].get("hand_length_m") == length
        assert rec.stage("poses")["scale_from_prior"] is prior
        assert ("give --hand-length-cm" in capsys.readouterr().out) is prior
    # the hand methods keep their scaling in info itself
    from showme.run.pipeline import scale_from_prior

    assert scale_from_prior(PosesFile("s", "hand-fixed", {}, True, info={"hand_scale": {"rel_std": 0.07}}))
    assert not scale_from_prior(PosesFile("s", "hand-fixed", {}, True, info={"hand_scale": {"rel_std": 0.0}}))
    assert not scale_from_prior(PosesFile("s", "sfm", {}, False, info={}))
    # a length the user set for the method itself wins over the run's
    _poses(None, tmp_path, RunConfig(hand_length_m=0.195, poses_conf={"hand_length_m": 0.17}), rec, "k", "hybrid-video")
    assert seen[-1]["hand_length_m"] == 0.17
    assert pipeline.HAND_LENGTH_RANGE_M[0] < 0.15 and pipeline.HAND_LENGTH_RANGE_M[1] > 0.22
