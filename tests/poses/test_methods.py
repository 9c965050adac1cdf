"""Stage-1 methods on a synthetic sequence with exact GT."""

import json
import shutil

import numpy as np
import pytest

from showme.data import open_sequence
from showme.data.poses_file import read_poses
from showme.errors import ShowmeError
from showme.evaluate.rigid import evaluate_rigid
from showme.geometry.rotations import geodesic_distance
from showme.poses.base import get_method, method_names
from showme.masks import MaskSource
from showme.poses.run import estimate_poses


def test_registry():
    assert {"gt", "hand", "hand-median", "hand-fixed", "hand-smooth"} <= set(method_names())
    with pytest.raises(ShowmeError, match="unknown pose method"):
        get_method("posebert")
    with pytest.raises(ShowmeError, match="unknown setting"):
        get_method("hand", {"nope": 1})


def test_gt_round_trip_and_reuse(hand_seq, tmp_path):
    pf, path = estimate_poses(hand_seq, "gt", tmp_path / "gt.json")
    back = read_poses(path, expected_sequence=pf.sequence)
    seq = open_sequence(hand_seq)
    assert all(np.allclose(back.poses[f], seq.gt_pose(f)) for f in seq.frame_ids)
    mtime = path.stat().st_mtime_ns
    estimate_poses(hand_seq, "gt", path)  # same settings: reused, not rewritten
    assert path.stat().st_mtime_ns == mtime


def _relative_rotation_errors(pf, seq):
    gt = seq.gt_poses()
    fr = [f for f in seq.frame_ids if pf.poses.get(f) is not None]
    out = []
    for a, b in zip(fr[:-1], fr[1:]):
        Qe = pf.poses[b][:3, :3] @ pf.poses[a][:3, :3].T
        Qg = gt[b][:3, :3] @ gt[a][:3, :3].T
        out.append(np.rad2deg(geodesic_distance(Qe, Qg)))
    return np.array(out)


def test_hand_fixed_recovers_relative_poses_loosely(hand_seq, tmp_path):
    seq = open_sequence(hand_seq)
    pf, path = estimate_poses(hand_seq, "hand-fixed", tmp_path / "hf.json")
    assert pf.metric_scale and pf.num_estimated >= 0.7 * len(seq)
    errs = _relative_rotation_errors(pf, seq)
    assert np.median(errs) < 5.0, np.median(errs)
    res = evaluate_rigid(pf.poses, seq.gt_poses(), metric_scale=True)
    assert res["rel_pose_quality"]["10cm_20deg"] > 30.0, res["rel_pose_quality"]
    # the detector's keypoints were written beside the poses, in the camera frame
    joints = json.loads(path.with_name("hf.joints.json").read_text())
    assert joints["format"] == "showme.joints" and len(joints["joints"]) == len(seq)


def test_hand_handles_frames_without_a_hand(hand_seq, tmp_path):
    seq_dir = tmp_path / hand_seq.name
    shutil.copytree(hand_seq, seq_dir)
    from PIL import Image

    blank = [5, 6, 7]
    seq = open_sequence(seq_dir)
    for k in blank:
        fid = seq.frame_ids[k]
        Image.fromarray(np.full((360, 640, 3), 128, np.uint8)).save(seq.rgb_path(fid))
    pf, _ = estimate_poses(seq_dir, "hand", tmp_path / "h.json")
    assert all(pf.poses[seq.frame_ids[k]] is None for k in blank)
    assert pf.num_estimated >= 0.6 * len(seq)
    smooth, _ = estimate_poses(seq_dir, "hand-smooth", tmp_path / "hs.json")
    assert smooth.num_estimated == len(seq)  # gaps filled
    assert evaluate_rigid(smooth.poses, seq.gt_poses(), metric_scale=True)["detection_rate"] == 100.0


def test_background_masks_locate_the_hand_object(hand_seq):
    """The static-background masks locate the hand-object: their box overlaps the GT box, which is what
    the detector's crop needs."""
    from showme.poses.detector import mask_roi

    seq = open_sequence(hand_seq)
    src = MaskSource(seq, "background")
    ious = []
    for fid in seq.frame_ids[::5]:
        a, b = mask_roi(src(fid)), mask_roi(np.isin(seq.mask(fid), (1, 2)))
        ix = max(0, min(a[2], b[2]) - max(a[0], b[0])) * max(0, min(a[3], b[3]) - max(a[1], b[1]))
        union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - ix
        ious.append(ix / union)
    assert np.median(ious) > 0.4, ious


def test_repaired_background_gives_closer_masks_than_the_median(hand_seq):
    """Where the hand-object stays (the middle of a short clip) the median background is its own colour and
    the masks grow a blob; the repaired background (masks/static_background.py) removes it: mean IoU against the
    GT masks 0.92 against 0.68 for the plain median on this clip (one run)."""
    from showme.masks.background import fit_background

    seq = open_sequence(hand_seq)
    scores = {}
    for est in ("median", "modes"):
        model = fit_background(seq, estimator=est)
        scores[est] = np.mean([(lambda g, m: (g & m).sum() / (g | m).sum())(np.isin(seq.mask(f), (1, 2)),
                                                                            model.mask(seq.rgb(f)))
                               for f in seq.frame_ids[::5]])
    assert scores["modes"] > 0.85 and scores["modes"] > scores["median"] + 0.1, scores
    with pytest.raises(ShowmeError, match="background estimator"):
        fit_background(seq, estimator="mean")


def test_static_video_is_refused(hand_seq, tmp_path):
    seq_dir = tmp_path / "static"
    (seq_dir / "rgb").mkdir(parents=True)
    seq = open_sequence(hand_seq)
    img = seq.rgb(seq.frame_ids[0])
    from PIL import Image

    for fid in seq.frame_ids[:10]:
        Image.fromarray(img).save(seq_dir / "rgb" / f"{fid}.png")
    with pytest.raises(ShowmeError, match="hardly change"):
        MaskSource(open_sequence(seq_dir), "background")


def test_cli_poses_and_evaluate_hand(hand_seq, tmp_path):
    from typer.testing import CliRunner

    from showme.cli import app

    runner = CliRunner()
    out = tmp_path / "p.json"
    r = runner.invoke(app, ["poses", str(hand_seq), "--method", "hand-fixed", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["method"] == "hand-fixed" and summary["estimated"] > 0
    r = runner.invoke(app, ["evaluate", "hand", "--pred", str(out.with_name("p.joints.json")), "--gt", str(hand_seq),
                            "--json"])
    assert r.exit_code == 0, r.output
    h = json.loads(r.stdout)
    assert h["detection_rate"] > 50 and h["pa_mpjpe_mm"] < 40
    r = runner.invoke(app, ["poses", str(hand_seq), "--method", "nope"])
    assert r.exit_code == 2 and "unknown pose method" in r.stderr
