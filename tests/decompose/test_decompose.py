"""`showme decompose` end to end on a synthetic sequence with GT poses, and its refusal without a hand."""

import json

import numpy as np
import pytest

from showme.errors import ShowmeError


@pytest.mark.slow
def test_decompose_labels_the_object_and_writes_what_it_says(hand_seq, tmp_path):
    import trimesh

    from showme.data.poses_file import write_poses
    from showme.data.sequence import open_sequence
    from showme.decompose import DecomposeSettings, decompose
    from showme.decompose.pipeline import OUTPUTS
    from showme.evaluate.decompose import evaluate_decomposition

    hand_seq = open_sequence(hand_seq)
    poses = write_poses(tmp_path / "poses_gt.json", hand_seq.gt_poses_file())
    out = tmp_path / "dec"
    scan = trimesh.load(hand_seq.mesh_path("ho"), force="mesh", process=False)
    v, f = trimesh.remesh.subdivide_to_size(scan.vertices, scan.faces, 0.002)  # as dense as a stage-2 mesh
    trimesh.Trimesh(v, f).export(tmp_path / "fused.ply")
    rec = decompose(hand_seq, tmp_path / "fused.ply", poses, out, DecomposeSettings(label_views=12),
                    work_dir=tmp_path / "work")
    assert all((out / name).is_file() for name in OUTPUTS.values())
    assert json.loads((out / "decompose.json").read_text()) == json.loads(json.dumps(rec))
    hand = json.loads((out / "hand.json").read_text())
    assert np.asarray(hand["obj_from_hand"]).shape == (4, 4) and np.asarray(hand["keypoints_m"]).shape == (21, 3)
    mesh = trimesh.load(out / "hand.obj", force="mesh", process=False)
    assert len(mesh.vertices) == len(hand_seq.hand_mesh().vertices)  # the same model as the synthetic hand
    obj = trimesh.load(out / "object.ply", force="mesh")
    assert obj.is_watertight == rec["object"]["watertight"] is True
    res = evaluate_decomposition(hand_seq, out)
    print("labels", res["labels"], "object F@5mm", res["object"]["fscore_5mm"], "hand",
          res["hand"]["mean_vertex_error_mm"])
    # measured 2026-12-21: IoU 0.95 (0.67 before unseen_hand_margin_m, with one 4 mm margin for every
    # vertex: the palm against the cube, which no view sees, went to the object; the bar is 0.8), object F@5mm
    # 100 against 51 for the fused mesh, hand 10.3 mm against 15.3 mm from the keypoints alone
    assert res["labels"]["object_iou"] >= 0.85
    assert res["object"]["fscore_5mm"] > res["fused_as_object"]["fscore_5mm"] + 30
    assert res["hand"]["mean_vertex_error_mm"] < res["hand"]["keypoints_only_vertex_error_mm"]
    contacts = json.loads((out / "contacts.json").read_text())
    assert set(contacts["regions"]) == {"thumb", "index", "middle", "ring", "little", "palm"}


def test_decompose_without_a_detected_hand_says_so_and_keeps_the_mesh(full_seq, tmp_path):
    from showme.data.poses_file import write_poses
    from showme.data.sequence import open_sequence
    from showme.decompose import decompose

    seq = open_sequence(full_seq)
    mesh = seq.mesh_path("ho")
    before = mesh.read_bytes()
    poses = write_poses(tmp_path / "poses_gt.json", seq.gt_poses_file())
    with pytest.raises(ShowmeError) as e:
        decompose(seq, mesh, poses, tmp_path / "dec", work_dir=tmp_path / "work")
    assert "detector found the hand in" in e.value.one_line() and "fused mesh is kept" in e.value.one_line()
    assert mesh.read_bytes() == before
    assert not (tmp_path / "dec" / "object.ply").exists()


def test_decompose_names_a_missing_mesh(full_seq, tmp_path):
    from showme.data.poses_file import write_poses
    from showme.data.sequence import open_sequence
    from showme.decompose import decompose

    seq = open_sequence(full_seq)
    poses = write_poses(tmp_path / "poses_gt.json", seq.gt_poses_file())
    with pytest.raises(ShowmeError, match="mesh file not found"):
        decompose(seq, tmp_path / "nope.ply", poses, tmp_path / "dec")
