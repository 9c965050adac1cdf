"""Stage 1 on a dataset (default: the synthetic `--preset bench` in bench_data/synth_bench).

Runs every method on every sequence (poses files cached under OUT, reused on a rerun) and prints
the paper's Table 2 layout: hand pose (MPJPE, PA-MPJPE, PCK@30mm, from the detector's keypoints of
the hand methods) and rigid transforms (rotation error, translation error, detection rate), plus the
relative pose quality at the three thresholds (mean and std over sequences), then the @(5cm & 10deg)
quality split by object size and texture class, and the mean runtime per sequence.

A method may be a registered preset (``showme methods`` lists them): ``hybrid-rgb`` (``depth=off``:
SfM + hand only, the paper's RGB setting), ``hybrid-noba`` (no joint refinement) and
``hybrid-depthmasks`` (masks from the depth segmentation instead of the sequence's own; run it with its
own ``--out``, since its SfM and hand runs differ); ``hybrid-photometric`` (grey levels in the
odometry), ``hybrid-fullba`` (SfM's points and the hand keypoints in the pose graph) and
``hybrid-rgb-ba`` (the RGB-only route with its adjustment) are the choices behind the defaults.

A method may carry settings, read as ``--set`` reads them: ``hybrid-rgb:sfm.band_filter=true`` (its poses
file is named after the whole variant, so that it is not reused for another). ``hand_length_m=person``
gives the method each sequence's true hand length (the GT hand's, wrist to the middle fingertip): the one
number an RGB video cannot show, as a user who measured their hand would give it
(``hybrid-rgb:hand_length_m=person``).

Run: .venv/bin/python benchmarks/bench_poses.py [DATA] [--out OUT] [--methods a,b,...] [--sequences ID,...]
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

METHODS = "sfm,hand,hand-median,hand-fixed,hand-smooth,hybrid,hybrid-rgb"

def variant(text: str) -> tuple[str, dict]:
    """``METHOD:key=value:...`` -> (the method or preset, its settings as ``--set`` reads them)."""
    from showme.cli import _parse_settings

    name, *rest = text.split(":")
    return name, _parse_settings(rest)


def person_hand_length(seq) -> float:
    """The sequence's GT hand length in metres (:func:`showme.evaluate.hand.gt_hand_length`)."""
    from showme.errors import ShowmeError
    from showme.evaluate.hand import gt_hand_length

    length = gt_hand_length(seq.gt_joints())
    if length is None:
        raise ShowmeError(f"{seq.seq_id} has no GT hand keypoints", None,
                          "hand_length_m=person needs a synthetic sequence (or one with GT joints)")
    return length


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default="bench_data/synth_bench")
    ap.add_argument("--out", default="bench_data/poses")
    ap.add_argument("--methods", default=METHODS)
    ap.add_argument("--sequences", default="all", help="all, or sequence ids separated by commas")
    args = ap.parse_args()

    from showme.data import open_dataset
    from showme.data.joints_file import read_joints
    from showme.evaluate.hand import evaluate_hand
    from showme.evaluate.rigid import evaluate_rigid
    from showme.poses.run import estimate_poses

    data = Path(args.data)
    if not data.is_dir():
        from showme.synth.generate import generate_dataset, preset

        print(f"generating the bench preset into {data} ...", flush=True)
        generate_dataset(data, preset("bench"))
    methods = args.methods.split(",")
    rows: dict[str, list[dict]] = defaultdict(list)
    seqs = open_dataset(data)
    if args.sequences != "all":
        seqs = [s for s in seqs if s.seq_id in set(args.sequences.split(","))]
    for seq in seqs:
        gt = seq.gt_poses()
        for m in methods:
            name, conf = variant(m)
            if conf.get("hand_length_m") == "person":
                conf["hand_length_m"] = round(person_hand_length(seq), 4)
            out = Path(args.out) / seq.seq_id / f"poses_{m.replace(':', '_').replace('=', '-')}.json"
            pf, path = estimate_poses(seq, name, out, conf)  # a method, or a preset of one (`showme methods`)
            r = evaluate_rigid(pf.poses, gt, metric_scale=pf.metric_scale)
            row = {"seq": seq.seq_id, "size": seq.meta.get("size_class"), "texture": seq.meta.get("texture_class"),
                   "rot": r["rot_err_deg"], "trans": r["trans_err_m"], "det": r["detection_rate"],
                   **{k: v for k, v in r["rel_pose_quality"].items()}, "seconds": pf.info.get("seconds")}
            jpath = path.with_name(path.stem + ".joints.json")
            if jpath.is_file():
                h = evaluate_hand(read_joints(jpath).joints, seq.gt_joints())
                row.update(mpjpe=h["mpjpe_mm"], pa=h["pa_mpjpe_mm"], pck=h["pck_30mm"])
            rows[m].append(row)
            print(f"{seq.seq_id} {seq.meta.get('object', '?'):22s} {m:18s} det {row['det']:5.1f}%  "
                  f"@2cm&4deg {row['2cm_4deg']:5.1f}%  @5cm&10deg {row['5cm_10deg']:5.1f}%  ({row['seconds']} s)",
                  flush=True)

    def mean(vals):
        vals = [v for v in vals if v is not None]
        return float(np.mean(vals)) if vals else float("nan")

    print("\nTable 2 (SHOWMe layout) on", data)
    print(f"{'method':18s} {'MPJPE mm':>9s} {'PA-MPJPE':>9s} {'PCK@30':>7s} | {'rot deg':>8s} {'trans m':>8s} "
          f"{'det %':>6s} | {'@2cm4deg':>13s} {'@5cm10deg':>13s} {'@10cm20deg':>13s} | {'s/seq':>6s}")
    for m in methods:
        R = rows[m]
        hand = [mean(r.get(k) for r in R) for k in ("mpjpe", "pa", "pck")]
        hand_s = " ".join(f"{v:>9.1f}" if np.isfinite(v) else f"{'-':>9s}" for v in hand[:2]) + \
            (f" {hand[2]:>7.1f}" if np.isfinite(hand[2]) else f" {'-':>7s}")
        rpq = " ".join(f"{mean(r[k] for r in R):6.1f}±{np.std([r[k] for r in R]):5.1f}"
                       for k in ("2cm_4deg", "5cm_10deg", "10cm_20deg"))
        print(f"{m:18s} {hand_s} | {mean(r['rot'] for r in R):8.2f} {mean(r['trans'] for r in R):8.4f} "
              f"{mean(r['det'] for r in R):6.1f} | {rpq} | {mean(r['seconds'] for r in R):6.1f}")
    print("\nRelative pose quality @(5cm & 10deg), mean over sequences, by split")
    splits = [("size", "small"), ("size", "large"), ("texture", "textured"), ("texture", "less-textured")]
    print(f"{'method':18s} {'all':>6s} " + " ".join(f"{v:>14s}" for _, v in splits))
    for m in methods:
        R = rows[m]
        vals = [mean(r["5cm_10deg"] for r in R)] + [mean(r["5cm_10deg"] for r in R if r[k] == v) for k, v in splits]
        print(f"{m:18s} {vals[0]:6.1f} " + " ".join(f"{v:14.1f}" for v in vals[1:]))


if __name__ == "__main__":
    main()
