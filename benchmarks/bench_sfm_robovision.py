"""`sfm` on the three real Robovision scenes of ../shared/data/robovision, calibration as GT.

Imports each scene into the SHOWMe layout (12 calibrated cameras -> 12 frames), runs `sfm`
with the settings for dark, low-contrast images (the preset sfm-real-dark), the same with
COLMAP's global mapper (GLOMAP) and with the defaults, and prints the registered views and the rotation / translation error after a
similarity alignment to the calibration. Target: all 12 views, rotation error under 1 degree.

With --tracks it prints instead why a scene fails to chain: for each ring neighbour pair, the SIFT
matches (ratio test) that the calibration's epipolar geometry confirms (Sampson error under 2 px), and
the three-view tracks through the middle view of each neighbour triplet (a keypoint of view i+1 with a
confirmed match in both i and i+2): the incremental mapper registers view i+2 only from such tracks.
Descriptors rotation-invariant (as COLMAP's default) and upright (the ring's cameras are upright). For
the rotation-invariant ones it also prints how many nearest-neighbour matches (ratio of the two nearest
distances under 0.8, under 0.95, any) the calibration confirms, against the count that chance confirms
(the same matches with view j's keypoints shuffled).

Run: .venv/bin/python benchmarks/bench_sfm_robovision.py [ROBOVISION_DIR] [--tracks]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path


def sampson_px(seq, poses, fids, i, j, p1, p2):
    """Sampson distance (pixels) of the point pairs ``p1[k] <-> p2[k]`` (Kx2, views i and j) to the
    calibration's epipolar geometry."""
    from showme.geometry.epipolar import sampson_distance

    return sampson_distance(seq.intrinsics(fids[i]).K, seq.intrinsics(fids[j]).K, poses[fids[i]], poses[fids[j]],
                            p1, p2)


def nearest_matches(kd, i, j):
    """The nearest neighbour in view j of each descriptor of view i: (index in i, index in j, ratio of the
    nearest to the second-nearest distance)."""
    import cv2
    import numpy as np

    knn = cv2.BFMatcher().knnMatch(kd[i][1], kd[j][1], k=2)
    a = np.array([m.queryIdx for m, _ in knn])
    b = np.array([m.trainIdx for m, _ in knn])
    r = np.array([m.distance / max(n.distance, 1e-9) for m, n in knn])
    return a, b, r


def confirmed_matches(kd, seq, poses, fids, i, j, ratio=0.8):
    """``{keypoint of view i: keypoint of view j}`` for the ratio-test matches within 2 px (Sampson) of
    the calibration's epipolar geometry."""
    a, b, r = nearest_matches(kd, i, j)
    ok = (sampson_px(seq, poses, fids, i, j, kd[i][0][a], kd[j][0][b]) < 2.0) & (r < ratio)
    return dict(zip(a[ok].tolist(), b[ok].tolist()))


def match_precision(kd, seq, poses, fids, i, j, ratios=(0.8, 0.95, 1.01), seed=0) -> list[tuple[int, int, int]]:
    """For each ratio threshold: (nearest-neighbour matches kept, those the calibration confirms, those it
    confirms after the matches of view j are shuffled: the count that chance alone gives)."""
    import numpy as np

    a, b, r = nearest_matches(kd, i, j)
    s = sampson_px(seq, poses, fids, i, j, kd[i][0][a], kd[j][0][b])
    chance = sampson_px(seq, poses, fids, i, j, kd[i][0][a], kd[j][0][np.random.default_rng(seed).permutation(b)])
    return [(int((r < t).sum()), int(((r < t) & (s < 2.0)).sum()), int(((r < t) & (chance < 2.0)).sum()))
            for t in ratios]


