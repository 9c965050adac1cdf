"""The synthetic generator against its own ground truth."""

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from showme.data import open_sequence
from showme.data.layout import LABEL_ARM, LABEL_HAND, LABEL_OBJECT
from showme.data.validate import validate_sequence
from showme.geometry.camera import depth_to_points, project
from showme.geometry.raycast import render_depth_labels
from showme.geometry.sampling import sample_triangles
from showme.geometry.transforms import invert, transform_points


def test_reader_reads_every_generated_file(synth_seq):
    seq = open_sequence(synth_seq)
    assert len(seq) == 12 and len(seq.gt_poses()) == 12 and seq.intrinsics().width == 320
    rep = validate_sequence(seq)
    assert rep.ok, rep.problems
    meta = seq.meta
    for key in ("object", "size_class", "texture_class", "grasp_type", "hand_shape", "seed", "generator_settings"):
        assert key in meta
    assert meta["size_class"] == "small" and meta["grasp_type"] == "power"
    assert seq.ho_mesh().is_mesh and seq.hand_mesh().is_mesh
    # the object scan, placed by registration.json, is the object part of the hand-object scan
    obj = seq.obj_mesh()
    ho = seq.ho_mesh()
    d, _ = cKDTree(ho.vertices).query(obj.vertices)
    assert np.max(d) < 1e-6
    assert (seq.path / "gt_mesh" / "ho" / "material0.mtl").is_file()


def test_rendered_gt_mesh_matches_the_mask(synth_seq):
    """Ray casting the written scan with the written pose and intrinsics gives the written mask."""
    seq = open_sequence(synth_seq)
    ho = seq.ho_mesh().mesh
    ious = []
    for fid in seq.frame_ids[::3]:
        _, lab = render_depth_labels([(ho, 1)], seq.intrinsics(), seq.gt_pose(fid))
        mask = seq.mask(fid)
        valid = mask != LABEL_ARM  # the forearm is not part of the scan: compare where it does not occlude
        a = (lab > 0) & valid
        b = ((mask == LABEL_HAND) | (mask == LABEL_OBJECT)) & valid
        ious.append((a & b).sum() / (a | b).sum())
    assert min(ious) > 0.98, ious


def test_keypoints_project_inside_the_hand_mask(synth_seq):
    seq = open_sequence(synth_seq)
    hits, total = 0, 0
    for fid in seq.frame_ids:
        J = seq.joints(fid)
        uv, _ = project(seq.intrinsics().K, J)
        mask = seq.mask(fid)
        depth = seq.depth(fid)
        for j, (u, v) in enumerate(np.round(uv).astype(int)):
            if not (0 <= u < mask.shape[1] and 0 <= v < mask.shape[0]):
                continue
            if depth[v, u] > 0 and depth[v, u] < J[j, 2] - 0.03:
                continue  # something (the object) is well in front of the keypoint: occluded
            win = mask[max(v - 2, 0):v + 3, max(u - 2, 0):u + 3]
            total += 1
            hits += bool(np.isin(win, [LABEL_HAND] + ([LABEL_ARM] if j == 0 else [])).any())
    assert total > 100 and hits / total > 0.95, (hits, total)


def test_depth_lies_on_the_gt_mesh(synth_seq):
    seq = open_sequence(synth_seq)
    ho = seq.ho_mesh()
    pts, _ = sample_triangles(ho.vertices, ho.faces, 400_000, seed=0)
    tree = cKDTree(pts)
    for fid in seq.frame_ids[::4]:
        mask = seq.mask(fid)
        P = depth_to_points(seq.depth(fid), seq.intrinsics().K, (mask == LABEL_HAND) | (mask == LABEL_OBJECT))
        d, _ = tree.query(transform_points(invert(seq.gt_pose(fid)), P))
        assert np.median(d) < 1e-3, np.median(d)


def test_same_seed_same_files(synth_pair):
    a, b = synth_pair
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for rel in files:
        if rel.suffix == ".npz":  # zip members carry a time stamp: compare the arrays
            with np.load(a / rel) as x, np.load(b / rel) as y:
                assert np.array_equal(x["depth"], y["depth"])
        elif rel.name == "meta.json":
            ma, mb = json.loads((a / rel).read_text()), json.loads((b / rel).read_text())
            ma.pop("timing_s"), mb.pop("timing_s")
            assert ma == mb
        else:
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_grasp_is_in_contact_without_penetration(synth_seq):
    meta = open_sequence(synth_seq).meta
    assert len(meta["grasp"]["fingers_in_contact"]) >= 3
    assert meta["grasp"]["penetration_mm"] <= 0.5


def test_visibility_file(synth_seq):
    vis = json.loads((synth_seq / "visibility.json").read_text())
    assert len(vis) == 12
    assert all(0.0 <= v["hand_visible"] <= 1.0 for v in vis.values())
    assert max(v["hand_visible"] for v in vis.values()) > 0.5


@pytest.mark.parametrize("bad", ["nope_not_an_object"])
def test_unknown_object_is_a_clear_error(bad, tmp_path):
    from showme.errors import ShowmeError
    from showme.synth.objects import load_object

    with pytest.raises(ShowmeError, match="unknown object"):
        load_object(bad)


def test_focal_scale_changes_the_camera_not_the_image_of_the_object(synth_seq, tmp_path):
    """A camera with a longer focal length (``focal_scale``): its intrinsics say so, the object is held
    farther away by the same factor, so the hand-object covers about the same pixels."""
    from dataclasses import replace

    from showme.data import open_sequence
    from showme.errors import ShowmeError
    from showme.synth.generate import SequenceSpec, SynthConfig, generate_dataset

    base = open_sequence(synth_seq)
    cfg = SynthConfig(sequences=1, frames=12, width=320, height=180, seed=7, depth_noise=False, motion_blur=False,
                      image_noise_sigma=0.0, specs=[SequenceSpec("can", "textured", "power")], focal_scale=1.5)
    seq = open_sequence(generate_dataset(tmp_path / "long", cfg)[0])
    assert seq.intrinsics().fx == pytest.approx(1.5 * base.intrinsics().fx)
    assert seq.intrinsics().cx == pytest.approx(base.intrinsics().cx)
    t_base = np.linalg.norm(base.gt_poses()[base.frame_ids[0]][:3, 3])
    assert np.linalg.norm(seq.gt_poses()[seq.frame_ids[0]][:3, 3]) == pytest.approx(1.5 * t_base, rel=0.05)
    for f in seq.frame_ids[::4]:
        a, b = base.mask(f) > 0, seq.mask(f) > 0
        assert (a & b).sum() / (a | b).sum() > 0.8  # nearly the same pixels (perspective differs a little)
    with pytest.raises(ShowmeError, match="focal_scale"):
        generate_dataset(tmp_path / "bad", replace(cfg, focal_scale=0.0))
