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


def one_at_a_time(fields_together):
    """``robust_hull_fields`` computed the way before: each tolerance's hull on its own."""

    def fields(stack, lo, hi, resolution, coarse, alphas, beta, unseen_outside=False):
        return [fields_together(stack, lo, hi, resolution, coarse, [a], beta, unseen_outside)[0] for a in alphas]

    return fields


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sequences", nargs="*", default=["bench_data/synth_bench/20230101000000",
                                                     "bench_data/synth_bench/20230101000006"])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    import torch

    from showme.data import open_sequence
    from showme.recon import vh
    from showme.recon.hull_alpha import select_alpha
    from showme.recon.silhouettes import SilhouetteStack
    from showme.recon.vh import VisualHull, find_box
    from showme.recon.views import load_views

    together = vh.robust_hull_fields
    variants = {"one at a time": one_at_a_time(together), "together": together}

    torch.set_num_threads(args.threads)
    for path in args.sequences:
        seq = open_sequence(path)
        views = load_views(seq, seq.gt_poses_file(), masks="sequence")
        stack = SilhouetteStack(views.views, torch.device("cpu"))
        alpha, beta = VisualHull().thresholds(len(views))
        lo, hi = find_box(stack, views, alpha, beta)
        times = {k: [] for k in variants}
        scores = {}
        for _ in range(args.repeats):
            for name, fn in variants.items():
                vh.robust_hull_fields = fn  # select_alpha looks it up when called
                t = time.perf_counter()
                scores[name] = select_alpha(stack, views, lo, hi, beta)
                times[name].append(time.perf_counter() - t)
        vh.robust_hull_fields = together
        (a_alpha, before), (b_alpha, after) = scores["one at a time"], scores["together"]
        same = (a_alpha == b_alpha and before.keys() == after.keys()
                and all(abs(before[k] - after[k]) < 1e-9 for k in before))
        a, b = (float(np.mean(v)) for v in times.values())
        print(f"{seq.seq_id} ({len(views)} views): one at a time {a:.2f} s, together {b:.2f} s "
              f"(ratio {b / a:.2f}); the same choice and IoU per candidate: {same}", flush=True)


if __name__ == "__main__":
    main()
