"""SfM and the hybrid on a short synthetic sequence."""

import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from showme.data import open_sequence
from showme.evaluate.rigid import evaluate_rigid
from showme.poses.hybrid import fit_sphere
from showme.poses.run import estimate_poses
from showme.run.focal import choose_focal


@pytest.fixture(scope="module")
def sfm_result(hand_seq, tmp_path_factory):
    out = tmp_path_factory.mktemp("sfm") / "poses_sfm.json"
    return estimate_poses(hand_seq, "sfm", out)


def test_sfm_recovers_relative_poses(sfm_result, hand_seq):
    pf, _ = sfm_result
    seq = open_sequence(hand_seq)
    assert not pf.metric_scale and pf.num_estimated >= 0.8 * len(seq), pf.info
    res = evaluate_rigid(pf.poses, seq.gt_poses(), metric_scale=False)
    assert res["rel_pose_quality"]["5cm_10deg"] > 60.0, res["rel_pose_quality"]
    assert res["rot_err_deg"] < 10.0


def test_sfm_gives_the_same_poses_on_every_run(sfm_result, hand_seq, tmp_path):
    """On one thread (the default) COLMAP's verification and mapper are deterministic: a second run in
    another folder gives the same poses to the last digit (with all cores they moved by up to 30-48 points
    of relative pose quality on the bench, docs/benchmarks.md)."""
    first, _ = sfm_result
    again, _ = estimate_poses(hand_seq, "sfm", tmp_path / "again" / "poses_sfm.json")
    assert first.poses.keys() == again.poses.keys()
    for f, T in first.poses.items():
        assert (T is None) == (again.poses[f] is None), f
        if T is not None:
            assert np.array_equal(np.asarray(T), np.asarray(again.poses[f])), f


def test_sfm_with_the_focal_length_free_reports_its_deviation(sfm_result, hand_seq, tmp_path):
    """``refine_focal`` (showme run's intrinsics stage): each model's cameras get the standard deviations of
    their focal lengths from the bundle adjustment; with the intrinsics held there are none."""
    assert all(s is None for s in sfm_result[0].info["focal_std"])
    pf, _ = estimate_poses(hand_seq, "sfm", tmp_path / "p.json", {"refine_focal": True})
    fx, fy = pf.info["cameras"][0][0][:2]
    sx, sy = pf.info["focal_std"][0][0]
    true_f = open_sequence(hand_seq).intrinsics().fx
    # measured (2026-12-22): 558.6 / 558.0 px +- 37.6 / 38.2 against the true 449.9 px: 2.9 deviations off
    assert 0 < sx < 0.2 * fx and 0 < sy < 0.2 * fy
    assert abs(fx - true_f) < 4 * sx and abs(fy - true_f) < 4 * sy
    # so weakly constrained that showme run would keep its default focal length
    assert not choose_focal(true_f, fx, fy, (sx, sy)).from_sfm


def test_sfm_failure_is_a_result(hand_seq, tmp_path):
    from PIL import Image

    seq_dir = tmp_path / "blank"
    shutil.copytree(hand_seq, seq_dir)
    seq = open_sequence(seq_dir)
    for fid in seq.frame_ids:  # no texture anywhere: nothing to match
        Image.fromarray(np.full((360, 640, 3), 120, np.uint8)).save(seq.rgb_path(fid))
    pf, path = estimate_poses(seq_dir, "sfm", tmp_path / "p.json")
    assert pf.num_estimated == 0 and "failure" in pf.info and path.is_file()


