"""Hand-object masks not from GT: the static-background model, with the per-pixel median as the
background and with the median repaired where the hand-object stays (showme.masks.static_background), each
without and with the GrabCut refinement, against the GT label masks (hand + object) of synthetic
sequences; prints the mean IoU per sequence and the seconds to fit each background.
With ``--sleeve``: the repaired background with GrabCut, its sleeve removed by the RGB distance alone and
with the sleeve's chromaticity in its shades (``showme.masks.background.sleeve_like``): the mean and
lowest IoU and the share of the hand-object's area that is sleeve (label 3) in the mask or missed.
With ``--depth-sleeve 4,3``: the depth segmentation's masks instead (the real release's route), at each
sleeve threshold (deviations of the sleeve colour model), their mean and lowest IoU, and the frames
whose mask differs from the first threshold's.

Run: .venv/bin/python benchmarks/bench_masks.py [DATA] [--sequences all|ID,ID] [--every 30] [--depth-sleeve 4,3] [--sleeve]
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


def depth_table(seqs, thresholds: list[float], every: int) -> None:
    """The depth segmentation against the GT hand-object masks at each sleeve threshold (one sleeve
    model per sequence, estimated as ``showme.masks.source.DepthMasks`` does; each frame read once)."""
    from showme.data.layout import LABEL_HAND, LABEL_OBJECT
    from showme.masks.depth import SEG_HAND_OBJECT, SegmentConfig, estimate_sleeve_from_depth, segment_frame

    print(f"depth masks against the GT hand-object masks, every {every}th frame: mean IoU / lowest IoU / frames "
          f"(and pixels) unlike those at {thresholds[0]:g} deviations\n")
    print(f"{'sequence':15s} {'object':22s} " + " ".join(f"{'sleeve ' + format(t, 'g'):>28s}" for t in thresholds))
    configs = [SegmentConfig(sleeve_threshold=t) for t in thresholds]
    for seq in seqs:
        if not seq.has_depth:
            raise SystemExit(f"{seq.path}: no depth, which --depth-sleeve segments; give a dataset with depth "
                             "(the synthetic bench has it) or leave --depth-sleeve out")
        sleeve = estimate_sleeve_from_depth(seq, seq.frame_ids, configs[0])
        scores, changed = [[] for _ in configs], [[0, 0] for _ in configs]
        for fid in seq.frame_ids[::every]:
            gt = np.isin(seq.mask(fid), (LABEL_HAND, LABEL_OBJECT))
            rgb, depth = seq.rgb(fid), seq.depth(fid)
            masks = [segment_frame(rgb, depth, cfg, sleeve)[0] == SEG_HAND_OBJECT for cfg in configs]
            for k, m in enumerate(masks):
                scores[k].append(iou(m, gt))
                diff = int((m != masks[0]).sum())
                changed[k][0] += diff > 0
                changed[k][1] += diff
        print(f"{seq.seq_id:15s} {str(seq.meta.get('object')):22s} " + " ".join(
            f"{np.mean(sc):7.4f} / {np.min(sc):5.3f} / {c[0]:3d} ({c[1]:6d})" for sc, c in zip(scores, changed)),
            flush=True)


def sleeve_table(seqs, every: int) -> None:
    """The background model's masks with the sleeve removed by its RGB distance alone and with its
    chromaticity (one model per sequence), against the GT hand-object masks."""
    from showme.data.layout import LABEL_ARM, LABEL_HAND, LABEL_OBJECT
    from showme.masks.background import SLEEVE_CHROMA_TOL, fit_background

    rules = [("RGB distance", 0.0), ("+ chromaticity", SLEEVE_CHROMA_TOL)]
    print(f"background masks against the GT hand-object masks, every {every}th frame, sleeve removed by each rule:\n"
          "mean IoU / lowest IoU / sleeve in the mask / hand-object missed (shares of the hand-object's area)\n")
    print(f"{'sequence':15s} {'object':22s} {'sleeve RGB':>14s} " + " ".join(f"{r:>30s}" for r, _ in rules))
    totals = []
    for seq in seqs:
        model = fit_background(seq)
        scores = [[] for _ in rules]
        for fid in seq.frame_ids[::every]:
            labels, rgb = seq.mask(fid), seq.rgb(fid)
            gt = np.isin(labels, (LABEL_HAND, LABEL_OBJECT))
            area = max(1, int(gt.sum()))
            for k, (_, tol) in enumerate(rules):
                model.sleeve_chroma_tol = tol
                m = model.mask(rgb)
                scores[k].append((iou(m, gt), (m & (labels == LABEL_ARM)).sum() / area, (gt & ~m).sum() / area))
        sleeve = "-" if model.sleeve_rgb is None else ",".join(str(int(round(v))) for v in model.sleeve_rgb)
        rows = [np.array(sc) for sc in scores]
        totals.append([r.mean(axis=0) for r in rows])
        print(f"{seq.seq_id:15s} {str(seq.meta.get('object')):22s} {sleeve:>14s} " + " ".join(
            f"{r[:, 0].mean():7.3f} / {r[:, 0].min():5.3f} / {r[:, 1].mean():5.3f} / {r[:, 2].mean():5.3f}"
            for r in rows), flush=True)
    if totals:
        mean = np.mean(totals, axis=0)
        print(f"{'mean of ' + str(len(totals)):53s} " + " ".join(
            f"{m[0]:7.3f} / {'':5s} / {m[1]:5.3f} / {m[2]:5.3f}" for m in mean))


def main() -> None:
    from showme.data import open_dataset
    from showme.data.layout import LABEL_HAND, LABEL_OBJECT
    from showme.masks.background import fit_background

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", nargs="?", default=str(ROOT / "bench_data" / "synth_bench"))
    ap.add_argument("--sequences", default="all")
    ap.add_argument("--every", type=int, default=30, help="score every N-th frame")
    ap.add_argument("--depth-sleeve", default=None, help="sleeve thresholds (e.g. 4,3): the depth masks instead")
    ap.add_argument("--sleeve", action="store_true", help="the sleeve removed by its RGB distance and by its colour")
    args = ap.parse_args()
    keep = set(args.sequences.split(",")) if args.sequences != "all" else None
    if args.sleeve:
        sleeve_table([s for s in open_dataset(args.data) if keep is None or s.seq_id in keep], args.every)
        return
    if args.depth_sleeve:
        seqs = [s for s in open_dataset(args.data) if keep is None or s.seq_id in keep]
        depth_table(seqs, [float(t) for t in args.depth_sleeve.split(",")], args.every)
        return
    cols = [("median", False), ("median", True), ("modes", False), ("modes", True)]
    print("mean IoU against the GT hand-object masks; background by the median / repaired median (modes),\n"
          "without and with GrabCut; seconds to fit each background\n")
    print(f"{'sequence':15s} {'object':22s} {'background':18s} {'median':>7s} {'+GrabCut':>8s} {'modes':>7s} "
          f"{'+GrabCut':>8s} {'fit s':>11s}")
    rows = []
    for seq in open_dataset(args.data):
        if keep is not None and seq.seq_id not in keep:
            continue
        models, fit = {}, {}
        for est in ("median", "modes"):
            t0 = time.time()
            models[est] = fit_background(seq, estimator=est)
            fit[est] = time.time() - t0
        scores = {c: [] for c in cols}
        for fid in seq.frame_ids[::args.every]:
            gt = np.isin(seq.mask(fid), (LABEL_HAND, LABEL_OBJECT))
            rgb = seq.rgb(fid)
            for est, refine in cols:
                models[est].refine = refine
                scores[(est, refine)].append(iou(models[est].mask(rgb), gt))
        row = [float(np.mean(scores[c])) for c in cols]
        rows.append(row)
        print(f"{seq.seq_id:15s} {str(seq.meta.get('object')):22s} {str(seq.meta.get('background')):18s} "
              + " ".join(f"{v:{8 if i % 2 else 7}.3f}" for i, v in enumerate(row))
              + f" {fit['median']:5.1f}/{fit['modes']:5.1f}", flush=True)
    if rows:
        mean = np.mean(rows, axis=0)
        print(f"{'mean of ' + str(len(rows)):57s} " + " ".join(f"{v:{8 if i % 2 else 7}.3f}" for i, v in enumerate(mean)))


if __name__ == "__main__":
    main()
