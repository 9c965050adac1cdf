"""The optical-flow point tracks of `sfm` against the true geometry, per tracker setting.

On `--preset bench` sequences (bench_data/synth_bench, generated when missing), the first FRAMES frames,
contrast-normalised as `sfm` does, inside the sequences' own hand-object masks: each track of 3 frames
or more is triangulated from the GT poses (linear, over all its frames), and its largest reprojection
error over those frames says whether it followed one rigid surface point. Printed per sequence and
setting: points per frame, tracks, their mean length, the share of tracks within 1 and 2 px, the share
of the long ones (10 frames or more) within 2 px, and the tracking time.

Run: .venv/bin/python benchmarks/bench_tracks.py [--sequences ID,...] [--frames 100]
     [--variants '{}' '{"check_gaps": []}' ...]   (TrackSettings overrides, one JSON object each)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_VARIANTS = ['{}', '{"check_gaps": [], "max_fb_px": 0.5}', '{"check_gaps": []}', '{"max_gap_px": 0.5}']


def track_errors(tracks, projections: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per track of 3 frames or more: its length and its largest reprojection error (pixels) after a
    linear triangulation with the ``3x4`` ``projections`` of its frames."""
    obs: dict[int, list] = {}
    for t, (kp, ids) in enumerate(zip(tracks.keypoints, tracks.track_ids)):
        for p, i in zip(kp, ids):
            obs.setdefault(int(i), []).append((t, p))
    lengths, errors = [], []
    for o in obs.values():
        if len(o) < 3:
            continue
        A = []
        for t, (x, y) in o:
            P = projections[t]
            A += [x * P[2] - P[0], y * P[2] - P[1]]
        X = np.linalg.svd(np.asarray(A))[2][-1]
        X = X / X[3]
        err = [np.linalg.norm((projections[t] @ X)[:2] / (projections[t] @ X)[2] - p) for t, p in o]
        lengths.append(len(o))
        errors.append(max(err))
    return np.asarray(lengths), np.asarray(errors)


def main() -> None:
    import cv2

    from showme.data import open_dataset
    from showme.data.layout import LABEL_HAND, LABEL_OBJECT
    from showme.poses.features.tracks import TrackSettings, track_frames
    from showme.poses.sfm import normalise_contrast

    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default=str(ROOT / "bench_data" / "synth_bench"))
    ap.add_argument("--sequences", default="20230101000004,20230101000006")
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--variants", nargs="+", default=DEFAULT_VARIANTS)
    args = ap.parse_args()
    data = Path(args.data)
    if not data.is_dir():
        from showme.synth.generate import generate_dataset, preset

        generate_dataset(data, preset("bench"))
    seqs = [s for s in open_dataset(data) if args.sequences == "all" or s.seq_id in args.sequences.split(",")]
    print("| sequence | tracker settings | points/frame | tracks | mean length | within 1 px | within 2 px | "
          "long within 2 px | s |\n|---|---|---|---|---|---|---|---|---|")
    for seq in seqs:
        fids = seq.frame_ids[:args.frames]
        K = seq.intrinsics(fids[0]).K
        grey = [cv2.cvtColor(normalise_contrast(seq.rgb(f)), cv2.COLOR_RGB2GRAY) for f in fids]
        masks = [np.isin(seq.mask(f), (LABEL_HAND, LABEL_OBJECT)) for f in fids]
        projections = [K @ seq.gt_pose(f)[:3] for f in fids]
        for variant in args.variants:
            t0 = time.perf_counter()
            tracks = track_frames(grey, masks, TrackSettings(**json.loads(variant)))
            seconds = time.perf_counter() - t0
            lengths, errors = track_errors(tracks, projections)
            long = errors[lengths >= 10]
            print(f"| {seq.seq_id} | `{variant}` | {np.mean([len(k) for k in tracks.keypoints]):.0f} | {len(errors)} | "
                  f"{lengths.mean():.1f} | {100 * np.mean(errors < 1):.0f}% | {100 * np.mean(errors < 2):.0f}% | "
                  f"{100 * np.mean(long < 2) if len(long) else float('nan'):.0f}% | {seconds:.1f} |", flush=True)


if __name__ == "__main__":
    main()