def test_hybrid_with_depth_beats_sfm(sfm_result, hand_seq):
    pf_sfm, sfm_path = sfm_result
    pf, _ = estimate_poses(hand_seq, "hybrid", sfm_path.with_name("poses_hybrid.json"))
    seq = open_sequence(hand_seq)
    assert pf.metric_scale and pf.info["backbone"] == "rgbd-odometry" and pf.num_estimated == len(seq)
    assert pf.info["odometry"]["registered"] == len(seq) and pf.info["joint_ba"]["links"] >= len(seq) - 1
    gt = seq.gt_poses()
    res = evaluate_rigid(pf.poses, gt, metric_scale=True)
    sfm = evaluate_rigid(pf_sfm.poses, gt, metric_scale=False)
    assert res["detection_rate"] == 100.0 and res["rot_err_deg"] < 1.5, res["rot_err_deg"]
    assert res["rel_pose_quality"]["2cm_4deg"] > max(95.0, sfm["rel_pose_quality"]["2cm_4deg"])
    # the odometry registered every frame, so SfM and the hand were not needed and not run
    assert not pf.info["rgb_cues_run"] and not pf.info["models_used"]
    # asked to run them anyway, the same poses, and the SfM model placed in the odometry's metric frame
    # with the scale from the sensor depth
    pf_all, _ = estimate_poses(hand_seq, "hybrid", sfm_path.with_name("poses_hybrid_all.json"), {"rgb_cues": "always"})
    assert pf_all.info["rgb_cues_run"]
    assert max(np.abs(pf_all.poses[f] - pf.poses[f]).max() for f in seq.frame_ids) < 1e-9
    true_scale = sfm["alignment"]["scale"]
    assert pf_all.info["models_used"] and abs(pf_all.info["models_used"][0]["scale"] / true_scale - 1) < 0.08


def test_hybrid_rgb_only_gives_every_frame_a_metric_pose(sfm_result, hand_seq):
    pf_sfm, sfm_path = sfm_result
    pf, _ = estimate_poses(hand_seq, "hybrid", sfm_path.with_name("poses_hybrid_rgb.json"), {"depth": "off"})
    seq = open_sequence(hand_seq)
    assert pf.info["backbone"] == "sfm" and pf.info["odometry"] is None
    assert pf.num_estimated == len(seq) and pf.info["models_used"]
    res = evaluate_rigid(pf.poses, seq.gt_poses(), metric_scale=pf.metric_scale)
    assert res["detection_rate"] == 100.0
    hand = evaluate_rigid(estimate_poses(hand_seq, "hand-fixed", sfm_path.with_name("poses_hand-fixed.json"))[0].poses,
                          seq.gt_poses(), metric_scale=True)
    assert res["rel_pose_quality"]["10cm_20deg"] >= hand["rel_pose_quality"]["10cm_20deg"]
    assert res["rel_pose_quality"]["5cm_10deg"] > 60.0
    # with depth=off no depth is used, the scale neither: it comes from the hand, an adult's mean hand
    # length, with that prior's uncertainty, the hand's own measurement's and the placement's
    pf_h = pf
    sc = pf_h.info["scale"]
    assert sc["source"].startswith("the hand (an adult's mean hand length, 18.3 cm)")
    assert sc["rel_std_hand_size"] == 0.07 and sc["rel_std_measure"] == 0.07 and sc["rel_std_fit"] is not None
    assert sc["rel_std"] == pytest.approx(np.sqrt(0.07 ** 2 + 0.07 ** 2 + sc["rel_std_fit"] ** 2))
    assert sc["hand_scale"]["factor"] == pytest.approx(0.183 / sc["hand_scale"]["detector_length_m"])
    # the scale follows the hand length: a given 20-cm hand, 20/18.3 times the model's scale
    pf_20, _ = estimate_poses(hand_seq, "hybrid", sfm_path.with_name("poses_hybrid_hand_20.json"),
                              {"depth": "off", "hand_length_m": 0.20})
    ratio = pf_20.info["models_used"][0]["scale"] / pf_h.info["models_used"][0]["scale"]
    assert ratio == pytest.approx(0.20 / 0.183, rel=0.02) and pf_20.info["scale"]["rel_std_hand_size"] == 0.0
    # a given length leaves the measurement's error: never below the detector's 7%
    sc_20 = pf_20.info["scale"]
    assert sc_20["rel_std"] == pytest.approx(np.hypot(0.07, sc_20["rel_std_fit"])) and sc_20["rel_std"] >= 0.07
    # scale_from=depth takes the sensor depth's even without the odometry: within 8% of the scale that
    # aligns the SfM model to GT (itself fitted on the camera centres of a short, noisy track)
    pf_d, _ = estimate_poses(hand_seq, "hybrid", sfm_path.with_name("poses_hybrid_rgb_depth_scale.json"),
                             {"depth": "off", "scale_from": "depth"})
    true_scale = evaluate_rigid(pf_sfm.poses, seq.gt_poses(), metric_scale=False)["alignment"]["scale"]
    assert abs(pf_d.info["models_used"][0]["scale"] / true_scale - 1) < 0.08
    assert pf_d.info["scale"]["source"] == "sensor depth (at the SfM model's points)"


