"""What a metric scale error costs: the GT poses and the GT mesh themselves, at a wrong scale, scored as a
metric method is (rigidly aligned; `../shared/docs/metrics.md`).

Without depth, a video's metric scale can only come from something of known size; in `hybrid`'s RGB-only
route that is the hand, whose length is a prior (``hand_length_m``, an adult's mean, 18.3 cm) unless the
user gives it. A perfect method (exact poses, exact shape, the hand measured without error in the
model) is then still off by the person's hand length against the prior. This script scores that
perfect method, so that the figures of any real one can be set beside it:

1. per sequence: the person's hand length (the GT keypoints', ``gt_hand_length``), the scale factor a
   perfect method with the prior delivers (prior / person), and the GT poses at that scale: relative
   pose quality @(5cm & 10deg) and @(10cm & 20deg); the GT hand-object mesh at that scale (about its
   centre, the most favourable rigid placement): F-score @5mm;
2. the same GT poses and mesh at a uniform scale error of 1-20% on every sequence (the mean over the
   sequences): the scale accuracy that a figure needs.

Run: .venv/bin/python benchmarks/bench_scale_limit.py [DATA] [--sequences ID,...] [--pairs 20000]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: the uniform scale errors of part 2 (the scene times 1 + e)
SCALE_ERRORS = (0.0, 0.01, 0.02, 0.03, 0.05, 0.10, 0.20)


def scaled_poses(poses: dict[str, np.ndarray], factor: float) -> dict[str, np.ndarray]:
    """``cam_from_obj`` transforms (``4x4``) of the scene scaled by ``factor``: each translation times it
    (what a metric method whose scale is ``factor`` times the truth delivers, its rotations exact)."""
    out = {}
    for f, T in poses.items():
        S = np.array(T, float)
        S[:3, 3] *= factor
        out[f] = S
    return out


def scaled_about_centre(vertices: np.ndarray, factor: float) -> np.ndarray:
    """The ``4x4`` similarity that scales ``vertices`` (``Nx3``) by ``factor`` about their bounding box's
    centre."""
    c = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    S = np.eye(4)
    S[:3, :3] *= factor
    S[:3, 3] = (1.0 - factor) * c
    return S


def main() -> None:
    from showme.data import open_dataset
    from showme.evaluate.hand import gt_hand_length
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
    from showme.evaluate.rigid import evaluate_rigid
    from showme.poses.hand import HAND_LENGTH_M

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", nargs="?", default=str(ROOT / "bench_data" / "synth_bench"))
    ap.add_argument("--sequences", default="all")
    ap.add_argument("--pairs", type=int, default=20000, help="frame pairs scored per sequence (seeded)")
    ap.add_argument("--samples", type=int, default=50000, help="surface samples of the mesh scores")
    args = ap.parse_args()
    keep = set(args.sequences.split(",")) if args.sequences != "all" else None
    seqs = [s for s in open_dataset(args.data) if keep is None or s.seq_id in keep]
    recon = ReconEvalConfig(align="poses", samples=args.samples, pred_units="m")

    def pose_quality(seq, factor: float) -> tuple[float, float]:
        gt = seq.gt_poses()
        q = evaluate_rigid(scaled_poses(gt, factor), gt, metric_scale=True, max_pairs=args.pairs)["rel_pose_quality"]
        return q["5cm_10deg"], q["10cm_20deg"]

    def mesh_fscore(seq, factor: float) -> float:
        mesh = seq.ho_mesh()
        return evaluate_reconstruction(mesh, mesh, recon, transform=scaled_about_centre(mesh.vertices, factor))[
            "fscore_5mm"]

    print(f"A perfect method whose metric scale comes from the hand-length prior ({100 * HAND_LENGTH_M:.1f} cm): "
          f"the GT poses and mesh at its scale, scored rigidly ({args.pairs} pairs a sequence)\n")
    print(f"{'sequence':15s} {'object':22s} {'hand cm':>7s} {'scale':>6s} {'@5cm10':>7s} {'@10cm20':>8s} "
          f"{'mesh F@5mm':>10s}")
    rows = []
    for seq in seqs:
        length = gt_hand_length(seq.gt_joints())
        if length is None:
            print(f"{seq.seq_id:15s} no GT hand keypoints: skipped")
            continue
        factor = HAND_LENGTH_M / length
        q5, q10 = pose_quality(seq, factor)
        fs = mesh_fscore(seq, factor)
        rows.append((factor, q5, q10, fs))
        print(f"{seq.seq_id:15s} {str(seq.meta.get('object'))[:22]:22s} {100 * length:7.1f} {factor:6.3f} "
              f"{q5:7.1f} {q10:8.1f} {fs:10.1f}", flush=True)
    if not rows:
        return
    R = np.array(rows)
    within = int(np.sum(np.abs(R[:, 0] - 1.0) <= 0.10))
    print(f"{'mean':15s} {'':22s} {'':7s} {'':6s} {R[:, 1].mean():7.1f} {R[:, 2].mean():8.1f} {R[:, 3].mean():10.1f}")
    print(f"the prior's scale within 10% of the truth on {within} of {len(rows)} sequences "
          f"(factors {R[:, 0].min():.3f}-{R[:, 0].max():.3f})\n")

    print("the GT poses and mesh at a uniform scale error (mean over the sequences)")
    print(f"{'scale error':>11s} {'@5cm10':>7s} {'@10cm20':>8s} {'mesh F@5mm':>10s}")
    for e in SCALE_ERRORS:
        q = np.array([pose_quality(seq, 1.0 + e) for seq in seqs if seq.gt_joints()])
        fs = np.mean([mesh_fscore(seq, 1.0 + e) for seq in seqs if seq.gt_joints()])
        print(f"{100 * e:10.0f}% {q[:, 0].mean():7.1f} {q[:, 1].mean():8.1f} {fs:10.1f}", flush=True)


if __name__ == "__main__":
    main()
