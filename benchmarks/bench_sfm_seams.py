"""Where an RGB-only `sfm` run breaks into models, and whether its two-view geometries could join them.

Reads the `sfm` runs that `benchmarks/bench_poses.py` left in OUT (one folder per sequence:
`poses_sfm.json` and COLMAP's `sfm_<id>/database.db`) and prints, per sequence:
- the models: frames, the frame ranges they cover, the median rotation error of their frames after a
  rotation-only alignment of that model alone to the truth (the model's own quality, placement aside);
- the verified pairs: how many, COLMAP's two-view configurations, and the accuracy of their relative
  rotations against the truth (the essential matrix re-estimated from the pair's inliers where COLMAP
  stored no relative pose: a small, far object often verifies as a homography), for pairs inside one
  model and for pairs across models or with an unregistered frame;
- the seams: verified pairs between the largest model and each further model of ``--min-frames``
  frames or more, and for those that have ``--min-votes`` such pairs, the error of the further model's
  rotation into the largest one's frame as the pairs' relative rotations vote it (their medoid, then
  the mean of the votes within 5 degrees of it), against the truth's.

Run: .venv/bin/python benchmarks/bench_sfm_seams.py [DATA] --out OUT [--sequences ID,...]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

#: COLMAP's TwoViewGeometry configurations
CONFIGS = {0: "undefined", 1: "degenerate", 2: "calibrated", 3: "uncalibrated", 4: "planar", 5: "panoramic",
           6: "planar or panoramic", 7: "watermark", 8: "multiple"}


def deg(A: np.ndarray, B: np.ndarray) -> float:
    from showme.geometry.rotations import geodesic_distance

    return float(np.rad2deg(geodesic_distance(A, B)))


def frame_runs(indices: list[int]) -> list[tuple[int, int]]:
    """Sorted frame indices -> their contiguous runs ``(first, last)``."""
    runs, start = [], None
    for i, x in enumerate(indices):
        if start is None:
            start = x
        if i + 1 == len(indices) or indices[i + 1] != x + 1:
            runs.append((start, x))
            start = None
    return runs


def world_rotation(model: dict, gt: dict) -> np.ndarray:
    """``G`` (model world -> GT world) with ``R_gt ~ R_model G`` over the model's frames (chordal mean)."""
    from showme.geometry.rotations import project_to_rotation

    return project_to_rotation(sum(model[f][:3, :3].T @ gt[f][:3, :3] for f in model))


def relative_rotation(g, p1: np.ndarray, p2: np.ndarray, K: np.ndarray) -> np.ndarray | None:
    """cam2_from_cam1's rotation: COLMAP's where it stored one, else from the essential matrix of the inliers."""
    import cv2

    if g.cam2_from_cam1 is not None:
        return np.asarray(g.cam2_from_cam1.rotation.matrix())
    E, inl = cv2.findEssentialMat(p1, p2, K, cv2.RANSAC, 0.999, 1.0)
    if E is None or E.shape != (3, 3):
        return None
    return cv2.recoverPose(E, p1, p2, K, mask=inl)[1]


def vote_rotation(votes: list[np.ndarray]) -> tuple[np.ndarray, int]:
    """The medoid of rotation ``votes``, refined by the chordal mean of the votes within 5 degrees."""
    from showme.geometry.rotations import project_to_rotation

    D = np.array([[deg(p, q) for q in votes] for p in votes])
    med = votes[int(np.argmin(np.median(D, axis=1)))]
    near = [q for q in votes if deg(q, med) < 5.0]
    return project_to_rotation(sum(near)), len(near)