def test_fit_sphere():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    c, r = fit_sphere(np.array([1.0, 2.0, 3.0]) + 0.7 * d)
    assert np.allclose(c, [1, 2, 3], atol=1e-9) and abs(r - 0.7) < 1e-9


def test_hybrid_depth_on_without_depth_is_a_clear_error(hand_seq, tmp_path):
    from showme.errors import ShowmeError

    seq_dir = tmp_path / "no_depth"
    shutil.copytree(hand_seq, seq_dir, ignore=shutil.ignore_patterns("depth"))
    with pytest.raises(ShowmeError, match="no depth"):
        estimate_poses(seq_dir, "hybrid", tmp_path / "p.json", {"depth": "on"})
    with pytest.raises(ShowmeError, match="hybrid: setting 'depth' must be one of auto, on, off, not 'maybe'"):
        estimate_poses(seq_dir, "hybrid", tmp_path / "p.json", {"depth": "maybe"})
    with pytest.raises(ShowmeError, match=r"setting 'odometry' must be a dict of OdometryConfig settings "
                                          r"\(solver must be own or open3d, not 'open3D'\)"):
        estimate_poses(seq_dir, "hybrid", tmp_path / "p.json", {"odometry": {"solver": "open3D"}})


ROBOVISION = Path(__file__).resolve().parents[3] / "shared" / "data" / "robovision" / "2016_10_24__18_26_00"


@pytest.mark.skipif(not ROBOVISION.is_dir(), reason="../shared/data/robovision not available")
@pytest.mark.slow
def test_global_mapper_registers_a_real_ring_of_cameras(tmp_path):
    from showme.importers.robovision import import_robovision

    scene = tmp_path / "data"
    import_robovision(ROBOVISION, scene)
    seq = open_sequence(scene / ROBOVISION.name)
    pf, _ = estimate_poses(seq, "sfm-real-dark", tmp_path / "p.json", {"mapper": "global", "num_threads": 1})
    assert pf.num_estimated == 12 and "global mapper" in pf.info["pairing"]
    res = evaluate_rigid(pf.poses, seq.gt_poses(), metric_scale=False)  # the calibration is the truth
    # runs differ (0.2-4.6 degrees measured on this scene); a wrong solution is tens of degrees off
    assert res["rot_err_deg"] < 10.0, res["rot_err_deg"]


def test_unknown_mapper_is_a_clear_error(hand_seq, tmp_path):
    from showme.errors import ShowmeError

    with pytest.raises(ShowmeError, match="sfm: setting 'mapper' must be one of incremental, global, both"):
        estimate_poses(hand_seq, "sfm", tmp_path / "p.json", {"mapper": "magic"})


def test_sfm_rejects_a_bad_static_filter_value(hand_seq, tmp_path):
    import pytest

    from showme.errors import ShowmeError
    from showme.poses.run import estimate_poses

    with pytest.raises(ShowmeError, match="static_filter"):
        estimate_poses(hand_seq, "sfm", tmp_path / "p.json", {"static_filter": "sometimes"})


