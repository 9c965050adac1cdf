"""``showme demo``: everything the toolkit does so far, on a built-in example.

What exists now is the foundation: the SHOWMe data layout (read, write,
validate, summarise, mask rendering) and the whole evaluation protocol.
Stage 1 (pose estimation) and stage 2 (reconstruction) are not built yet, so
the demo scores *simulated* estimates (GT perturbed in known ways) and says so.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np

from showme.data.fixture import FixtureConfig, write_fixture_sequence
from showme.data.joints_file import JointsFile, write_joints
from showme.data.masks import render_gt_masks
from showme.data.meshes import geometry_from_arrays, save_geometry
from showme.data.poses_file import PosesFile, write_poses
from showme.data.sequence import open_dataset
from showme.data.summary import dataset_summary, format_summary
from showme.data.validate import validate_path
from showme.evaluate.hand import evaluate_hand
from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
from showme.evaluate.rigid import evaluate_rigid
from showme.geometry.rotations import rotation_about_axis, rotvec_to_matrix
from showme.geometry.transforms import invert, make_sim3, make_transform


def _say(msg: str) -> None:
    print(msg, flush=True)


def simulated_sfm_poses(gt: dict[str, np.ndarray], rng: np.random.Generator, drop_every: int = 4) -> dict:
    """GT poses as an SfM run would give them: another frame and scale (x3.7), noise, unregistered frames."""
    S = make_sim3(3.7, rotation_about_axis([1, 2, 3], 1.1), [0.3, -0.2, 1.0])  # gt frame -> sfm frame
    out = {}
    for k, (f, T) in enumerate(sorted(gt.items())):
        if k % drop_every == drop_every - 1:
            out[f] = None
            continue
        noise = make_transform(rotvec_to_matrix(rng.normal(0, np.deg2rad(1.0), 3)), rng.normal(0, 0.002, 3))
        Tn = noise @ T  # cam_from_obj with noise, metres
        Si = invert(S)
        M = Tn @ Si  # cam_from_sfm, with scale 1/3.7 in the linear part
        R = M[:3, :3] * 3.7
        out[f] = make_transform(R, M[:3, 3] * 3.7)
    return out


def run_demo(out: str | Path = "demo_out", frames: int = 12, seed: int = 0) -> dict:
    """Write a small example dataset under ``out`` and run every available step on it."""
    t0 = time.time()
    out = Path(out)
    if (out / "data").exists():
        shutil.rmtree(out / "data")
    if (out / "data_depth").exists():
        shutil.rmtree(out / "data_depth")
    rng = np.random.default_rng(seed)
    _say("showme demo: what the toolkit can do so far (foundation: data layout + evaluation protocol).")
    _say("Stage 1 (poses) and stage 2 (reconstruction) are not built yet; their outputs below are SIMULATED "
         "from the ground truth, to show the evaluation.\n")

    _say(f"1. Writing a procedural example dataset in the SHOWMe release layout -> {out / 'data'}")
    root = out / "data"
    write_fixture_sequence(root, "20220705173214", FixtureConfig(num_frames=frames, mesh_units="mm", seed=seed))
    write_fixture_sequence(root, "20220705180000", FixtureConfig(num_frames=frames, mesh_units="m",
                                                                 depth="release", masks=False, seed=seed + 1))
    _say("   two sequences: one with millimetre meshes and depth beside the RGB, one with metre meshes, depth in "
         "the separate data_depth/ tree and no masks; both have a frame without a pose and a pose without a frame.")

    _say("\n2. showme info")
    _say("\n".join("   " + line for line in format_summary(dataset_summary(root)).splitlines()))

    _say("\n3. showme validate")
    reports = validate_path(root)
    for r in reports:
        _say(f"   {r.seq_id}: {'ok' if r.ok else r.problems}; " + "; ".join(r.notes))

    seqs = open_dataset(root)
    _say("\n4. showme render-masks: label masks from the registered GT meshes for the sequence without masks")
    written = render_gt_masks(seqs[1])
    _say(f"   wrote {len(written)} masks into {seqs[1].path / 'masks'}")

    results: dict = {"sequences": {}}
    for seq in seqs:
        res: dict = {}
        gt = seq.gt_poses()
        _say(f"\n5. Evaluating simulated estimates on {seq.seq_id} ({len(seq)} frames, {len(gt)} with GT pose)")
        sfm = simulated_sfm_poses(gt, rng)
        pf = write_poses(out / "estimates" / seq.seq_id / "poses_simulated-sfm.json",
                         PosesFile(seq.seq_id, "simulated-sfm", sfm, metric_scale=False,
                                   settings={"simulated": True, "rot_noise_deg": 1.0, "trans_noise_m": 0.002}))
        r = evaluate_rigid(sfm, gt, metric_scale=False)
        r.pop("per_frame")
        res["poses"] = r
        _say(f"   poses ({pf.name}): rot. error {r['rot_err_deg']:.2f} deg, trans. error {r['trans_err_m'] * 100:.2f}"
             f" cm after a similarity alignment (scale {r['alignment']['scale']:.3f}), detection "
             f"{r['detection_rate']:.0f}%, relative pose quality @2cm&4deg {r['rel_pose_quality']['2cm_4deg']:.0f}%, "
             f"@5cm&10deg {r['rel_pose_quality']['5cm_10deg']:.0f}%")

        gtj = seq.gt_joints()
        est_j = {f: (None if k % 5 == 4 else J + rng.normal(0, 0.008, J.shape) + [0.02, 0, 0])
                 for k, (f, J) in enumerate(sorted(gtj.items()))}
        write_joints(out / "estimates" / seq.seq_id / "joints_simulated.json",
                     JointsFile(seq.seq_id, "simulated", est_j, settings={"simulated": True, "noise_m": 0.008}))
        h = evaluate_hand(est_j, gtj)
        h.pop("per_frame_mpjpe_mm", None)
        res["hand"] = h
        _say(f"   hand keypoints: MPJPE {h['mpjpe_mm']:.1f} mm, PA-MPJPE {h['pa_mpjpe_mm']:.1f} mm, PCK@30mm "
             f"{h['pck_30mm']:.1f}%, AUC {h['auc_0_100mm']:.1f}%, detection {h['detection_rate']:.0f}%")

        scan = seq.ho_mesh()
        V = scan.vertices + rng.normal(0, 0.0015, scan.vertices.shape)
        keep_faces = scan.faces[scan.vertices[scan.faces].mean(1)[:, 2] < 0.03]  # top of the object missing
        pred = geometry_from_arrays(V, keep_faces, units="m")
        save_geometry(pred, out / "estimates" / seq.seq_id / "mesh_simulated.ply")
        rr = evaluate_reconstruction(pred, scan, ReconEvalConfig(samples=50_000, seed=seed))
        displaced = pred.transformed(make_transform(rotation_about_axis([0, 1, 0], 0.35), [0.03, -0.01, 0.02]))
        ri = evaluate_reconstruction(displaced, scan, ReconEvalConfig(samples=50_000, seed=seed, align="icp"))
        res["recon"] = {k: rr[k] for k in ("acc_cm", "comp_cm", "acc_ratio_5mm", "comp_ratio_5mm", "fscore_5mm")}
        res["recon_icp_from_displaced"] = {k: ri[k] for k in ("acc_cm", "comp_cm", "fscore_5mm")}
        _say(f"   reconstruction (scan + 1.5 mm noise, top cut off): Acc. {rr['acc_cm']:.2f} cm, Comp. "
             f"{rr['comp_cm']:.2f} cm, F@5mm {rr['fscore_5mm']:.1f}%; the same displaced by 20 deg / 3.7 cm and "
             f"aligned by ICP: F@5mm {ri['fscore_5mm']:.1f}%")
        results["sequences"][seq.seq_id] = res

    results["seconds"] = round(time.time() - t0, 1)
    (out / "demo_results.json").write_text(json.dumps(results, indent=1))
    _say(f"\nDone in {results['seconds']} s. Results: {out / 'demo_results.json'}; example data: {root}")
    return results
