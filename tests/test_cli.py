"""The `showme` command end to end: --json outputs and one-line errors naming the file."""

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from showme.cli import app
from showme.data import open_sequence
from showme.data.joints_file import JointsFile, write_joints
from showme.data.poses_file import PosesFile, write_poses

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_info_and_validate(release_root, full_seq):
    r = run("info", release_root, "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    seq = s["per_sequence"][0]
    assert seq["frames"] == 6 and seq["frames_without_pose"] == 1 and seq["meshes"]["ho"]["units"] == "mm"
    assert "masks" in seq["missing"] and "depth" not in seq["missing"]
    text = run("info", full_seq)
    assert text.exit_code == 0 and "20230101000000: 8 frames" in text.stdout
    v = run("validate", full_seq, "--json")
    assert v.exit_code == 0 and json.loads(v.stdout)["ok"]


def test_validate_exits_non_zero_and_names_files(full_seq, tmp_path):
    seq = tmp_path / "s"
    shutil.copytree(full_seq, seq)
    bad = seq / "rgb" / "0000000002.png"
    bad.write_bytes(b"garbage")
    r = run("validate", seq)
    assert r.exit_code == 1 and str(bad) in r.stdout


def test_evaluate_poses_json(full_seq, tmp_path):
    seq = open_sequence(full_seq)
    gt = seq.gt_poses()
    est = {f: (None if k == 0 else T) for k, (f, T) in enumerate(sorted(gt.items()))}
    p = write_poses(tmp_path / "p.json", PosesFile(seq.seq_id, "test", est, metric_scale=True))
    r = run("evaluate", "poses", "--pred", p, "--gt", full_seq, "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert set(out["rel_pose_quality"]) == {"2cm_4deg", "5cm_10deg", "10cm_20deg"}
    assert out["rot_err_deg"] == pytest.approx(0, abs=1e-4) and out["trans_err_m"] == pytest.approx(0, abs=1e-7)
    n = len(gt)
    assert out["detection_rate"] == pytest.approx(100 * (n - 1) / n)
    assert out["rel_pose_quality"]["2cm_4deg"] == pytest.approx(100 * (n - 1) * (n - 2) / (n * (n - 1)))
    # the printed alignment is usable as --transform for evaluate recon
    (tmp_path / "align.json").write_text(r.stdout)
    rr = run("evaluate", "recon", "--pred", seq.mesh_path("ho"), "--gt", full_seq, "--align", "poses",
             "--transform", tmp_path / "align.json", "--samples", 20000, "--json")
    assert rr.exit_code == 0, rr.output
    assert json.loads(rr.stdout)["fscore_5mm"] > 99


def test_evaluate_recon_json_keys(full_seq):
    seq = open_sequence(full_seq)
    r = run("evaluate", "recon", "--pred", seq.mesh_path("ho"), "--gt", seq.mesh_path("ho"), "--samples", 20000,
            "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    for k in ("acc_cm", "comp_cm", "acc_ratio_5mm", "comp_ratio_5mm", "fscore_5mm", "fscore_curve"):
        assert k in out
    assert sorted(map(int, out["fscore_curve"])) == list(range(1, 16))


def test_evaluate_hand_json(full_seq, tmp_path):
    seq = open_sequence(full_seq)
    gt = seq.gt_joints()
    p = write_joints(tmp_path / "j.json", JointsFile(seq.seq_id, "test", {f: J + 0.05 for f, J in gt.items()}))
    r = run("evaluate", "hand", "--pred", p, "--gt", full_seq, "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["mpjpe_mm"] == pytest.approx(0, abs=1e-6) and out["detection_rate"] == 100.0
    assert {"pa_mpjpe_mm", "pck_30mm", "auc_0_100mm"} <= set(out)


@pytest.mark.parametrize("case", ["missing_file", "empty_mesh", "other_sequence", "non_finite"])
def test_bad_input_gives_one_line_error_naming_the_file(case, full_seq, tmp_path):
    seq = open_sequence(full_seq)
    if case == "missing_file":
        target = tmp_path / "nope.ply"
        r = run("evaluate", "recon", "--pred", target, "--gt", seq.mesh_path("ho"))
    elif case == "empty_mesh":
        target = tmp_path / "empty.obj"
        target.write_text("")
        r = run("evaluate", "recon", "--pred", seq.mesh_path("ho"), "--gt", target)
    elif case == "other_sequence":
        target = write_poses(tmp_path / "p.json", PosesFile("20990101000000", "x", {}, metric_scale=True))
        r = run("evaluate", "poses", "--pred", target, "--gt", full_seq)
    else:
        target = tmp_path / "p.json"
        target.write_text(json.dumps({"format": "showme.poses", "sequence": seq.seq_id,
                                      "poses": {seq.frame_ids[0]: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0],
                                                                   [0, 0, 0, "NaN"]]}}).replace('"NaN"', "NaN"))
        r = run("evaluate", "poses", "--pred", target, "--gt", full_seq)
    assert r.exit_code == 2
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("showme: error: ") and str(target) in lines[0]
    assert "fix:" in lines[0]


def test_render_masks_matches_the_written_masks(full_seq, tmp_path):
    seq_dir = tmp_path / "s"
    shutil.copytree(full_seq, seq_dir)
    shutil.rmtree(seq_dir / "masks")
    r = run("render-masks", seq_dir)
    assert r.exit_code == 0, r.output
    ref, new = open_sequence(full_seq), open_sequence(seq_dir)
    for fid in new.gt_poses():
        a, b = ref.mask(fid), new.mask(fid)
        fg_ref = (a == 1) | (a == 2)
        fg_new = (b > 0) & (a != 3)  # the scans have no arm: compare where the arm does not occlude
        iou = (fg_ref & fg_new).sum() / (fg_ref | fg_new).sum()
        assert iou > 0.98
        both = fg_ref & fg_new
        assert np.mean(a[both] == b[both]) > 0.97  # hand vs object labels agree
