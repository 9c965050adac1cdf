"""The annotation pipeline against the exact ground truth of synthetic RGB-D sequences.

Prints, per sequence and overall:
- segmentation: mean IoU of the depth masks against the GT hand-object masks;
- ICP tracking: median rotation / translation error (of the scan centre, mm) from the GT first pose
  and from global registration (no --init), on noise-free depth ("GT depth") and with RealSense-like
  noise;
- refinement: on GT poses perturbed by --perturb-deg / --perturb-mm per frame, rotation and translation
  errors before and after, the share of frames that improved, the run time;
- hand registration: mean vertex distance of the fitted anny hand to the GT hand, started from the GT
  keypoints plus 5 mm noise ("manual" clicks) and from the detector.

    python benchmarks/bench_annotate.py [--sequences 4] [--frames 60] [--refine-frames 60] [--out bench_data/annotate]
        [--track LABEL:KEY=VALUE,...] [--track-only]

``--track`` (repeatable) adds a tracker variant measured in the same run beside the default, e.g.
``--track open3d:icp_solver=open3d``; ``--track-only`` leaves out the hand registration and refinement.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np


def _errors(P, G, centre):
    from showme.geometry.rotations import geodesic_distance

    rot = float(np.degrees(geodesic_distance(P[:3, :3], G[:3, :3])))
    trans = float(np.linalg.norm((P[:3, :3] @ centre + P[:3, 3]) - (G[:3, :3] @ centre + G[:3, 3])) * 1e3)
    return rot, trans


def _dataset(root: Path, n: int, frames: int, noise: bool) -> list[Path]:
    from showme.synth.generate import generate_dataset, preset

    cfg = preset("bench")
    cfg.sequences, cfg.frames, cfg.depth_noise = n, frames, noise
    return generate_dataset(root, cfg)


def _perturb(gt: dict, frames, centre, deg: float, mm: float, seed: int = 0) -> dict:
    from showme.geometry.rotations import rotvec_to_matrix

    rng = np.random.default_rng(seed)
    out = {}
    for f in frames:
        a = rng.normal(size=3)
        dR = rotvec_to_matrix(np.radians(deg) * a / np.linalg.norm(a))
        P = gt[f]
        c = P[:3, :3] @ centre + P[:3, 3]
        R = dR @ P[:3, :3]
        d = rng.normal(size=3)
        Q = np.eye(4)
        Q[:3, :3], Q[:3, 3] = R, c + mm * 1e-3 * d / np.linalg.norm(d) - R @ centre
        out[f] = Q
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sequences", type=int, default=4)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--refine-frames", type=int, default=60, help="frames of each refinement run")
    ap.add_argument("--refine-sequences", type=int, default=1)
    ap.add_argument("--refine-grid", action="store_true", help="the full λ grid search (default: its first pair)")
    ap.add_argument("--perturb-deg", type=float, default=2.0)
    ap.add_argument("--perturb-mm", type=float, default=3.0)
    ap.add_argument("--out", type=Path, default=Path("bench_data/annotate"))
    ap.add_argument("--track", action="append", default=[], help="LABEL:KEY=VALUE,... a tracker variant (TrackConfig)")
    ap.add_argument("--track-only", action="store_true", help="only segmentation and ICP tracking")
    args = ap.parse_args()

    from showme.geometry.clouds import ScanModel
    from showme.annotate.hand_fit import HandFitConfig, register_hand
    from showme.annotate.pipeline import detected_keypoints
    from showme.annotate.refine import RefineConfig, refine_poses
    from showme.annotate.segment import frame_points, segment_sequence
    from showme.masks.depth import read_segmentation
    from showme.annotate.track import TrackConfig, track_sequence
    from showme.annotate.voxel_scan import voxelize_scan
    from showme.data.sequence import open_sequence
    from showme.geometry.transforms import invert, transform_points

    variants = {"": TrackConfig()}
    for text in args.track:
        label, _, pairs = text.partition(":")
        kv = dict(p.split("=", 1) for p in pairs.split(",") if p)
        base = TrackConfig()
        variants[label] = TrackConfig(**{k: type(getattr(base, k))(v) for k, v in kv.items()})
    noisy = _dataset(args.out / "noisy", args.sequences, args.frames, True)
    clean = _dataset(args.out / "clean", args.sequences, args.frames, False)
    rows, seg_all, summary = [], [], {}
    for k, (dn, dc) in enumerate(zip(noisy, clean)):
        row = {"sequence": dn.name}
        seq = open_sequence(dn)
        meta = seq.meta
        row["object"] = f"{meta.get('object')} ({meta.get('size_class')}, {meta.get('texture_class')})"
        work = args.out / "work" / dn.name
        segment_sequence(seq, work / "noisy")
        ious = []
        for f in seq.frame_ids:
            m, g = read_segmentation(work / "noisy", f), np.isin(seq.mask(f), (1, 2))
            ious.append((m & g).sum() / max((m | g).sum(), 1))
        row["seg_iou"] = float(np.mean(ious))
        seg_all += ious
        mesh = seq.ho_mesh().mesh
        model = ScanModel.from_mesh(mesh)
        gt = seq.gt_poses()
        for label, d in (("gt_depth", dc), ("noisy", dn)):
            s = open_sequence(d)
            root = work / label
            if label == "gt_depth":
                segment_sequence(s, root)
            for (init_name, init), (vname, tcfg) in itertools.product(
                    (("gt_init", gt[s.frame_ids[0]]), ("global", None)), variants.items()):
                t0 = time.time()
                res = track_sequence(model, lambda f: frame_points(s, root, f), s.frame_ids, tcfg, init)
                e = np.array([_errors(res.poses[f], gt[f], model.centre) for f in s.frame_ids if res.poses[f] is not None])
                row[f"icp_{label}_{init_name}{'_' + vname if vname else ''}"] = {"rot_med": float(np.median(e[:, 0])), "trans_med": float(np.median(e[:, 1])),
                                                   "posed": len(e), "frames": len(s.frame_ids),
                                                   "s_per_frame": (time.time() - t0) / len(s.frame_ids)}
        if args.track_only:
            rows.append(row)
            print(json.dumps(row), flush=True)
            continue
        # hand registration
        f0 = seq.frame_ids[0]
        kp_gt = transform_points(invert(gt[f0]), seq.joints(f0))
        gt_v = np.asarray(seq.hand_mesh().mesh.vertices)
        for src in ("manual", "detector"):
            kp = kp_gt + np.random.default_rng(k).normal(scale=0.005, size=kp_gt.shape) if src == "manual" else \
                detected_keypoints(seq, work / "noisy", gt)
            fit = register_hand(mesh, seq.obj_mesh().mesh, kp, HandFitConfig())
            row[f"hand_{src}_mm"] = float(np.linalg.norm(fit.vertices - gt_v, axis=1).mean() * 1e3)
            row[f"hand_{src}_s"] = fit.seconds
        # refinement
        if k < args.refine_sequences:
            frames = seq.frame_ids[:args.refine_frames]
            centre = 0.5 * (mesh.vertices.min(0) + mesh.vertices.max(0))
            pert = _perturb(gt, frames, centre, args.perturb_deg, args.perturb_mm, seed=k)
            cfg = RefineConfig()
            if not args.refine_grid:
                cfg.grid = cfg.grid[:1]
            vox = voxelize_scan(mesh, cfg.resolution)
            res = refine_poses(mesh, vox, frames, pert, seq.rgb, lambda f: read_segmentation(work / "noisy", f),
                               lambda f: seq.intrinsics(f).K, cfg)
            b = np.array([_errors(pert[f], gt[f], centre) for f in frames])
            a = np.array([_errors(res.poses[f], gt[f], centre) for f in frames])
            row["refine"] = {"frames": len(frames), "rot_before": float(b[:, 0].mean()), "rot_after": float(a[:, 0].mean()),
                             "trans_before": float(b[:, 1].mean()), "trans_after": float(a[:, 1].mean()),
                             "rot_improved": float(np.mean(a[:, 0] < b[:, 0])),
                             "trans_improved": float(np.mean(a[:, 1] < b[:, 1])), "seconds": res.seconds,
                             "grid": res.grid_losses, "kept_input": len(res.kept_input)}
        rows.append(row)
        print(json.dumps(row), flush=True)

    print("\n## Segmentation (depth band minus sleeve; IoU against the GT hand-object masks)")
    for r in rows:
        print(f"  {r['sequence']} {r['object']:<45} IoU {r['seg_iou']:.3f}")
    print(f"  mean over all frames: {np.mean(seg_all):.3f}  (target >= 0.9)")
    print("\n## ICP tracking: median rotation error (deg) / translation of the scan centre (mm), frames posed")
    for label, init, vname in itertools.product(("gt_depth", "noisy"), ("gt_init", "global"), variants):
        key = f"icp_{label}_{init}{'_' + vname if vname else ''}"
        vals = [r[key] for r in rows]
        cells = "  ".join(f"{v['rot_med']:.2f}/{v['trans_med']:.2f} ({v['posed']}/{v['frames']})" for v in vals)
        print(f"  {label:<9} {init:<8} {vname or 'default':<8} {cells}   median over sequences "
              f"{np.median([v['rot_med'] for v in vals]):.2f} deg / {np.median([v['trans_med'] for v in vals]):.2f} mm, "
              f"{np.mean([v['s_per_frame'] for v in vals]):.2f} s/frame")
    print("  (targets from GT depth: rotation < 2 deg, translation < 5 mm)")
    if args.track_only:
        summary["rows"] = rows
        (args.out / "bench_annotate_track.json").write_text(json.dumps(summary, indent=1))
        return
    print(f"\n## Refinement of GT poses perturbed by {args.perturb_deg} deg / {args.perturb_mm} mm per frame")
    for r in rows:
        if "refine" in r:
            x = r["refine"]
            print(f"  {r['sequence']}: {x['frames']} frames, rotation {x['rot_before']:.2f} -> {x['rot_after']:.2f} deg "
                  f"(lower on {100 * x['rot_improved']:.0f}% of frames), translation {x['trans_before']:.2f} -> "
                  f"{x['trans_after']:.2f} mm (lower on {100 * x['trans_improved']:.0f}%), {x['seconds']:.0f} s "
                  f"({x['seconds'] / x['frames']:.1f} s per frame and grid point x{len(x['grid'])}), "
                  f"{x['kept_input']} frames kept their input pose")
    print("\n## Hand registration: mean vertex distance to the GT anny hand (mm; target < 3)")
    for r in rows:
        print(f"  {r['sequence']}: from noisy GT keypoints {r['hand_manual_mm']:.2f} ({r['hand_manual_s']:.0f} s), "
              f"from detected keypoints {r['hand_detector_mm']:.2f} ({r['hand_detector_s']:.0f} s)")
    print(f"  mean: manual {np.mean([r['hand_manual_mm'] for r in rows]):.2f}, "
          f"detector {np.mean([r['hand_detector_mm'] for r in rows]):.2f}")
    summary["rows"] = rows
    (args.out / "bench_annotate.json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
