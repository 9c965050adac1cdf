"""`showme decompose` on bench sequences against the synthetic truth (one table).

For each sequence: the fused mesh of a stage-2 run (read from a `bench_recon.py` output folder:
OUT/<poses>/<method>/<seq>.ply, with the poses beside it as <seq>.poses.json when they were refined,
else GT poses or the poses folder's file), decomposed with default settings, then scored by
`showme evaluate decompose`: the object's F@5mm against the GT object beside the fused mesh taken for
the object (the baseline) and the labelled part before its hole is filled; the object label IoU; the
hand's mean vertex error and MPJPE beside the hand fitted to the detector's triangulated keypoints
alone; the fingers in contact (precision and recall over all fingers of all sequences); seconds.
With estimated poses everything is moved by the fused mesh's alignment to the GT scan (the
trajectory's alignment refined by ICP, as `bench_recon.py` scores the mesh). A sequence decomposed
before with the same settings and mesh is scored again without decomposing it again.

Run: .venv/bin/python benchmarks/bench_decompose.py [DATA] --meshes bench_data/recon_final [--poses gt]
     [--method sdf-fixed] [--poses-dir DIR] [--sequences ID,...] [--out bench_data/decompose]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def alignment(seq, mesh_path: Path, poses_file) -> np.ndarray | None:
    """The fused mesh's Sim(3) to the GT scan (None with GT poses)."""
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
    from showme.evaluate.rigid import evaluate_rigid

    if poses_file is None:
        return None
    r = evaluate_rigid(poses_file.poses, seq.gt_poses(), metric_scale=poses_file.metric_scale)
    res = evaluate_reconstruction(mesh_path, seq.ho_mesh(), ReconEvalConfig(
        align="icp", pred_units="m" if poses_file.metric_scale else "none"),
                                  transform=np.asarray(r["alignment"]["matrix"]))
    return np.asarray(res["alignment"]["matrix"])


def main() -> None:
    from showme.data import open_dataset
    from showme.data.poses_file import read_poses, write_poses
    from showme.decompose import DecomposeSettings, decompose
    from showme.errors import ShowmeError
    from showme.evaluate.decompose import evaluate_decomposition

    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default="bench_data/synth_bench")
    ap.add_argument("--meshes", default="bench_data/recon_final", help="a bench_recon.py output folder")
    ap.add_argument("--poses", default="gt", help="gt, or the poses name of the bench_recon run")
    ap.add_argument("--method", default="sdf-fixed")
    ap.add_argument("--poses-dir", default=None, help="where <seq>/poses_<poses>.json live (estimated poses)")
    ap.add_argument("--sequences", default="all")
    ap.add_argument("--out", default="bench_data/decompose")
    args = ap.parse_args()

    seqs = open_dataset(args.data)
    if args.sequences != "all":
        want = args.sequences.split(",")
        seqs = [s for s in seqs if s.seq_id in want]
    out = Path(args.out) / args.poses / args.method
    rows = []
    for seq in seqs:
        mesh = Path(args.meshes) / args.poses / args.method / f"{seq.seq_id}.ply"
        if not mesh.is_file():
            print(f"{seq.seq_id}: no mesh {mesh}; run bench_recon.py first", flush=True)
            continue
        if args.poses == "gt":
            poses_path, pf = write_poses(out / seq.seq_id / "poses_gt.json", seq.gt_poses_file()), None
        else:
            refined = mesh.with_suffix(".poses.json")
            poses_path = refined if refined.is_file() else Path(args.poses_dir) / seq.seq_id / f"poses_{args.poses}.json"
            pf = read_poses(poses_path, expected_sequence=seq.seq_id)
        t0 = time.time()
        done = out / seq.seq_id / "decompose.json"
        rec = json.loads(done.read_text()) if done.is_file() else None
        if rec is not None and rec["settings"] == DecomposeSettings().to_dict() and rec["mesh"] == str(mesh):
            seconds = rec["timings"]["total_s"]  # reused: decomposed before with the same settings
        else:
            try:
                rec = decompose(seq, mesh, poses_path, out / seq.seq_id, work_dir=out / "work")
            except ShowmeError as e:
                print(f"{seq.seq_id}: failed: {e.one_line()}", flush=True)
                continue
            seconds = time.time() - t0
        res = evaluate_decomposition(seq, out / seq.seq_id, transform=alignment(seq, mesh, pf))
        res["seconds"], res["watertight"] = seconds, rec["object"]["watertight"]
        json.dump(res, open(out / seq.seq_id / "scores.json", "w"), indent=1)
        rows.append((seq, res))
        h, c = res["hand"], res["contacts"] or {}
        print(f"{seq.seq_id} {seq.meta.get('object', ''):22s} object F@5mm {res['object']['fscore_5mm']:5.1f} "
              f"(part {res['object_part']['fscore_5mm']:5.1f}, fused {res['fused_as_object']['fscore_5mm']:5.1f}) "
              f"IoU {res['labels']['object_iou']:.3f}  hand {h['mean_vertex_error_mm']:5.1f} mm "
              f"(keypoints alone {h['keypoints_only_vertex_error_mm']:5.1f})  MPJPE {h['mpjpe_mm']:5.1f} "
              f"(detector {h['detector_mpjpe_mm']:5.1f})  contacts {','.join(c.get('predicted', []))} / "
              f"{','.join(c.get('truth', []))}  {seconds:.0f} s", flush=True)
    if not rows:
        return
    mean = lambda f: float(np.mean([f(r) for _, r in rows]))  # noqa: E731
    tp = sum((r["contacts"] or {}).get("tp", 0) for _, r in rows)
    fp = sum((r["contacts"] or {}).get("fp", 0) for _, r in rows)
    fn = sum((r["contacts"] or {}).get("fn", 0) for _, r in rows)
    print(f"\n{len(rows)} sequences, {args.poses} poses, {args.method} meshes (means)")
    print("| object F@5mm | labelled part | fused as object | label IoU | hand vertex mm | keypoints alone | "
          "MPJPE mm | detector MPJPE | contact P / R | watertight | s/seq |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    print(f"| {mean(lambda r: r['object']['fscore_5mm']):.1f} | {mean(lambda r: r['object_part']['fscore_5mm']):.1f} | "
          f"{mean(lambda r: r['fused_as_object']['fscore_5mm']):.1f} | {mean(lambda r: r['labels']['object_iou']):.3f} | "
          f"{mean(lambda r: r['hand']['mean_vertex_error_mm']):.1f} | "
          f"{mean(lambda r: r['hand']['keypoints_only_vertex_error_mm']):.1f} | {mean(lambda r: r['hand']['mpjpe_mm']):.1f} | "
          f"{mean(lambda r: r['hand']['detector_mpjpe_mm']):.1f} | "
          f"{100 * tp / max(tp + fp, 1):.0f}% / {100 * tp / max(tp + fn, 1):.0f}% | "
          f"{sum(r['watertight'] for _, r in rows)}/{len(rows)} | {mean(lambda r: r['seconds']):.0f} |")


if __name__ == "__main__":
    main()
