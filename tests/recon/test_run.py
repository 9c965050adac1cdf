"""`showme reconstruct` / showme.recon.run on a sequence folder: files, skipped frames, reuse, errors."""

import json
import shutil

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from showme.cli import app
from showme.data import open_sequence
from showme.data.layout import mask_path
from showme.data.poses_file import PosesFile, read_poses, write_poses
from showme.errors import ShowmeError
from showme.recon.run import reconstruct, refined_poses_path, settings_path

runner = CliRunner()


def test_vh_on_a_sequence_skips_frames_without_pose_and_reuses(full_seq, tmp_path):
    seq = open_sequence(full_seq)
    out = tmp_path / "vh.ply"
    result, path = reconstruct(seq, "gt", "vh", out=out, conf={"resolution": 64})
    assert result is not None and path == out and out.is_file()
    rec = json.loads(settings_path(out).read_text())
    assert rec["views"] == len(seq.frame_ids) - 1 and rec["skipped_no_pose"] == 1
    assert rec["settings"]["conf"]["resolution"] == 64 and rec["mask_source"] == "sequence"
    mesh = trimesh.load(out)
    assert mesh.is_watertight
    gt = seq.ho_mesh()
    # in the frame of the GT poses, about the size of the scan (these 160x90 frames see it from a small arc,
    # and the arm, labelled apart, hides parts of it: no tighter claim here; the shape tests make those)
    assert np.linalg.norm(mesh.bounds.mean(0) - gt.bounds.mean(0)) < 0.02
    assert 0.7 < np.ptp(mesh.bounds, axis=0).max() / gt.extent < 2.0
    again, _ = reconstruct(seq, "gt", "vh", out=out, conf={"resolution": 64})
    assert again is None  # same settings: reused


def test_null_poses_are_skipped(full_seq, tmp_path):
    seq = open_sequence(full_seq)
    pf = seq.gt_poses_file()
    dropped = seq.frame_ids[:3]
    for f in dropped:
        pf.poses[f] = None
    write_poses(tmp_path / "poses.json", pf)
    reconstruct(seq, tmp_path / "poses.json", "vh", out=tmp_path / "m.ply", conf={"resolution": 48})
    rec = json.loads(settings_path(tmp_path / "m.ply").read_text())
    assert rec["views"] == len(seq.frame_ids) - 4 and rec["skipped_no_pose"] == 4


def test_empty_masks_and_missing_poses_give_one_line_errors(full_seq, tmp_path):
    seq_dir = tmp_path / full_seq.name
    shutil.copytree(full_seq, seq_dir)
    seq = open_sequence(seq_dir)
    pf = seq.gt_poses_file()
    none = PosesFile(seq.seq_id, "x", {f: None for f in seq.frame_ids}, True)
    with pytest.raises(ShowmeError, match="no frame of the sequence has a pose") as e:
        reconstruct(seq, none, "vh", out=tmp_path / "a.ply")
    assert "\n" not in str(e.value)
    from PIL import Image

    for f in seq.frame_ids:
        Image.fromarray(np.zeros(seq.mask(f).shape, np.uint8)).save(mask_path(seq_dir, f))
    with pytest.raises(ShowmeError, match="mask of the .* posed frames is empty") as e:
        reconstruct(seq, pf, "vh", out=tmp_path / "b.ply")
    assert str(seq_dir) in str(e.value) and "fix:" in str(e.value)
    assert not (tmp_path / "b.ply").exists()


@pytest.mark.slow
def test_cli_reconstruct_writes_mesh_settings_and_refined_poses(full_seq, tmp_path):
    out = tmp_path / "sdf.ply"
    r = runner.invoke(app, ["reconstruct", str(full_seq), "--poses", "gt", "--method", "sdf", "--out", str(out),
                            "--set", "stages=[[32,30,0.0]]", "--set", "rays=256", "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.output)
    assert summary["mesh"] == str(out) and summary["faces"] > 0 and not summary["reused"]
    refined = read_poses(refined_poses_path(out), expected_sequence=full_seq.name)
    assert refined.method == "gt+sdf" and refined.num_estimated == summary["views"]
    r = runner.invoke(app, ["reconstruct", str(full_seq), "--poses", "gt", "--method", "nope"])
    assert r.exit_code == 2 and "unknown reconstruction method" in r.output
    r = runner.invoke(app, ["reconstruct", str(full_seq), "--poses", "gt", "--set", "resolution"])
    assert r.exit_code == 2 and "key=value" in r.output
