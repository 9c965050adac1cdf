"""The importer on the real Robovision scenes in ../shared/data (skipped where absent)."""

import numpy as np
import pytest

from showme.data import open_sequence
from showme.errors import ShowmeError
from showme.geometry.rotations import rotation_about_axis
from showme.geometry.transforms import invert, make_transform
from showme.importers.robovision import check_passes, import_robovision, projection_check
from tests.conftest import SHARED

SCENE = SHARED / "data" / "robovision" / "2016_10_24__17_43_02"
pytestmark = pytest.mark.skipif(not SCENE.is_dir(), reason="../shared/data/robovision not available")


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    dst = tmp_path_factory.mktemp("robovision")
    checks = import_robovision(SCENE, dst)
    return dst / SCENE.name, checks[SCENE.name]


def test_layout_and_per_frame_intrinsics(imported):
    seq_dir, checks = imported
    seq = open_sequence(seq_dir)
    assert len(seq) == 12 and len(seq.gt_poses()) == 12 and seq.has_per_frame_intrinsics
    intr = seq.intrinsics(seq.frame_ids[0])
    assert (intr.width, intr.height) == (1280, 1024)
    assert intr.fx == pytest.approx(0.0177071077277789 / 5.32860915073091e-06)
    assert seq.rgb(seq.frame_ids[0]).shape == (1024, 1280, 3)
    ref = seq.ho_mesh()
    assert not ref.is_mesh and ref.units == "m" and 40_000 < len(ref.vertices) < 60_000 and ref.normals is not None


def _views(seq):
    fids = seq.frame_ids
    return ([seq.intrinsics(f) for f in fids], [seq.gt_pose(f) for f in fids],
            [seq.rgb(f)[..., 0].astype(float) for f in fids])


def test_reference_cloud_projects_onto_the_images(imported):
    """The imported poses are right: the cloud lands in every image and the views agree on its grey values."""
    seq_dir, checks = imported
    seq = open_sequence(seq_dir)
    ref = seq.ho_mesh()
    idx = np.random.default_rng(0).choice(len(ref.vertices), 3000, replace=False)
    intr, poses, images = _views(seq)
    result = projection_check(ref.vertices[idx], ref.normals[idx], intr, poses, images)
    for fid, chk in zip(seq.frame_ids, result):
        assert check_passes(chk), chk
        assert chk["inside"] > 0.99 and chk["shifted_error"] > 1.5 * chk["error"]
        assert chk["error"] == pytest.approx(checks[fid]["error"], rel=0.15)  # what the importer recorded


def test_wrong_convention_is_refused(imported):
    """The extrinsics read the other way round put the cloud outside the images: the check fails."""
    seq = open_sequence(imported[0])
    ref = seq.ho_mesh()
    intr, poses, images = _views(seq)
    wrong = projection_check(ref.vertices[:2000], ref.normals[:2000], intr, [invert(T) for T in poses], images)
    assert not any(check_passes(c) for c in wrong)
    # a wrong pose for one camera (rotated 3 degrees about its axis) breaks photo-consistency there
    poses[4] = make_transform(rotation_about_axis([1, 0, 0], np.deg2rad(3)), [0, 0, 0]) @ poses[4]
    bad = projection_check(ref.vertices[:2000], ref.normals[:2000], intr, poses, images)
    assert not check_passes(bad[4]) and check_passes(bad[0])


def test_missing_scene_is_a_clear_error(tmp_path):
    with pytest.raises(ShowmeError, match="no scene folders"):
        import_robovision(tmp_path, tmp_path / "out")
