"""Speed of the evaluation protocol.

Prints the wall time of
  * `evaluate recon` with 200,000 samples per surface (target: under 5 s on 2 cores), on two
    procedural hand-object-sized meshes (a 10k-face sphere of 10 cm and a displaced copy),
    with alignment `none` and with `icp` (ICP from a global registration);
  * relative pose quality over all ordered pairs of a 1,500-frame sequence (2,248,500
    pairs; target: under 10 s), and the seeded 20,000-pair subset;
  * with ``--scans DIR`` (a `--preset bench` dataset), the ICP alignment of the protocol on each
    sequence's GT hand-object scan made into a prediction with a known answer: a fifth of it cut away,
    1 mm of noise, then moved by 5 deg / 1 cm and by 10 deg / 1 cm with a scale of 1.15 (that one
    aligned with ``icp_scale``); the rotation and scale left after the alignment, F@5mm and the time.
Run: .venv/bin/python benchmarks/bench_evaluate.py [--scans bench_data/synth_bench]
"""

from __future__ import annotations

import os
import time

import numpy as np


def scans(root: str) -> None:
    """The ICP alignment against known displacements of the GT scans (module docstring)."""
    from showme.data import open_dataset
    from showme.data.meshes import geometry_from_arrays
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
    from showme.geometry.rotations import geodesic_distance, rotvec_to_matrix
    from showme.geometry.transforms import make_sim3, transform_points

    print("\nICP alignment of displaced GT scans (left after alignment: rotation deg, scale; F@5mm; seconds)")
    rng = np.random.default_rng(0)
    rows = []
    for seq in open_dataset(root):
        m = seq.ho_mesh().mesh
        V, F = np.asarray(m.vertices), np.asarray(m.faces)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        d = (V - V.mean(0)) @ axis
        keep = d < np.quantile(d, 0.8)
        faces = F[keep[F].all(1)]
        noisy = V + rng.normal(0, 0.001, V.shape)
        cells = []
        for deg, scale in ((5.0, 1.0), (10.0, 1.15)):
            w = rng.normal(size=3)
            S = make_sim3(scale, rotvec_to_matrix(np.radians(deg) * w / np.linalg.norm(w)), rng.normal(0, 0.01, 3))
            pred = geometry_from_arrays(transform_points(S, noisy), faces, units="m")
            t0 = time.perf_counter()
            r = evaluate_reconstruction(pred, seq.ho_mesh(), ReconEvalConfig(align="icp", icp_scale=scale != 1.0),
                                        transform=np.linalg.inv(make_sim3(scale, np.eye(3), np.zeros(3))))
            dt = time.perf_counter() - t0
            E = np.asarray(r["alignment"]["matrix"]) @ S  # identity when the alignment undoes S
            s_left = float(np.cbrt(np.linalg.det(E[:3, :3])))
            rot_left = float(np.degrees(geodesic_distance(E[:3, :3] / s_left, np.eye(3))))
            cells.append((rot_left, s_left, r["fscore_5mm"], dt))
        rows.append(cells)
        print(f"  {seq.seq_id}: " + "  ".join(f"{a:.3f} deg, {b:.4f}, F@5mm {f:.2f}, {t:.1f} s" for a, b, f, t in cells))
    arr = np.array(rows)
    print(f"  mean: rigid {arr[:, 0, 0].mean():.3f} deg, F@5mm {arr[:, 0, 2].mean():.2f}; with scale "
          f"{arr[:, 1, 0].mean():.3f} deg, scale {arr[:, 1, 1].mean():.4f}, F@5mm {arr[:, 1, 2].mean():.2f}; "
          f"{arr[:, :, 3].mean():.2f} s an alignment")


def main() -> None:
    import argparse

    import trimesh

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scans", default=None, help="a --preset bench dataset: the ICP alignment on its scans")
    args = ap.parse_args()

    from showme.data.meshes import geometry_from_arrays
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
    from showme.evaluate.rigid import evaluate_rigid
    from showme.geometry.rotations import rotation_about_axis
    from showme.geometry.transforms import make_transform

    print(f"cores: {os.cpu_count()}")
    gt_m = trimesh.creation.icosphere(subdivisions=5, radius=0.1)
    gt = geometry_from_arrays(gt_m.vertices, gt_m.faces, units="m")
    rng = np.random.default_rng(0)
    pred = geometry_from_arrays(gt_m.vertices + rng.normal(0, 0.001, gt_m.vertices.shape), gt_m.faces, units="m")
    evaluate_reconstruction(pred, gt, ReconEvalConfig(samples=1000))  # warm-up (imports)
    for align, p in (("none", pred),
                     ("icp", pred.transformed(make_transform(rotation_about_axis([0, 1, 0], 0.2), [0.01, 0, 0])))):
        t0 = time.perf_counter()
        r = evaluate_reconstruction(p, gt, ReconEvalConfig(samples=200_000, align=align))
        dt = time.perf_counter() - t0
        print(f"evaluate recon, 200k samples per side, align={align:4s}: {dt:6.2f} s "
              f"(F@5mm {r['fscore_5mm']:.1f}%)  target < 5 s")

    n = 1500
    gt_p, est_p = {}, {}
    for k in range(n):
        R = rotation_about_axis([0, 1, 0.3], 4 * np.pi * k / n)
        T = make_transform(R, [0.0, 0.0, 0.5])
        gt_p[f"{k:010d}"] = T
        noise = make_transform(rotation_about_axis(rng.normal(size=3), np.deg2rad(2)), rng.normal(0, 0.01, 3))
        est_p[f"{k:010d}"] = None if k % 10 == 0 else noise @ T
    for max_pairs in (None, 20_000):
        t0 = time.perf_counter()
        r = evaluate_rigid(est_p, gt_p, metric_scale=True, max_pairs=max_pairs)
        dt = time.perf_counter() - t0
        print(f"evaluate poses (relative pose quality), {n} frames, {r['pairs']['pairs_evaluated']} pairs"
              f"{' (subset)' if r['pairs']['subset'] else ''}: {dt:6.2f} s  "
              f"(@5cm&10deg {r['rel_pose_quality']['5cm_10deg']:.1f}%)  target < 10 s")
    if args.scans:
        scans(args.scans)


if __name__ == "__main__":
    main()