def test_dilation_band_keeps_only_the_pixels_that_move():
    """A textured square sliding right over a still textured background, its mask 4 pixels short on the
    right: the band that SIFT's dilation adds keeps the object's pixels the mask missed and the two rows
    and columns next to the mask (their 5-pixel patches overlap the object), and drops the rest, which
    is background that looks as it does in a compared frame (its keypoints would not move with the
    object)."""
    from showme.poses.sfm import dilated_mask

    rng = np.random.default_rng(0)
    frames, (h, w), r = 20, (60, 80), 7
    background = rng.integers(0, 255, (h, w)).astype(np.uint8)
    grey = np.repeat(background[None], frames, 0)
    masks = []
    for t in range(frames):
        grey[t, 20:40, 10 + t:30 + t] = rng.integers(0, 255, (20, 20))  # the object: columns 10+t .. 29+t
        m = np.zeros((h, w), bool)
        m[20:40, 10 + t:26 + t] = True  # its mask misses the last 4 columns
        masks.append(m)
    kernel = np.ones((2 * r + 1,) * 2, np.uint8)
    t = 10
    whole = dilated_mask(masks[t], kernel).astype(bool)
    kept = dilated_mask(masks[t], kernel, grey, t).astype(bool)
    assert whole.sum() == (20 + 2 * r) * (16 + 2 * r)  # the plain dilation: a rectangle r pixels wider
    assert (kept >= masks[t]).all() and (kept <= whole).all()  # the mask is kept whole, nothing outside the band
    assert kept[20:40, 36:40].all()  # the object's pixels the mask missed
    assert kept[18:20, 22:34].all() and kept[40:42, 22:34].all()  # the rows next to the mask
    assert not kept[20 - r:18, 22:34].any() and not kept[42:40 + r, 22:34].any()  # still background above, below
    assert not kept[22:38, 20 - r:18].any()  # background the object left (it looks as it did before)
    assert not kept[22:38, 42:40 + r].any()  # and background it is about to cover
    # without frames to compare, the band is kept whole
    assert (dilated_mask(masks[t], kernel, None, t) == whole).all()


def test_sfm_adds_loop_pairs_beyond_the_sequential_ones(hand_seq, tmp_path):
    """Past ``exhaustive_max_frames`` the sequential pairs (here up to 4 frames apart) get retrieved loop
    pairs further apart, matched by COLMAP into the database; the poses stay right."""
    import pycolmap

    pf, _ = estimate_poses(hand_seq, "sfm", tmp_path / "poses_sfm.json",
                           {"exhaustive_max_frames": 20, "overlap": 3, "loop_pairs": 4})
    assert "4 loop pairs a frame by retrieval" in pf.info["pairing"], pf.info["pairing"]
    work = tmp_path / f"sfm_{Path(hand_seq).name}"
    listed = [line.split() for line in (work / "loop_pairs.txt").read_text().splitlines()]
    assert listed and all(abs(int(a[:-4]) - int(b[:-4])) > 3 for a, b in listed)
    db = pycolmap.Database.open(str(work / "database.db"))
    try:
        names = {im.image_id: int(im.name[:-4]) for im in db.read_all_images()}
        pair_ids, _ = db.read_two_view_geometries()
        gaps = [abs(names[a] - names[b]) for a, b in map(pycolmap.pair_id_to_image_pair, pair_ids)]
    finally:
        db.close()
    assert max(gaps) > 4  # a verified pair that sequential matching would not have made
    res = evaluate_rigid(pf.poses, open_sequence(hand_seq).gt_poses(), metric_scale=False)
    assert res["rel_pose_quality"]["5cm_10deg"] > 60.0, res["rel_pose_quality"]


def test_hybrid_drops_a_largest_sfm_model_that_turns_otherwise_than_the_hand():
    """A symmetric object's wrong SfM model (here: turning about the opposite axis, as a can whose sides
    were matched onto each other) is the largest; the hand's rough orientations disagree with it by far
    more than with a right model, so it is left out and the right, smaller model places its frames."""
    from showme.geometry.rotations import rotvec_to_matrix
    from showme.geometry.transforms import make_transform
    from showme.poses.base import get_method

    rng = np.random.default_rng(2)
    frames = [f"{i:010d}" for i in range(60)]
    truth = {f: make_transform(rotvec_to_matrix(np.array([0.0, 0.05 * i, 0.0])), np.array([0.0, 0.0, 0.5]))
             for i, f in enumerate(frames)}
    hand = {f: make_transform(rotvec_to_matrix(rng.normal(scale=0.08, size=3)) @ T[:3, :3], T[:3, 3])
            for f, T in truth.items()}  # the hand: ~8° of noise per frame
    wrong = {f: make_transform(rotvec_to_matrix(np.array([0.0, -0.05 * i, 0.0])), np.array([0.0, 0.0, 2.0]))
             for i, f in enumerate(frames)}  # all 60 frames, turning the other way (model units)
    right = {f: make_transform(truth[f][:3, :3], 4.0 * truth[f][:3, 3]) for f in frames[20:50]}
    method = get_method("hybrid", {"depth": "off"})
    placed, used, _, _, dropped = method._place_models([wrong, right], hand, [None, None], [None, None],
                                                       backbone_free=True)
    assert [d["model"] for d in dropped] == [0] and dropped[0]["median_rot_disagreement_deg"] > 40.0
    assert [u["model"] for u in used] == [1] and used[0]["median_rot_disagreement_deg"] < 15.0
    assert sorted(placed) == frames[20:50]
    err = [np.rad2deg(np.arccos(np.clip((np.trace(placed[f][:3, :3].T @ truth[f][:3, :3]) - 1) / 2, -1, 1)))
           for f in placed]
    assert max(err) < 3.0  # one rotation offset, fitted on 30 noisy frames
    kept = get_method("hybrid", {"depth": "off", "max_backbone_rot_deg": 180.0})._place_models(
        [wrong, right], hand, [None, None], [None, None], backbone_free=True)
    assert kept[1][0]["model"] == 0  # without the check, the wrong model is the backbone


