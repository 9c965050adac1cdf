"""How smooth over time are a stage-1 method's pose errors? (Why `sdf` corrects poses on time knots.)

For each sequence: the rotation error of each frame after the trajectory's alignment to GT, as a
rotation vector in the object frame; its mean size; the mean size of its Gaussian-smoothed part
(sigma in frames) and of the rest (the frame-to-frame jitter).

Run: .venv/bin/python benchmarks/bench_pose_drift.py [DATA] [--poses-dir bench_data/poses_depthmasks]
         [--method hybrid-depthmasks] [--sigmas 2,5,10]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    from scipy.ndimage import gaussian_filter1d
    from scipy.spatial.transform import Rotation

    from showme.data import open_dataset
    from showme.data.poses_file import read_poses
    from showme.evaluate.rigid import align_trajectory, apply_alignment_to_poses

    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default="bench_data/synth_bench")
    ap.add_argument("--poses-dir", default="bench_data/poses_depthmasks")
    ap.add_argument("--method", default="hybrid-depthmasks")
    ap.add_argument("--sigmas", default="2,5,10")
    args = ap.parse_args()
    sigmas = [float(s) for s in args.sigmas.split(",")]
    print(f"rotation error of {args.method} (deg, mean over frames): all | smooth part | jitter, per sigma (frames)")
    print(f"{'sequence':16s} {'all':>6s} " + " ".join(f"{'s=' + format(s, 'g'):>15s}" for s in sigmas))
    rows = []
    for seq in open_dataset(args.data):
        path = Path(args.poses_dir) / seq.seq_id / f"poses_{args.method}.json"
        if not path.is_file():
            continue
        est = read_poses(path, seq.seq_id)
        gt = seq.gt_poses()
        frames = [f for f in sorted(gt) if est.poses.get(f) is not None]
        al = align_trajectory(est.poses, gt, with_scale=not est.metric_scale)
        A = apply_alignment_to_poses({f: est.poses[f] for f in frames}, al.matrix)
        E = np.array([Rotation.from_matrix(gt[f][:3, :3].T @ A[f][:3, :3]).as_rotvec() for f in frames])
        row = [np.degrees(np.linalg.norm(E, axis=1)).mean()]
        for s in sigmas:
            S = gaussian_filter1d(E, s, axis=0, mode="nearest")
            row += [np.degrees(np.linalg.norm(S, axis=1)).mean(), np.degrees(np.linalg.norm(E - S, axis=1)).mean()]
        rows.append(row)
        print(f"{seq.seq_id:16s} {row[0]:6.3f} " + " ".join(f"{row[1 + 2 * i]:7.3f} {row[2 + 2 * i]:7.3f}"
                                                          for i in range(len(sigmas))), flush=True)
    if rows:
        m = np.mean(rows, axis=0)
        print(f"{'mean':16s} {m[0]:6.3f} " + " ".join(f"{m[1 + 2 * i]:7.3f} {m[2 + 2 * i]:7.3f}"
                                                   for i in range(len(sigmas))))


if __name__ == "__main__":
    main()
