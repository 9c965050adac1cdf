"""`showme run`'s page: the 3D view's scene round-trips the mesh and the cameras, the thinning keeps the
shape, the mask agreement tells right poses from wrong ones, the stages read as sentences, and the page
renders a non-blank WebGL view with every image loaded in headless chromium, from disk."""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pytest

from showme.data.layout import LABEL_HAND, LABEL_OBJECT


def _decode(s: str, dtype) -> np.ndarray:
    return np.frombuffer(base64.b64decode(s), dtype=dtype)


def _scene(path) -> dict:
    text = path.read_text()
    assert text.startswith("window.SHOWME_SCENE = ")
    return json.loads(text[len("window.SHOWME_SCENE = "):].rstrip().rstrip(";"))


def _ho_masks(seq):
    """Hand and object pixels of the fixture's label masks (its arm is not in the hand-object scan)."""
    return lambda f: None if seq.mask(f) is None else np.isin(seq.mask(f), (LABEL_HAND, LABEL_OBJECT))


def test_cluster_decimate_keeps_the_shape_under_the_face_budget():
    import trimesh

    from showme.run.scene3d import cluster_decimate

    sphere = trimesh.creation.icosphere(subdivisions=6, radius=0.05)  # 81,920 faces
    colours = np.tile(np.array([[200, 30, 30]], np.uint8), (len(sphere.vertices), 1))
    v, f, c = cluster_decimate(sphere.vertices, sphere.faces, 5000, colours)
    assert len(f) <= 5000 and len(f) > 1000
    used = v[np.unique(f)]
    # every kept vertex is near the sphere (a cell's mean lies inside it by at most a cell's size)
    r = np.linalg.norm(used, axis=1)
    assert np.all(r > 0.045) and np.all(r < 0.0501)
    assert np.all(c[np.unique(f)] == [200, 30, 30])
    # a mesh under the budget comes back unchanged
    v2, f2, _ = cluster_decimate(sphere.vertices, sphere.faces, 10**6)
    assert v2 is not None and np.array_equal(f2, sphere.faces)


def test_camera_geometry_places_the_centres_and_the_pyramids():
    from showme.geometry.rotations import rotation_about_axis
    from showme.geometry.transforms import make_transform
    from showme.run.scene3d import camera_geometry

    R = rotation_about_axis([0, 1, 0], 0.7)
    t = np.array([0.1, -0.2, 0.5])
    poses = {"a": make_transform(R, t), "b": None, "c": make_transform(np.eye(3), [0, 0, 1.0])}
    centres, segs = camera_geometry(poses, size=0.1)
    assert np.allclose(centres, [-R.T @ t, [0, 0, -1.0]])
    assert segs.shape == (16, 2, 3)  # two pyramids of 8 edges
    # each pyramid's apex is its camera's centre, its base 0.1 in front along the viewing axis
    assert np.allclose(segs[0, 0], centres[0]) and np.allclose(segs[8, 0], centres[1])
    base = segs[1:8:2, 0]
    assert np.allclose((base - centres[0]) @ (R.T @ [0, 0, 1.0]), 0.1)


def test_scene_round_trips_the_mesh_and_the_camera_path(full_seq, tmp_path):
    import trimesh

    from showme.data import open_sequence
    from showme.run.scene3d import VIEWER_DIR, write_viewer

    seq = open_sequence(full_seq)
    mesh = trimesh.creation.box(extents=(0.1, 0.06, 0.04))
    poses = {f: seq.gt_pose(f) for f in seq.frame_ids}
    info = write_viewer(tmp_path, mesh, poses, "metres")
    d = tmp_path / VIEWER_DIR
    assert {p.name for p in d.iterdir()} == {"three.min.js", "OrbitControls.js", "LICENSE-three.txt", "scene.js"}
    assert "MIT" in (d / "LICENSE-three.txt").read_text()
    s = _scene(d / "scene.js")
    assert np.allclose(_decode(s["positions"], np.float32).reshape(-1, 3), mesh.vertices, atol=1e-7)
    assert np.array_equal(_decode(s["faces"], np.uint32).reshape(-1, 3), mesh.faces)
    posed = [T for T in poses.values() if T is not None]
    path = _decode(s["path"], np.float32).reshape(-1, 3)
    assert len(path) == len(posed) == info["cameras"] == 7  # the fixture's frame 5 has no pose
    assert np.allclose(path[0], -posed[0][:3, :3].T @ posed[0][:3, 3], atol=1e-6)
    assert info["faces"] == len(mesh.faces) and s["units"] == "metres"