def test_every_loop_pair_needs_the_hand_gate(hand_seq, tmp_path):
    from showme.errors import ShowmeError

    with pytest.raises(ShowmeError, match="loop_pairs.*loop_prior hand"):
        estimate_poses(hand_seq, "sfm", tmp_path / "p.json", {"loop_pairs": -1, "loop_prior": "none"})
    with pytest.raises(ShowmeError, match="loop_pairs"):
        estimate_poses(hand_seq, "sfm", tmp_path / "p.json", {"loop_pairs": -3})
    assert not (tmp_path / "p.json").exists()



def _reordered_copy(src: Path, dst: Path, order: list[int]) -> Path:
    """``src``'s frames ``order`` as the frames 0, 1, ... of a new sequence ``dst`` (RGB, masks, GT poses,
    intrinsics; no depth): a video whose consecutive frames are not neighbouring views."""
    dst.mkdir(parents=True)
    for name in ("intrinsics.json", "registration.json"):
        if (src / name).exists():
            shutil.copy(src / name, dst / name)
    shutil.copytree(src / "gt_mesh", dst / "gt_mesh")
    for sub in ("rgb", "masks", "icp_res"):
        (dst / sub).mkdir()
        entries = sorted((src / sub).iterdir())
        for new, old in enumerate(order):
            e = entries[old]
            target = dst / sub / (f"{new:010d}" + e.suffix)
            (shutil.copytree if e.is_dir() else shutil.copy)(e, target)
    return dst


def test_every_pair_joins_a_video_that_sequential_matching_breaks(hand_seq, tmp_path):
    """Frames whose neighbours in time are views far apart (two stretches of the motion interleaved, one
    sequential neighbour a frame): the sequential pairs leave most frames out, so ``all_pairs_fallback``
    matches every pair, and that model, which registers more frames and turns as the hand does, is kept;
    the poses it gives are right. Off, the broken model stays."""
    order = [k for i in range(12) for k in (i, 12 + i)]
    seq = _reordered_copy(Path(hand_seq), tmp_path / "seq" / "20230101000000", order)
    conf = {"exhaustive_max_frames": 10, "overlap": 1, "loop_pairs": 0}
    off, _ = estimate_poses(seq, "sfm", tmp_path / "off" / "poses_sfm.json", {**conf, "all_pairs_fallback": False})
    on, _ = estimate_poses(seq, "sfm", tmp_path / "on" / "poses_sfm.json", conf)
    assert not off.info["all_pairs"] and on.info["all_pairs"], on.info["pairing"]
    assert "every pair" in on.info["pairing"]
    assert off.num_estimated < 0.95 * len(order) <= on.num_estimated, (off.info["model_sizes"], on.info["model_sizes"])
    res = evaluate_rigid(on.poses, open_sequence(seq).gt_poses(), metric_scale=False)
    assert res["rel_pose_quality"]["5cm_10deg"] > 60.0 and res["rot_err_deg"] < 10.0, res
    assert (tmp_path / "on" / "sfm_20230101000000" / "database_all.db").is_file()
    # the same model against a hand gate tighter than its measured disagreement (10.6°): taken for a
    # folded model, so the first one stays
    strict, _ = estimate_poses(seq, "sfm", tmp_path / "strict" / "poses_sfm.json", {**conf, "fold_max_rot_deg": 5.0})
    assert not strict.info["all_pairs"] and strict.num_estimated == off.num_estimated