def seams(seq, out: Path, min_frames: int, min_votes: int) -> None:
    import pycolmap

    sid = seq.seq_id
    pf = json.loads((out / sid / "poses_sfm.json").read_text())
    gt = seq.gt_poses()
    index = {f: i for i, f in enumerate(seq.frame_ids)}
    models = [{f: np.asarray(T) for f, T in pf["poses"].items() if T is not None}]
    models += [{f: np.asarray(T) for f, T in m.items()} for m in pf["info"].get("other_models", [])]
    models = [m for m in models if m]
    print(f"\n{sid} {seq.meta.get('object', '?')}: {len(models)} model(s), "
          f"{len(set().union(*models)) if models else 0}/{len(index)} frames in some model")
    owner: dict[str, int] = {}
    Gs = []
    for k, m in enumerate(models):
        for f in m:
            owner.setdefault(f, k)
        G = world_rotation(m, gt)
        Gs.append(G)
        if k < 8:
            err = np.median([deg(m[f][:3, :3] @ G, gt[f][:3, :3]) for f in m])
            runs = frame_runs(sorted(index[f] for f in m))
            shown = ", ".join(f"{a}-{b}" if a != b else f"{a}" for a, b in runs[:4]) + (" ..." if len(runs) > 4 else "")
            print(f"  model {k}: {len(m):3d} frames ({shown}), own rotation error {err:.1f} deg")
    db_path = out / sid / f"sfm_{sid}" / "database.db"
    if not db_path.is_file():
        print(f"  no database at {db_path}")
        return
    db = pycolmap.Database.open(str(db_path))
    names = {im.image_id: Path(im.name).stem for im in db.read_all_images()}
    keypoints: dict[int, np.ndarray] = {}

    def kp(i):
        if i not in keypoints:
            keypoints[i] = np.asarray(db.read_keypoints(i))[:, :2]
        return keypoints[i]

    pair_ids, geometries = db.read_two_view_geometries()
    K = seq.intrinsics(seq.frame_ids[0]).K
    inside, across = [], []
    votes: dict[int, list[np.ndarray]] = {}  # per further model, its verified pairs with the largest
    for pid, g in zip(pair_ids, geometries):
        i1, i2 = pycolmap.pair_id_to_image_pair(pid)
        a, b = names[i1], names[i2]
        m = np.asarray(g.inlier_matches)
        if len(m) < 8:
            continue
        R = relative_rotation(g, kp(i1)[m[:, 0]], kp(i2)[m[:, 1]], K)
        if R is None:
            continue
        e = deg(R, gt[b][:3, :3] @ gt[a][:3, :3].T)
        ka, kb = owner.get(a), owner.get(b)
        (inside if ka is not None and ka == kb else across).append(e)
        if 0 in (ka, kb) and ka != kb and None not in (ka, kb):
            k, (fa, fb, Rab) = (kb, (a, b, R)) if ka == 0 else (ka, (b, a, R.T))
            # R_fb = R_rel R_fa: model k's world into model 0's, Q = R^k_fb^T R_rel R^0_fa
            votes.setdefault(k, []).append(models[k][fb][:3, :3].T @ Rab @ models[0][fa][:3, :3])
    configs = Counter(CONFIGS.get(int(g.config), str(g.config)) for g in geometries)
    print(f"  {len(pair_ids)} verified pairs ({', '.join(f'{n} {c}' for c, n in configs.most_common())})")
    for label, errs in (("inside one model", inside), ("across models or unregistered", across)):
        if errs:
            e = np.array(errs)
            print(f"  two-view rotations {label}: {len(e)} pairs, median error {np.median(e):.1f} deg, "
                  f"{100 * np.mean(e < 10):.0f}% within 10 deg")
    further = [k for k in range(1, len(models)) if len(models[k]) >= min_frames]
    linked = [k for k in further if k in votes]
    print(f"  seams: {len(linked)} of the {len(further)} further models of {min_frames}+ frames share a verified "
          f"pair with the largest")
    for k in linked:
        if len(votes[k]) < min_votes:
            print(f"    model {k} ({len(models[k])} frames): {len(votes[k])} pair(s)")
            continue
        Q, n = vote_rotation(votes[k])
        print(f"    model {k} ({len(models[k])} frames): {len(votes[k])} pairs ({n} agree), placed "
              f"{deg(Q, Gs[k] @ Gs[0].T):.1f} deg off the truth")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default="bench_data/synth_bench")
    ap.add_argument("--out", required=True, help="a bench_poses.py output folder with sfm runs")
    ap.add_argument("--sequences", default="all", help="all, or sequence ids separated by commas")
    ap.add_argument("--min-frames", type=int, default=10)
    ap.add_argument("--min-votes", type=int, default=3)
    args = ap.parse_args()

    from showme.data import open_dataset

    seqs = open_dataset(Path(args.data))
    if args.sequences != "all":
        seqs = [s for s in seqs if s.seq_id in set(args.sequences.split(","))]
    for seq in seqs:
        if (Path(args.out) / seq.seq_id / "poses_sfm.json").is_file():
            seams(seq, Path(args.out), args.min_frames, args.min_votes)


if __name__ == "__main__":
    main()
