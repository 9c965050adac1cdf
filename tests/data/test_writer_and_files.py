import json

import numpy as np
import pytest

from showme.data import open_sequence
from showme.data.joints_file import JointsFile, read_joints, write_joints
from showme.data.meshes import load_geometry
from showme.data.poses_file import PosesFile, read_poses, write_poses
from showme.data.writer import SequenceWriter
from showme.errors import ShowmeError
from showme.geometry.camera import Intrinsics
from showme.geometry.rotations import rotation_about_axis
from showme.geometry.transforms import make_transform


def test_writer_round_trip(tmp_path, rng):
    import trimesh
    from PIL import Image

    w = SequenceWriter(tmp_path / "seq1", mesh_units="mm")
    rgb = rng.integers(0, 255, (20, 30, 3), dtype=np.uint8)
    T = make_transform(rotation_about_axis([1, 0, 0], 0.2), [0.0, 0.01, 0.4])
    w.write_rgb("0000000007", rgb)
    w.write_pose("0000000007", T)
    w.write_mask("0000000007", np.full((20, 30), 2, np.uint8))
    w.write_depth("0000000007", np.full((20, 30), 0.4, np.float32))
    w.write_intrinsics(shared=Intrinsics(30, 30, 15, 10, 30, 20))
    mesh = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    mesh.visual = trimesh.visual.TextureVisuals(
        uv=rng.random((len(mesh.vertices), 2)),
        material=trimesh.visual.material.SimpleMaterial(image=Image.fromarray(rgb)))
    w.write_mesh("ho", mesh)
    seq = open_sequence(tmp_path / "seq1")
    assert np.array_equal(seq.rgb("0000000007"), rgb)
    assert np.allclose(seq.gt_pose("0000000007"), T, atol=1e-9)
    assert (seq.mask("0000000007") == 2).all() and np.allclose(seq.depth("0000000007"), 0.4)
    assert seq.intrinsics().fx == 30
    # textured OBJ with its material beside it, in mm on disk, metres when read
    assert (tmp_path / "seq1/gt_mesh/ho/material0.mtl").is_file()
    assert "mtllib material0.mtl" in (tmp_path / "seq1/gt_mesh/ho/homesh.obj").read_text()
    g = seq.ho_mesh()
    assert g.units == "mm" and np.allclose(np.ptp(g.vertices, axis=0), [0.1, 0.2, 0.3])
    assert getattr(g.mesh.visual, "uv", None) is not None and g.mesh.visual.material.image is not None


def test_poses_file_round_trip_and_errors(tmp_path):
    T = make_transform(rotation_about_axis([0, 1, 0], 0.5), [0.1, 0, 0.5])
    pf = PosesFile("seqA", "sfm", {"0000000000": T, "0000000001": None}, metric_scale=False, settings={"k": 1})
    p = write_poses(tmp_path / "poses.json", pf)
    back = read_poses(p, expected_sequence="seqA")
    assert back.method == "sfm" and not back.metric_scale and back.settings == {"k": 1}
    assert back.poses["0000000001"] is None and np.allclose(back.poses["0000000000"], T)
    with pytest.raises(ShowmeError, match="for sequence 'seqA', not 'seqB'"):
        read_poses(p, expected_sequence="seqB")
    data = json.loads(p.read_text())
    data["poses"]["0000000000"][0][0] = float("inf")
    p.write_text(json.dumps(data).replace("Infinity", "1e999"))
    with pytest.raises(ShowmeError) as e:
        read_poses(p)
    assert "not a finite rigid 4x4" in str(e.value) and str(p) in str(e.value)
    with pytest.raises(ShowmeError, match="not found"):
        read_poses(tmp_path / "missing.json")
    (tmp_path / "garbage.json").write_text("{")
    with pytest.raises(ShowmeError, match="not valid JSON"):
        read_poses(tmp_path / "garbage.json")


def test_joints_file_round_trip_and_units(tmp_path, rng):
    J = rng.normal(0, 0.05, (21, 3)) + [0, 0, 0.5]
    p = write_joints(tmp_path / "j.json", JointsFile("s", "hand", {"0000000000": J, "0000000001": None}))
    back = read_joints(p, "s")
    assert np.allclose(back.joints["0000000000"], J) and back.joints["0000000001"] is None
    data = json.loads(p.read_text())
    data["joints"]["0000000000"] = (J * 1000).tolist()
    p.write_text(json.dumps(data))
    with pytest.raises(ShowmeError, match="millimetres"):
        read_joints(p)


def test_empty_and_corrupt_meshes(tmp_path):
    (tmp_path / "empty.obj").write_text("# nothing\n")
    with pytest.raises(ShowmeError) as e:
        load_geometry(tmp_path / "empty.obj")
    assert "empty" in str(e.value) and str(tmp_path / "empty.obj") in str(e.value)
    with pytest.raises(ShowmeError, match="not found"):
        load_geometry(tmp_path / "none.ply")