def test_sfm_refines_its_model_by_the_silhouettes_and_says_so(sfm_result):
    """The model registers every frame of a sequence with masks: the silhouette refinement ran, lowered the
    misfit, and the poses file and ``showme info`` say so."""
    from showme.data.summary import format_poses_file_summary, poses_file_summary

    pf, path = sfm_result
    ref = pf.info["silhouette_refine"]
    assert ref["kept"] and ref["misfit_after"] < ref["misfit_before"], ref
    assert pf.info["timings"]["silhouette_refine_s"] > 0
    assert "silhouette refinement: 2 passes, corrections" in format_poses_file_summary(poses_file_summary(path))


def test_silhouette_refinement_takes_the_bend_out_of_a_model(sfm_result, hand_seq):
    """A model bent as a texture-poor object's sliding keypoints bend it (a rotation about one axis that
    grows from -4° to +4° through the video): sfm's refinement, the code path its models take, brings
    the poses back towards the truth. Its first pass takes most of the bend out; on these 40 frames the
    second (the default's) fits the silhouettes closer (misfit 0.021 -> 0.002) but gives some back
    (rotation error 3.31° bent, 2.11° after one pass, 2.59° after two): a short video's hull is loose."""
    from showme.geometry.rotations import rotvec_to_matrix
    from showme.geometry.transforms import make_transform
    from showme.masks import MaskSource
    from showme.poses.base import get_method

    pf, _ = sfm_result
    seq = open_sequence(hand_seq)
    frames = [f for f in seq.frame_ids if pf.poses.get(f) is not None]
    bend = np.radians(np.linspace(-4.0, 4.0, len(frames)))
    bent = {f: np.asarray(pf.poses[f]) @ make_transform(rotvec_to_matrix(np.array([0.0, a, 0.0])), np.zeros(3))
            for f, a in zip(frames, bend)}
    gt = seq.gt_poses()
    before = evaluate_rigid(bent, gt, metric_scale=False)["rot_err_deg"]
    for passes, bound in ((1, 0.75), (2, 0.85)):
        refined, info = get_method("sfm", {"silhouette_passes": passes})._silhouette_refined(
            seq, bent, MaskSource(seq, "auto"))
        assert info["kept"] and info["passes"] == passes and sorted(refined) == sorted(bent)
        after = evaluate_rigid(refined, gt, metric_scale=False)["rot_err_deg"]
        assert after < bound * before, (passes, before, after)


def test_silhouette_refinement_runs_on_models_of_half_the_frames_or_more_with_masks(monkeypatch, hand_seq):
    """``silhouette_refine: auto`` refines a model that registers at least ``silhouette_min_share`` of the
    frames, never without masks; a short video takes fewer steps (each frame drawn as often as in a
    300-frame one), unless ``silhouette.iterations`` is set; a bad key is a one-line error."""
    import showme.poses.silhouette as silhouette
    from showme.errors import ShowmeError
    from showme.poses.base import get_method

    sfm = get_method("sfm")
    assert sfm._refines_by_silhouettes("sequence", 150, 300) and not sfm._refines_by_silhouettes("sequence", 149, 300)
    assert not sfm._refines_by_silhouettes("none", 300, 300)
    assert get_method("sfm", {"silhouette_refine": "on"})._refines_by_silhouettes("background", 12, 300)
    assert not get_method("sfm", {"silhouette_refine": "off"})._refines_by_silhouettes("sequence", 300, 300)
    steps = []
    monkeypatch.setattr(silhouette, "refine_by_coherence",
                        lambda P, Ks, masks, cfg: (steps.append(cfg.iterations) or P, {"kept": False}))
    camera = open_sequence(hand_seq).intrinsics()
    for n, conf in ((300, {}), (40, {}), (200, {}), (40, {"silhouette.iterations": 250})):
        model = {f"{i:010d}": np.eye(4) for i in range(n)}
        seq = SimpleNamespace(seq_id="s", frame_ids=sorted(model), intrinsics=lambda fid=None: camera)
        get_method("sfm", conf)._silhouette_refined(seq, model, lambda f: None)
    assert steps == [400, 100, 275, 250]
    with pytest.raises(ShowmeError, match=r"sfm: setting 'silhouette' must be a dict of SilhouetteConfig settings "
                                          r"\(bogus is not one\).*use some of .*iterations"):
        get_method("sfm", {"silhouette": {"bogus": 1}})
    with pytest.raises(ShowmeError, match=r"sfm: setting 'silhouette' must be a dict of SilhouetteConfig settings "
                                          r"\(max_end_misfit=-1.0 must be >= 0"):
        get_method("sfm", {"silhouette.max_end_misfit": -1.0})


