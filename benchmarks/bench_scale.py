"""The metric scale of an SfM model without depth, from the hand, against the truth, per sequence.

Reads the `sfm` runs and hand detections that `benchmarks/bench_poses.py` left in OUT (one folder per
sequence: `poses_sfm.json`, `detections_*.json`) and prints, for each sequence's largest SfM model:
- truth: metres per model unit (the similarity that takes the model's camera centres onto GT's);
- `hybrid`'s `scale_from: hand` (`robust_model_alignment` without sensor depth: the hand's metric depth
  against the depth of the model's object centre, median over frames), as a ratio to the truth;
- the detector's keypoints: the 21 keypoints triangulated through the model's poses (model units)
  against the sequence's metric hand shape from the detector (`hand-fixed`'s), the median ratio of
  their bone lengths (and of the palm's), with the spread (median absolute deviation) of the ratios;
- the person's hand against the detector's (``hand/det``): the GT hand's summed bone lengths over
  those of the sequence's metric hand shape from the detector (``hand-fixed``'s). A scale taken from
  an average hand is off by this factor even with perfect keypoints, so it bounds every route above;
- the hand lengths (wrist to the middle fingertip along the finger, cm): the detector's metric hand
  (``det cm``) and the person's (``GT cm``, median over every 30th frame), with their correlation over the
  sequences at the end: what ``hand_length_m``'s prior replaces;
- ``hybrid-rgb``'s own figure when its poses file is there (``poses_hybrid-rgb.json``, or ``--hybrid FILE``, from ``bench_poses.py
  --methods hybrid-rgb``): the largest model's scale in its ``models_used`` against the truth, and the relative
  error it reports (``info.scale.rel_std``: the hand-size prior and the placement's spread), with whether the
  truth lies within two of those;
then the share of sequences within 10% of the truth for each.

Run: .venv/bin/python benchmarks/bench_scale.py [DATA] [--out bench_data/poses_band_off] [--sequences ID,...] [--hybrid FILE]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: MediaPipe's 21 keypoints: the finger bones (wrist to each finger's base, then along it) and the palm
BONES = [(0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (0, 9), (9, 10), (10, 11), (11, 12),
         (0, 13), (13, 14), (14, 15), (15, 16), (0, 17), (17, 18), (18, 19), (19, 20)]
#: a largest model whose mean rotation error after the similarity alignment is over this (degrees) is a wrong
#: one (the sphere's): its scale is left out of the root mean square "over the right models"
RIGHT_MODEL_DEG = 10.0
PALM = [(0, 5), (0, 9), (0, 13), (0, 17), (5, 9), (9, 13), (13, 17), (5, 17)]


def length_ratio(metric: np.ndarray, model: np.ndarray, pairs: list[tuple[int, int]]) -> tuple[float, float]:
    """Median over ``pairs`` of metric length / model length (metres per model unit) and the ratios'
    median absolute deviation relative to it."""
    i, j = np.array(pairs).T
    r = np.linalg.norm(metric[i] - metric[j], axis=1) / np.maximum(np.linalg.norm(model[i] - model[j], axis=1), 1e-12)
    med = float(np.median(r))
    return med, float(np.median(np.abs(r - med)) / med)


def main() -> None:
    from showme.data import open_dataset
    from showme.data.poses_file import read_poses
    from showme.evaluate.hand import gt_hand_length
    from showme.evaluate.rigid import evaluate_rigid
    from showme.geometry.trajectory import align_trajectory
    from showme.poses.hand import fixed_shape, hand_length
    from showme.poses.hybrid import robust_model_alignment, triangulate_keypoints

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", nargs="?", default=str(ROOT / "bench_data" / "synth_bench"))
    ap.add_argument("--out", default=str(ROOT / "bench_data" / "poses_band_off"))
    ap.add_argument("--sequences", default="all")
    ap.add_argument("--hybrid", default="poses_hybrid-rgb.json",
                    help="the hybrid-rgb poses file of each sequence's folder that the column hybrid-rgb reads "
                         "(e.g. poses_hybrid-rgb_hand_length_m-person.json, bench_poses.py's "
                         "hybrid-rgb:hand_length_m=person)")
    args = ap.parse_args()
    keep = set(args.sequences.split(",")) if args.sequences != "all" else None
    print("scale of the largest SfM model against the truth (1.000: right; within 10%: 0.9-1.1)\n")
    print(f"{'sequence':15s} {'object':22s} {'frames':>6s} {'truth m/unit':>12s} {'hand depth':>10s} "
          f"{'bones':>6s} {'(MAD)':>6s} {'palm':>6s} {'(MAD)':>6s} {'hand/det':>8s} {'hybrid-rgb':>10s} "
          f"{'+-1sd':>6s} {'in 2sd':>6s} {'det cm':>6s} {'GT cm':>6s} {'rot deg':>7s}")
    lengths = []
    hits = {"hand depth": [], "bones": [], "palm": [], "hand/det": [], "hybrid-rgb": []}
    covered, log_errors = [], []
    for seq in open_dataset(args.data):
        if keep is not None and seq.seq_id not in keep:
            continue
        d = Path(args.out) / seq.seq_id
        dets_file = next(iter(sorted(d.glob("detections_*.json"))), None)
        if not (d / "poses_sfm.json").is_file() or dets_file is None:
            print(f"{seq.seq_id:15s} no sfm run or detections in {d}")
            continue
        sfm = read_poses(d / "poses_sfm.json")
        model = {f: np.asarray(T) for f, T in sfm.poses.items() if T is not None}
        raw = json.loads(dets_file.read_text())
        dets = {f: None if v is None else {"px": np.asarray(v["px"]), "world": np.asarray(v["world"])}
                for f, v in raw.items()}
        truth = align_trajectory(model, seq.gt_poses(), with_scale=True).scale
        # the model's own rotation error after that similarity: over RIGHT_MODEL_DEG it is a wrong model, whose
        # scale means nothing
        model_rot = evaluate_rigid(model, seq.gt_poses(), metric_scale=False)["rot_err_deg"]
        hand = read_poses(d / "poses_hand-fixed.json").poses if (d / "poses_hand-fixed.json").is_file() else {}
        centre = (sfm.info.get("object_centres") or [None])[0]
        S, _ = robust_model_alignment(model, {f: T for f, T in hand.items() if T is not None}, centre)
        by_depth = float(np.cbrt(np.linalg.det(S[:3, :3]))) / truth if S is not None else float("nan")
        frames = [f for f in model if dets.get(f) is not None]
        tri = None
        if len(frames) >= 5:
            tri = triangulate_keypoints(np.stack([model[f] for f in frames]), np.stack([dets[f]["px"] for f in frames]),
                                        np.stack([seq.intrinsics(f).K for f in frames]))
        shape = fixed_shape(dets, list(dets))
        if tri is None or shape is None:
            bones = palm = (float("nan"), float("nan"))
        else:
            bones, palm = length_ratio(shape, tri, BONES), length_ratio(shape, tri, PALM)
            bones, palm = (bones[0] / truth, bones[1]), (palm[0] / truth, palm[1])
        joints = seq.gt_joints()
        size = float("nan")
        if joints and shape is not None:
            i, j = np.array(BONES).T
            true_hand = joints[sorted(joints)[0]]
            size = float(np.linalg.norm(true_hand[i] - true_hand[j], axis=1).sum()
                         / np.linalg.norm(shape[i] - shape[j], axis=1).sum())
        hy, err, inside = float("nan"), float("nan"), ""
        if (d / args.hybrid).is_file():
            pf = read_poses(d / args.hybrid)
            used = [u for u in pf.info.get("models_used", []) if u["model"] == 0]
            err = float((pf.info.get("scale") or {}).get("rel_std") or float("nan"))
            if used:
                hy = used[0]["scale"] / truth
                inside = "yes" if abs(np.log(hy)) <= 2 * err else "no"
                covered.append(inside == "yes")
                log_errors.append((float(np.log(hy)), model_rot < RIGHT_MODEL_DEG))
        det_cm = 100 * hand_length(shape) if shape is not None else float("nan")
        gt_cm = 100 * (gt_hand_length(joints) or float("nan"))
        lengths.append((det_cm, gt_cm))
        for k, v in (("hand depth", by_depth), ("bones", bones[0]), ("palm", palm[0]), ("hand/det", size),
                     ("hybrid-rgb", hy)):
            if k != "hybrid-rgb" or np.isfinite(v):
                hits[k].append(bool(abs(v - 1.0) <= 0.1))
        print(f"{seq.seq_id:15s} {str(seq.meta.get('object'))[:22]:22s} {len(model):6d} {truth:12.4f} {by_depth:10.3f} "
              f"{bones[0]:6.3f} {bones[1]:6.3f} {palm[0]:6.3f} {palm[1]:6.3f} {size:8.3f} {hy:10.3f} {err:6.3f} "
              f"{inside:>6s} {det_cm:6.1f} {gt_cm:6.1f} {model_rot:7.1f}")
    print()
    for k, v in hits.items():
        print(f"{k:10s}: within 10% of the truth on {sum(v)}/{len(v)} sequences")
    L = np.array([x for x in lengths if np.all(np.isfinite(x))])
    if len(L) > 2:
        print(f"hand length: the detector's {L[:, 0].min():.1f}-{L[:, 0].max():.1f} cm (mean {L[:, 0].mean():.1f}), the "
              f"person's {L[:, 1].min():.1f}-{L[:, 1].max():.1f} cm (mean {L[:, 1].mean():.1f}); correlation "
              f"{np.corrcoef(L[:, 0], L[:, 1])[0, 1]:.2f}")
    if covered:
        print(f"hybrid-rgb: the truth within two of its reported standard deviations on {sum(covered)}/{len(covered)}")
        for label, e in (("every sequence", np.abs([v for v, _ in log_errors])),
                         (f"the models within {RIGHT_MODEL_DEG:.0f} deg of the truth",
                          np.abs([v for v, right in log_errors if right]))):
            if len(e):
                print(f"hybrid-rgb: its scale's log error over {label} ({len(e)}): root mean square "
                      f"{np.sqrt(np.mean(e ** 2)):.3f}, median {np.median(e):.3f}, the largest {e.max():.3f}")


if __name__ == "__main__":
    main()
