"""``showme demo``: everything the toolkit does so far, on a built-in example.

It generates the built-in synthetic sequence (``showme synth --preset demo``),
summarises and validates it, runs the real hand-keypoint detector and the
stage-1 methods ``sfm``, ``hand-fixed`` and ``hybrid`` on it and scores them,
and reconstructs it with the robust visual hull (stage 2) from the GT poses
and from the hybrid's poses, scored against the GT scan.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from showme.data.joints_file import write_joints
from showme.data.sequence import open_dataset
from showme.data.summary import dataset_summary, format_summary
from showme.data.validate import validate_path
from showme.evaluate.hand import evaluate_hand
from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
from showme.evaluate.rigid import evaluate_rigid


def _say(msg: str) -> None:
    print(msg, flush=True)


def run_demo(out: str | Path = "demo_out", frames: int = 90, seed: int = 0) -> dict:
    """Generate the built-in synthetic sequence under ``out`` and run every available step on it."""
    from dataclasses import replace

    from showme.synth.contact_sheet import contact_sheet
    from showme.synth.generate import generate_dataset, preset

    t0 = time.time()
    out = Path(out)
    _say("showme demo: everything the toolkit can do so far.")
    _say("Built: the SHOWMe data layout, the synthetic generator, stage 1 (pose estimation), stage 2 "
         "(reconstruction) and the whole evaluation protocol. Not built yet: the benchmark runner and reports, "
         "the annotation pipeline, `showme run`.\n")

    root = out / "data"
    cfg = replace(preset("demo"), frames=frames, seed=seed)
    _say(f"1. showme synth --preset demo: {cfg.frames} frames at {cfg.width}x{cfg.height} -> {root}")
    (seq_dir,) = generate_dataset(root, cfg)
    sheet = contact_sheet([seq_dir], out / "contact_sheet.png")
    _say(f"   contact sheet (frames with the hand / object / arm masks): {sheet}")

    _say("\n2. showme info")
    _say("\n".join("   " + line for line in format_summary(dataset_summary(root)).splitlines()))

    _say("\n3. showme validate")
    for r in validate_path(root, decode_images=False):
        _say(f"   {r.seq_id}: {'ok' if r.ok else r.problems}" + ("; " + "; ".join(r.notes) if r.notes else ""))

    (seq,) = open_dataset(root)
    results: dict = {"sequence": seq.seq_id, "meta": {k: seq.meta.get(k) for k in (
        "object", "size_class", "texture_class", "grasp_type")}}
    _say(f"\n4. The real hand-keypoint detector (MediaPipe HandLandmarker) on every frame of {seq.seq_id}")
    from showme.poses.base import get_method

    # the same detections (cached in the estimates folder) serve the hand methods of step 5
    est_dir = out / "estimates" / seq.seq_id
    jf = get_method("hand-fixed").joints_file(seq, est_dir)
    write_joints(est_dir / "joints_mediapipe-pnp.json", jf)
    h = evaluate_hand(jf.joints, seq.gt_joints())
    h.pop("per_frame_mpjpe_mm", None)
    results["hand"] = h
    fmt = (lambda v: "n/a" if v is None else f"{v:.1f} mm")
    _say(f"   detection {h['detection_rate']:.1f}% of frames; MPJPE {fmt(h['mpjpe_mm'])}, PA-MPJPE "
         f"{fmt(h['pa_mpjpe_mm'])}, PCK@30mm {h['pck_30mm']:.1f}%, AUC(0-100mm) {h['auc_0_100mm']:.1f}% "
         "(the paper's DOPE on real data: 26.9 / 12.4 mm, 64.6%)")

    gt = seq.gt_poses()
    _say("\n5. Stage 1 (showme poses): SfM, the hand route and the hybrid, scored against the GT poses")
    from showme.poses.run import estimate_poses

    results["poses"] = {}
    estimated = {}
    for method in ("sfm", "hand-fixed", "hybrid"):
        pf, path = estimate_poses(seq, method, out / "estimates" / seq.seq_id / f"poses_{method}.json")
        estimated[method] = pf
        r = evaluate_rigid(pf.poses, gt, metric_scale=pf.metric_scale)
        r.pop("per_frame")
        results["poses"][method] = r
        rot = "n/a" if r["rot_err_deg"] is None else f"{r['rot_err_deg']:.2f} deg"
        tr = "n/a" if r["trans_err_m"] is None else f"{r['trans_err_m'] * 100:.2f} cm"
        _say(f"   {method:10s} ({pf.info.get('seconds')} s): rot. error {rot}, trans. error {tr} after a "
             f"{'rigid' if pf.metric_scale else 'similarity'} alignment, detection {r['detection_rate']:.0f}%, "
             f"relative pose quality @2cm&4deg {r['rel_pose_quality']['2cm_4deg']:.0f}%, "
             f"@5cm&10deg {r['rel_pose_quality']['5cm_10deg']:.0f}%")

    _say("\n6. Stage 2 (showme reconstruct): the robust visual hull from the GT poses and from the hybrid's poses")
    from showme.recon.run import reconstruct

    results["recon"] = {}
    gt_scan = seq.ho_mesh()
    for label, poses, align in (("gt", seq.gt_poses_file(), "none"), ("hybrid", estimated["hybrid"], "icp")):
        _, mesh = reconstruct(seq, poses, "vh", out=est_dir / f"recon_vh_{label}.ply")
        transform = None if align == "none" else np.asarray(results["poses"]["hybrid"]["alignment"]["matrix"])
        rr = evaluate_reconstruction(mesh, gt_scan, ReconEvalConfig(seed=seed, align=align), transform=transform)
        results["recon"][f"vh_{label}"] = {k: rr[k] for k in ("acc_cm", "comp_cm", "acc_ratio_5mm",
                                                               "comp_ratio_5mm", "fscore_5mm", "fscore_2mm")}
        _say(f"   vh from {label:6s} poses -> {mesh}: Acc. {rr['acc_cm']:.2f} cm, Comp. {rr['comp_cm']:.2f} cm, "
             f"F@5mm {rr['fscore_5mm']:.1f}%, F@2mm {rr['fscore_2mm']:.1f}% (alignment: {align})")
    _say("   (fdr and sdf take minutes: showme reconstruct SEQUENCE --poses FILE --method fdr|sdf)")

    results["seconds"] = round(time.time() - t0, 1)
    (out / "demo_results.json").write_text(json.dumps(results, indent=1, default=float))
    _say(f"\nDone in {results['seconds']} s. Results: {out / 'demo_results.json'}; data: {root}")
    return results