def test_silhouette_refinement_passes_start_from_the_poses_the_last_one_kept(monkeypatch, hand_seq):
    """``silhouette_passes``: each pass refines the poses the previous one kept, a pass that is not kept
    ends them, and the corrections reported are those of all kept passes together."""
    import showme.poses.silhouette as silhouette
    from showme.errors import ShowmeError
    from showme.geometry.rotations import rotation_about_axis
    from showme.poses.base import get_method

    calls = []

    def one_degree_more(P, Ks, masks, cfg):  # kept twice (misfit 0.5 -> 0.3 -> 0.2), then not
        calls.append(P.copy())
        kept = len(calls) <= 2
        out = P.copy()
        out[:, :3, :3] = rotation_about_axis(np.array([0.0, 0.0, 1.0]), np.radians(1.0)) @ P[:, :3, :3]
        before, after = [(0.5, 0.3), (0.3, 0.2), (0.2, 0.25)][len(calls) - 1]
        return out, {"kept": kept, "misfit_before": before, "misfit_after": after, "median_correction_deg": 1.0,
                     "max_correction_deg": 1.0}

    monkeypatch.setattr(silhouette, "refine_by_coherence", one_degree_more)
    camera = open_sequence(hand_seq).intrinsics()
    model = {f"{i:010d}": np.eye(4) for i in range(40)}
    seq = SimpleNamespace(seq_id="s", frame_ids=sorted(model), intrinsics=lambda fid=None: camera)
    out, info = get_method("sfm")._silhouette_refined(seq, model, lambda f: None)  # two passes, the default
    assert len(calls) == 2 and np.allclose(calls[1][0][:3, :3], out["0000000000"][:3, :3] @ np.linalg.inv(
        rotation_about_axis(np.array([0.0, 0.0, 1.0]), np.radians(1.0))))
    assert info["passes"] == 2 and info["kept"] and info["misfit_before"] == 0.5 and info["misfit_after"] == 0.2
    assert info["median_correction_deg"] == pytest.approx(2.0) and info["max_correction_deg"] == pytest.approx(2.0)
    calls.clear()
    out, info = get_method("sfm", {"silhouette_passes": 4})._silhouette_refined(seq, model, lambda f: None)
    assert len(calls) == 3 and info["passes"] == 2 and info["misfit_after"] == 0.2  # the third not kept: ended
    assert info["median_correction_deg"] == pytest.approx(2.0)
    with pytest.raises(ShowmeError, match="sfm: setting 'silhouette_passes' must be 1 or more"):
        get_method("sfm", {"silhouette_passes": 0})


