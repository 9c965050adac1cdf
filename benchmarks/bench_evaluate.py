"""Speed of the evaluation protocol.

Prints the wall time of
  * `evaluate recon` with 200,000 samples per surface (target: under 5 s on 2 cores), on two
    procedural hand-object-sized meshes (a 10k-face sphere of 10 cm and a displaced copy),
    with alignment `none` and with `icp` (ICP from a global registration);
  * relative pose quality over all ordered pairs of a 1,500-frame sequence (2,248,500
    pairs; target: under 10 s), and the seeded 20,000-pair subset.
Run: .venv/bin/python benchmarks/bench_evaluate.py
"""

from __future__ import annotations

import os
import time

import numpy as np


def main() -> None:
    import trimesh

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


if __name__ == "__main__":
    main()
