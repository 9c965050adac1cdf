import numpy as np
import pytest

from showme.data.meshes import geometry_from_arrays
from showme.errors import ShowmeError
from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction, summarize_reconstructions
from showme.geometry.rotations import rotation_about_axis
from showme.geometry.transforms import make_transform


def sphere(radius, subdivisions=5, units="m"):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return geometry_from_arrays(m.vertices, m.faces, units=units)


@pytest.fixture(scope="module")
def spheres():
    return sphere(0.100), sphere(0.103)


def test_concentric_spheres_3mm_apart(spheres):
    gt, pred = spheres
    r = evaluate_reconstruction(pred, gt, ReconEvalConfig(samples=200_000))
    assert r["acc_cm"] == pytest.approx(0.3, abs=0.005)
    assert r["comp_cm"] == pytest.approx(0.3, abs=0.005)
    assert r["fscore_5mm"] == 100.0 and r["fscore_2mm"] == 0.0
    assert r["fscore_curve"]["3"] < 60 and r["fscore_curve"]["4"] == 100.0
    assert r["normal_consistency"] > 0.99
    assert r["num_pred_cropped"] == 0  # the 3 mm shell lies inside the 5%-grown GT box


def test_half_surface_gives_half_completeness(spheres):
    gt, _ = spheres
    top = gt.faces[gt.vertices[gt.faces].mean(1)[:, 2] > 0]
    half = geometry_from_arrays(gt.vertices, top, units="m")
    r = evaluate_reconstruction(half, gt, ReconEvalConfig(samples=100_000))
    assert 48.0 < r["comp_ratio_5mm"] < 55.0
    assert r["acc_ratio_5mm"] > 99.9


def test_mm_units_give_the_same_numbers(spheres):
    gt, pred = spheres
    pred_mm = sphere(103.0, units=None)  # extent > 1: read as millimetres
    assert pred_mm.units == "mm"
    a = evaluate_reconstruction(pred, gt, ReconEvalConfig(samples=20_000))
    b = evaluate_reconstruction(pred_mm, gt, ReconEvalConfig(samples=20_000))
    for k in ("acc_cm", "comp_cm", "fscore_5mm", "fscore_2mm"):
        assert a[k] == pytest.approx(b[k], abs=1e-9)


def test_crop_discards_points_outside_grown_gt_box(spheres):
    import trimesh

    gt, pred = spheres
    far = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    far.apply_translation([0.5, 0, 0])
    both = trimesh.util.concatenate([trimesh.Trimesh(pred.vertices, pred.faces), far])
    r = evaluate_reconstruction(geometry_from_arrays(both.vertices, both.faces, units="m"), gt,
                                ReconEvalConfig(samples=50_000))
    assert r["num_pred_cropped"] > 0 and r["fscore_5mm"] == 100.0


def test_icp_alignment_recovers_a_displaced_prediction():
    import trimesh

    box = trimesh.creation.box(extents=(0.06, 0.1, 0.16))
    gt = geometry_from_arrays(box.vertices, box.faces, units="m")
    T = make_transform(rotation_about_axis([0.2, 1, 0.1], 0.4), [0.02, -0.03, 0.01])
    moved = gt.transformed(T)
    none = evaluate_reconstruction(moved, gt, ReconEvalConfig(samples=30_000, align="none"))
    icp = evaluate_reconstruction(moved, gt, ReconEvalConfig(samples=30_000, align="icp"))
    assert none["fscore_5mm"] < 50 and icp["fscore_5mm"] > 99
    # and from a given starting transform ("poses" then ICP)
    start = np.linalg.inv(T) @ make_transform(rotation_about_axis([1, 0, 0], 0.05), [0.004, 0, 0])
    poses = evaluate_reconstruction(moved, gt, ReconEvalConfig(samples=30_000, align="poses"), transform=start)
    refined = evaluate_reconstruction(moved, gt, ReconEvalConfig(samples=30_000, align="icp"), transform=start)
    assert poses["fscore_5mm"] < refined["fscore_5mm"] and refined["fscore_5mm"] > 99


def test_icp_with_scale_recovers_a_scaled_prediction(spheres):
    import trimesh

    box = trimesh.creation.box(extents=(0.06, 0.1, 0.16))
    gt = geometry_from_arrays(box.vertices, box.faces, units="m")
    S = make_transform(rotation_about_axis([0, 0, 1], 0.2), [0.01, 0, 0])
    S[:3, :3] *= 0.8
    r = evaluate_reconstruction(gt.transformed(S), gt, ReconEvalConfig(samples=30_000, align="icp", icp_scale=True))
    assert r["fscore_5mm"] > 99


def test_failures_and_rec_rate(spheres, tmp_path):
    gt, pred = spheres
    (tmp_path / "empty.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                                        "property float y\nproperty float z\nend_header\n")
    empty = evaluate_reconstruction(tmp_path / "empty.ply", gt)
    assert not empty["reconstructed"] and empty["fscore_5mm"] == 0.0 and empty["acc_cm"] is None
    assert not evaluate_reconstruction(None, gt)["reconstructed"]
    good = evaluate_reconstruction(pred, gt, ReconEvalConfig(samples=20_000))
    s = summarize_reconstructions([good, empty, None, good])
    assert s["rec_rate"] == 50.0
    assert s["fscore_5mm"] == pytest.approx(good["fscore_5mm"] / 2)  # failed sequences score 0
    assert s["acc_cm_dagger"] == pytest.approx(good["acc_cm"])  # over reconstructed sequences only
    with pytest.raises(ShowmeError, match="needs the trajectory alignment"):
        evaluate_reconstruction(pred, gt, ReconEvalConfig(align="poses"))


def test_point_cloud_gt_is_used_as_is(spheres):
    gt, pred = spheres
    cloud = geometry_from_arrays(gt.vertices, None, normals=gt.normals, units="m")
    r = evaluate_reconstruction(pred, cloud, ReconEvalConfig(samples=50_000))
    assert r["num_gt_samples"] == len(gt.vertices)
    # the cloud's vertices are ~3.5 mm apart, so nearest-vertex distances exceed 3 mm a little
    assert 0.3 < r["acc_cm"] < 0.35 and r["normal_consistency"] > 0.99