def test_hybrid_bridges_the_largest_models_short_gaps_with_its_own_motion():
    """``gap_interp_max``: frames in a gap of at most that many frames between the largest model's frames
    (a smaller model's there, placed by the hand, or none) take the poses interpolated between the gap's
    two ends, which for an object turning and moving at a constant rate are the true ones; a longer gap
    keeps what it had."""
    from showme.geometry.rotations import geodesic_distance, rotvec_to_matrix
    from showme.geometry.transforms import make_transform
    from showme.poses.hybrid import Hybrid

    frames = [f"{i:010d}" for i in range(40)]
    truth = {f: make_transform(rotvec_to_matrix(np.array([0.0, 0.03 * i, 0.01 * i])),
                               np.array([0.002 * i, 0.0, 0.5])) for i, f in enumerate(frames)}
    short, long = frames[10:14], frames[25:37]  # 4 and 12 frames the largest model misses
    backbone = [f for f in frames if f not in short + long]
    off = make_transform(rotvec_to_matrix(np.array([0.2, 0.0, 0.0])), np.array([0.03, 0.0, 0.0]))
    out = {f: truth[f] for f in backbone}
    out.update({f: off @ truth[f] for f in short[:2] + long[:3]})  # a smaller model's frames, 11° and 3 cm off
    out.update({f: None for f in short[2:] + long[3:]})
    n = Hybrid._interpolate_short_gaps(out, frames, backbone, max_gap=10)
    assert n == len(short)
    for f in short:
        assert np.degrees(geodesic_distance(out[f][:3, :3], truth[f][:3, :3])) < 1e-6
        assert np.allclose(out[f][:3, 3], truth[f][:3, 3], atol=1e-9)
    assert all(np.allclose(out[f], off @ truth[f]) for f in long[:3]) and all(out[f] is None for f in long[3:])
    assert Hybrid._interpolate_short_gaps(out, frames, backbone, max_gap=12) == len(short) + len(long)
    assert np.degrees(geodesic_distance(out[long[0]][:3, :3], truth[long[0]][:3, :3])) < 1e-6


def test_hybrid_takes_a_given_sfm_file_instead_of_running_sfm(sfm_result, hand_seq, tmp_path):
    """``sfm_file`` (what ``showme run`` passes when its intrinsics stage's SfM run is kept): the same
    poses as the hybrid that ran that sfm itself, and no sfm run in the hybrid's folder."""
    from showme.poses.base import get_method

    pf_sfm, sfm_path = sfm_result
    ran, _ = estimate_poses(hand_seq, "hybrid", sfm_path.with_name("poses_hybrid_rgb.json"), {"depth": "off"})
    given, _ = estimate_poses(hand_seq, "hybrid", tmp_path / "poses_hybrid.json",
                              {"depth": "off", "sfm_file": str(sfm_path)})
    assert not (tmp_path / "poses_sfm.json").exists() and not list(tmp_path.glob("sfm_*"))
    assert given.num_estimated == len(ran.poses)
    assert max(np.abs(given.poses[f] - ran.poses[f]).max() for f in ran.poses) < 1e-9
    # a further model whose focal length is not the sequence's (a free-focal run gives each model its own)
    # is left out; one with the sequence's is kept
    from showme.data.poses_file import PosesFile, write_poses

    fx = open_sequence(hand_seq).intrinsics().fx
    m = {f: np.eye(4).tolist() for f in list(pf_sfm.poses)[:5]}
    info = {**pf_sfm.info, "other_models": [m, m], "model_sizes": [pf_sfm.num_estimated, 5, 5],
            "cameras": [[[fx, fx, 320.0, 180.0]], [[fx * 1.01, fx, 320.0, 180.0]], [[fx * 1.5, fx, 320.0, 180.0]]],
            "object_centres": [None, [0, 0, 1], [0, 0, 2]], "depth_scales": [None, None, None]}
    path = write_poses(tmp_path / "given.json", PosesFile(pf_sfm.sequence, "sfm", pf_sfm.poses, False,
                                                          settings=pf_sfm.settings, info=info))
    pf, _ = get_method("hybrid", {"sfm_file": str(path)})._given_sfm(open_sequence(hand_seq))
    assert len(pf.info["other_models"]) == 1 and pf.info["object_centres"] == [None, [0, 0, 1]]
    assert pf.info["model_sizes"] == [pf_sfm.num_estimated, 5]


def test_hybrid_sfm_file_errors_name_the_file(sfm_result, hand_seq, tmp_path):
    from showme.errors import ShowmeError

    with pytest.raises(ShowmeError, match="names no file"):
        estimate_poses(hand_seq, "hybrid", tmp_path / "a.json", {"depth": "off", "sfm_file": str(tmp_path / "no.json")})
    hand_path = sfm_result[1].with_name("poses_hand-fixed.json")
    estimate_poses(hand_seq, "hand-fixed", hand_path)
    with pytest.raises(ShowmeError, match="not of sfm") as e:
        estimate_poses(hand_seq, "hybrid", tmp_path / "b.json", {"depth": "off", "sfm_file": str(hand_path)})
    assert str(hand_path) in e.value.one_line()
