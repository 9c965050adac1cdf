"""The hull tolerance choice of `sdf`'s set-up (`showme.recon.hull_alpha.select_alpha`): its five
candidate hulls computed together (`robust_hull_fields`: each level's view distances evaluated once at
the union of the hulls' bands) against one at a time (`robust_hull_field` per tolerance), in the same
process, alternating; both give the same IoU per candidate and the same choice.

Run: .venv/bin/python benchmarks/bench_hull_alpha.py [SEQ_DIR ...] [--repeats 2] [--threads 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def one_at_a_time(stack, views, lo, hi, beta, fractions, resolution=96, sample_views=24):
    """select_alpha's scores with each candidate hull computed alone (the way before)."""
    from showme.recon.hull_alpha import hull_silhouette_iou
    from showme.recon.vh import robust_hull_field

    n = len(views)
    pick = np.linspace(0, n - 1, min(sample_views, n)).round().astype(int)
    sample = [views.views[i] for i in pick]
    scores, counts = {}, {}
    for frac in fractions:
        alpha = int(n * frac)
        if alpha in counts.values():
            continue
        f = robust_hull_field(stack, lo, hi, resolution, min(32, resolution), alpha, beta)
        scores[frac] = hull_silhouette_iou(f.values > 0, f.lo, f.voxel, sample)
        counts[frac] = alpha
    return scores


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sequences", nargs="*", default=["bench_data/synth_bench/20230101000000",
                                                     "bench_data/synth_bench/20230101000006"])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    import torch

    from showme.data import open_sequence
    from showme.recon.hull_alpha import DEFAULT_FRACTIONS, select_alpha
    from showme.recon.silhouettes import SilhouetteStack
    from showme.recon.vh import VisualHull, find_box
    from showme.recon.views import load_views

    torch.set_num_threads(args.threads)
    for path in args.sequences:
        seq = open_sequence(path)
        views = load_views(seq, seq.gt_poses_file(), masks="sequence")
        stack = SilhouetteStack(views.views, torch.device("cpu"))
        alpha, beta = VisualHull().thresholds(len(views))
        lo, hi = find_box(stack, views, alpha, beta)
        times = {"one at a time": [], "together": []}
        for _ in range(args.repeats):
            t = time.perf_counter()
            before = one_at_a_time(stack, views, lo, hi, beta, DEFAULT_FRACTIONS)
            times["one at a time"].append(time.perf_counter() - t)
            t = time.perf_counter()
            _, after = select_alpha(stack, views, lo, hi, beta)
            times["together"].append(time.perf_counter() - t)
        same = before.keys() == after.keys() and all(abs(before[k] - after[k]) < 1e-9 for k in before)
        a, b = (float(np.mean(v)) for v in times.values())
        print(f"{seq.seq_id} ({len(views)} views): one at a time {a:.2f} s, together {b:.2f} s "
              f"(ratio {b / a:.2f}); IoU per candidate the same: {same}", flush=True)


if __name__ == "__main__":
    main()