def track_diagnostic(data_dir) -> None:
    import cv2
    import numpy as np

    from showme.data import open_sequence
    from showme.poses.sfm import normalise_contrast

    sift = cv2.SIFT_create(nfeatures=8192, contrastThreshold=0.01)
    print("per ring neighbour pair i,i+1: confirmed matches / three-view tracks i,i+1,i+2 (sum, weakest triplet)")
    for scene in sorted(Path(data_dir).iterdir()):
        seq = open_sequence(scene)
        fids = seq.frame_ids
        for upright in (False, True):
            kd = []
            for f in fids:
                g = cv2.cvtColor(normalise_contrast(seq.rgb(f), 4.0), cv2.COLOR_RGB2GRAY)
                kps = sift.detect(g, None)
                if upright:  # one descriptor per location, orientation fixed to the image's up
                    kps = list({(round(k.pt[0], 1), round(k.pt[1], 1), round(k.size, 1)): k for k in kps}.values())
                    for k in kps:
                        k.angle = 0.0
                kps, desc = sift.compute(g, kps)
                kd.append((np.float32([k.pt for k in kps]), desc))
            n, poses = len(fids), seq.gt_poses()
            # each neighbour pair once in each direction: i -> i+1 and i+1 -> i
            ahead = [confirmed_matches(kd, seq, poses, fids, i, (i + 1) % n) for i in range(n)]
            behind = [confirmed_matches(kd, seq, poses, fids, (i + 1) % n, i) for i in range(n)]
            pairs = [len(m) for m in ahead]
            # tracks i, i+1, i+2: keypoints of the middle view matched back to i and on to i+2
            triplets = [len(set(behind[i]) & set(ahead[(i + 1) % n])) for i in range(n)]
            print(f"{scene.name:22s} {'upright' if upright else 'rotation-invariant':18s} pairs "
                  f"{sum(pairs):5d} (min {min(pairs):3d})  three-view tracks {sum(triplets):4d} "
                  f"(min {min(triplets):2d} at views {int(np.argmin(triplets)) + 1}-{int(np.argmin(triplets)) + 3})",
                  flush=True)
            if not upright:
                # how many of the nearest-neighbour matches are right at all, against what chance confirms
                prec = np.array([match_precision(kd, seq, poses, fids, i, (i + 1) % n) for i in range(n)]).sum(0)
                print(f"{'':22s} {'':18s} nearest-neighbour matches over the 12 pairs, confirmed / chance: " + ", ".join(
                    f"ratio < {t:g}: {m} kept, {ok} ({100 * ok / max(m, 1):.1f}%) / {c} ({100 * c / max(m, 1):.1f}%)"
                    for t, (m, ok, c) in zip((0.8, 0.95, 1.01), prec)), flush=True)


def main() -> None:
    from showme.data import open_sequence
    from showme.evaluate.rigid import evaluate_rigid
    from showme.importers.robovision import import_robovision
    from showme.poses.run import estimate_poses

    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    src = Path(args[0]) if args else Path(__file__).resolve().parents[2] / "shared" / "data" / "robovision"
    with tempfile.TemporaryDirectory() as tmp:
        import_robovision(src, Path(tmp) / "data")
        if "--tracks" in sys.argv:
            track_diagnostic(Path(tmp) / "data")
            return
        print(f"{'scene':22s} {'settings':18s} {'registered':>10s} {'models':>10s} {'rot.err deg':>11s} "
              f"{'trans.err mm':>12s} {'seconds':>8s}")
        for scene in sorted((Path(tmp) / "data").iterdir()):
            seq = open_sequence(scene)
            for label, method, conf in (("real-dark", "sfm-real-dark", None),
                                        ("real-dark, global", "sfm-real-dark", {"mapper": "global"}),
                                        ("default", "sfm", {"masks": "none"})):
                t0 = time.time()
                out = Path(tmp) / "out" / scene.name / f"{label.replace(', ', '_')}.json"
                pf, _ = estimate_poses(seq, method, out, conf)  # the preset of `showme methods sfm`
                r = evaluate_rigid(pf.poses, seq.gt_poses(), metric_scale=False)
                rot = "-" if r["rot_err_deg"] is None else f"{r['rot_err_deg']:.2f}"
                tr = "-" if r["trans_err_m"] is None else f"{r['trans_err_m'] * 1e3:.2f}"
                print(f"{scene.name:22s} {label:18s} {pf.num_estimated:>7d}/12 {str(pf.info['model_sizes']):>10s} "
                      f"{rot:>11s} {tr:>12s} {time.time() - t0:8.0f}", flush=True)


if __name__ == "__main__":
    main()