def test_mask_agreement_tells_right_poses_from_wrong_ones(full_seq):
    import trimesh

    from showme.data import open_sequence
    from showme.evaluate.silhouette import silhouette_agreement
    from showme.geometry.rotations import rotation_about_axis

    seq = open_sequence(full_seq)
    g = seq.ho_mesh()
    mesh = trimesh.Trimesh(g.vertices, g.faces)
    gt = {f: seq.gt_pose(f) for f in seq.frame_ids}
    right = silhouette_agreement(mesh, gt, _ho_masks(seq), seq.intrinsics)
    assert right["frames"] == 7 and right["median_iou"] > 0.8
    wrong = {}
    for f, T in gt.items():  # each pose turned by 40 degrees about the object's vertical
        wrong[f] = None if T is None else T.copy()
        if T is not None:
            wrong[f][:3, :3] = T[:3, :3] @ rotation_about_axis([0, 1, 0], np.deg2rad(40))
    bad = silhouette_agreement(mesh, wrong, _ho_masks(seq), seq.intrinsics)
    assert bad["median_iou"] < right["median_iou"] - 0.1  # measured: 0.88 right, 0.73 turned


def test_stage_sentences_and_verdict_say_what_happened():
    from showme.run.page import stage_sentence, verdict

    assert stage_sentence("import", {"status": "done", "kind": "video", "frames": 60, "dropped_blurry": 2}) == \
        "60 frames taken from the video; 2 blurry frame(s) left out."
    poses = {"status": "done", "method": "hybrid-video", "posed": 58, "frames": 60, "metric_scale": True}
    info = {"backbone": "sfm", "sfm_features": "sift", "sfm_frames": 50, "hand_frames": 8}
    s = stage_sentence("poses", poses, info)
    assert s.startswith("58 of 60 frames posed by hybrid-video (")
    assert s.endswith(": SfM as the backbone (sift), 50 frames from SfM models, 8 from the hand's motion; "
                      "metric scale.")
    assert stage_sentence("mesh", {"status": "failed", "error": "out of memory"}) == "Failed: out of memory."
    assert stage_sentence("mesh", {"status": "done", "method": "vh", "faces": 1234, "units": "m"}).endswith(
        "1,234 faces, in metres.")
    dec = {"status": "done", "object_vertices": 5000, "hand_vertices": 2000, "watertight": True,
           "fingers_in_contact": ["index", "middle"]}
    assert stage_sentence("decompose", dec) == (
        "The mesh split into the object (5,000 vertices, closed into a watertight mesh) and the hand (2,000 "
        "vertices, a parametric hand fitted on them); fingers touching the object: index, middle.")
    rec = {"stages": {"poses": poses, "mesh": {"status": "done", "method": "vh", "faces": 1234, "units": "m"}}}
    v = verdict(rec, info, {"median_iou": 0.6, "min_iou": 0.4, "frames": 24})
    assert v.startswith("58 of 60 frames posed by hybrid-video. Mesh by vh: 1,234 faces, in metres.")
    assert "without depth" in v and "poorly (median IoU 0.60 over 24 frames" in v
    # a size resting on an adult's mean hand says so, and how to measure it; a given length does not
    rec["stages"]["poses"] = {**poses, "scale_rel_std": 0.07, "scale_from_prior": True}
    assert "(its size within about +-7%, one standard deviation, from an adult's mean hand: give yours with " \
           "--hand-length-cm)" in verdict(rec, info, None)
    rec["stages"]["poses"] = {**poses, "scale_rel_std": 0.02, "scale_from_prior": False}
    v = verdict(rec, info, None)
    assert "within about +-2%, one standard deviation)" in v and "--hand-length-cm" not in v


def test_page_renders_the_3d_view_in_a_headless_browser(full_seq, tmp_path):
    import trimesh

    from showme.data import open_sequence
    from showme.data.poses_file import PosesFile, write_poses
    from showme.report.browser import find_browser, loaded_dom
    from showme.run.page import write_page

    if find_browser() is None:
        pytest.skip("no chromium here (scripts/setup.sh test installs it)")
    seq = open_sequence(full_seq)
    out = tmp_path / "out"
    out.mkdir()
    mesh = seq.ho_mesh()
    trimesh.Trimesh(mesh.vertices, mesh.faces).export(out / "mesh.ply")
    poses = {f: seq.gt_pose(f) for f in seq.frame_ids}
    write_poses(out / "poses.json", PosesFile(seq.seq_id, "gt", poses, True, info={"backbone": "sfm"}))
    record = {"stages": {
        "import": {"status": "done", "kind": "video", "frames": 8, "sequence": str(full_seq), "seconds": 1.0},
        "poses": {"status": "done", "method": "gt", "posed": 7, "frames": 8, "metric_scale": True},
        "mesh": {"status": "done", "method": "vh", "mesh": str(out / "mesh.ply"), "faces": len(mesh.faces),
                 "units": "m"}}}
    page = write_page(out, seq, out / "poses.json", record)
    dom = loaded_dom(page, webgl=True)
    view = re.search(r'<div id="view3d"[^>]*>', dom).group(0)
    attrs = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', view))
    assert attrs["ready"] == "1", view
    # a blank view draws 0 pixels; this one, the mesh and the path around it, 1.9% of the canvas
    assert int(attrs["drawn-pixels"]) > 0.01 * int(attrs["total-pixels"]), view
    assert int(attrs["images"]) == 3 and attrs["broken-images"] == "", view
    assert "src=\"http" not in dom and "src='http" not in dom  # nothing from the network
