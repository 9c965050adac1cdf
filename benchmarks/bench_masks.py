"""Hand-object masks not from GT: the static-background model with and without its GrabCut refinement,
against the GT label masks (hand + object) of synthetic sequences; prints the mean IoU per sequence.

Run: .venv/bin/python benchmarks/bench_masks.py [DATA] [--sequences ID,ID] [--every 30]
(default DATA: bench_data/synth_bench, made by `showme synth bench_data/synth_bench --preset bench`)
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


def main() -> None:
    from showme.data import open_dataset
    from showme.data.layout import LABEL_HAND, LABEL_OBJECT
    from showme.poses.masks import MaskSource

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", nargs="?", default=str(ROOT / "bench_data" / "synth_bench"))
    ap.add_argument("--sequences", default="20230101000003,20230101000007,20230101000010")
    ap.add_argument("--every", type=int, default=30, help="score every N-th frame")
    args = ap.parse_args()
    keep = set(args.sequences.split(",")) if args.sequences != "all" else None
    print("mean IoU against the GT hand-object masks (background model -> with GrabCut), seconds per frame")
    rows = []
    for seq in open_dataset(args.data):
        if keep is not None and seq.seq_id not in keep:
            continue
        src = MaskSource(seq, "background")
        plain, refined, secs = [], [], []
        for fid in seq.frame_ids[::args.every]:
            gt = np.isin(seq.mask(fid), (LABEL_HAND, LABEL_OBJECT))
            rgb = seq.rgb(fid)
            src._bg.refine = False
            plain.append(iou(src(fid), gt))
            src._bg.refine = True
            t0 = time.time()
            refined.append(iou(src(fid), gt))
            secs.append(time.time() - t0)
        rows.append((np.mean(plain), np.mean(refined)))
        print(f"   {seq.seq_id} ({seq.meta.get('object')}, {seq.meta.get('background')} background): "
              f"{np.mean(plain):.3f} -> {np.mean(refined):.3f} over {len(plain)} frames, {np.mean(secs):.2f} s/frame")
    if rows:
        a, b = np.mean(rows, axis=0)
        print(f"   mean over {len(rows)} sequences: {a:.3f} -> {b:.3f}")


if __name__ == "__main__":
    main()
