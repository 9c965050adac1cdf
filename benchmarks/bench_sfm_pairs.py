"""The matches of each `sfm` feature backend between frames 1 to 40 apart, against the true geometry.

On `--preset bench` sequences (bench_data/synth_bench, generated when missing), with the sequences' own
masks dilated as `sfm` dilates them and the frames contrast-normalised as `sfm` does: for frame 0 and
the frames 1, 4, 12 and 40 after it, the keypoints inside the mask, the matches, and the share of them
within 2 px (Sampson) of the epipolar geometry of the GT poses; time per frame (extraction) and per pair
(matching) on this machine. SIFT here is OpenCV's (8192 features, ratio test 0.8, cross-checked), a
stand-in for COLMAP's, which only runs inside its database.

Run: .venv/bin/python benchmarks/bench_sfm_pairs.py [DATA] [--sequences ID,...] [--backends a,b,...]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STEPS = (1, 4, 12, 40)


class OpenCVSift:
    """OpenCV SIFT with Lowe's ratio test and a cross-check, with the interface of the learned backends."""

    name = "sift"

    def __init__(self):
        import cv2

        self.sift = cv2.SIFT_create(nfeatures=8192)

    def extract(self, rgb, mask):
        import cv2

        from showme.poses.features.base import Features

        kp, desc = self.sift.detectAndCompute(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY),
                                              None if mask is None else mask.astype(np.uint8) * 255)
        if desc is None:
            return Features(np.zeros((0, 2), np.float32), np.zeros(0, np.float32), np.zeros((0, 128), np.float32),
                            rgb.shape[1::-1])
        return Features(np.float32([k.pt for k in kp]), np.float32([k.response for k in kp]), desc.astype(np.float32),
                        rgb.shape[1::-1])

    def match(self, f0, f1):
        import cv2

        if len(f0) < 2 or len(f1) < 2:
            return np.zeros((0, 2), np.int64)
        bf = cv2.BFMatcher()
        fwd = {m.queryIdx: m.trainIdx for m, n in bf.knnMatch(f0.descriptors, f1.descriptors, k=2)
               if m.distance < 0.8 * n.distance}
        bwd = {m.queryIdx: m.trainIdx for m, n in bf.knnMatch(f1.descriptors, f0.descriptors, k=2)
               if m.distance < 0.8 * n.distance}
        pairs = [(a, b) for a, b in fwd.items() if bwd.get(b) == a]
        return np.array(pairs, np.int64).reshape(-1, 2)


def main() -> None:
    import cv2

    from showme.data import open_dataset
    from showme.data.layout import LABEL_HAND, LABEL_OBJECT
    from showme.geometry.epipolar import sampson_distance
    from showme.poses.features.backends import BACKENDS, build, get_backend
    from showme.poses.features.run import extract_in_mask
    from showme.poses.sfm import StructureFromMotion, normalise_contrast

    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default=str(ROOT / "bench_data" / "synth_bench"))
    ap.add_argument("--sequences", default="20230101000000,20230101000001,20230101000004,20230101000006")
    ap.add_argument("--backends", default=",".join(BACKENDS))
    args = ap.parse_args()
    data = Path(args.data)
    if not data.is_dir():
        from showme.synth.generate import generate_dataset, preset

        generate_dataset(data, preset("bench"))
    conf = StructureFromMotion.Settings()
    kernel = np.ones((2 * conf.mask_dilate_px + 1,) * 2, np.uint8)
    seqs = [s for s in open_dataset(data) if args.sequences == "all" or s.seq_id in args.sequences.split(",")]
    print("| sequence | object | backend | keypoints | " + " | ".join(f"{d} apart: matches (on GT)" for d in STEPS)
          + " | extract s/frame | match s/pair |")
    print("|---|---|---|---|" + "---|" * len(STEPS) + "---|---|")
    for seq in seqs:
        fids = seq.frame_ids
        K = seq.intrinsics(fids[0]).K
        idx = [0, *STEPS]
        frames = {}
        for i in idx:
            m = cv2.dilate(np.isin(seq.mask(fids[i]), (LABEL_HAND, LABEL_OBJECT)).astype(np.uint8), kernel) > 0
            frames[i] = (normalise_contrast(seq.rgb(fids[i]), conf.clahe_clip), m)
        for name in args.backends.split(","):
            if name == "sift":
                ex = mt = OpenCVSift()
                extract = ex.extract
            else:
                ex, mt = build(get_backend(name))
                extract = (lambda rgb, m, ex=ex: extract_in_mask(ex, rgb, m, conf.max_num_features))
            extract(*frames[0])  # the networks load once, outside the timing
            t0 = time.perf_counter()
            F = {i: extract(*frames[i]) for i in idx}
            te = (time.perf_counter() - t0) / len(idx)
            cells, tm = [], 0.0
            for j in STEPS:
                t0 = time.perf_counter()
                mm = mt.match(F[0], F[j])
                tm += time.perf_counter() - t0
                err = sampson_distance(K, K, seq.gt_pose(fids[0]), seq.gt_pose(fids[j]), F[0].keypoints[mm[:, 0]],
                                 F[j].keypoints[mm[:, 1]])
                cells.append(f"{len(mm)} ({100 * np.mean(err < 2.0):.0f}%)" if len(mm) else "0")
            print(f"| {seq.seq_id} | {seq.meta.get('object', '?')} | {name} | {len(F[0])} | " + " | ".join(cells)
                  + f" | {te:.2f} | {tm / len(STEPS):.2f} |", flush=True)


if __name__ == "__main__":
    main()
