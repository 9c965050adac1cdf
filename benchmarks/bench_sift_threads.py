"""`sfm`'s SIFT extraction on one thread against all cores (then renumbered), on the same images.

For each sequence: `sfm` prepares its images and masks once (as it does before extracting: the
contrast normalisation and the dilated masks, in ``OUT/<id>/sfm_<id>/``); then COLMAP's SIFT extraction
runs on them ``--repeats`` times with one thread and as many with all cores, alternately (this
machine's other load falls on both alike), the latter's database renumbered by
:func:`showme.poses.features.colmap_db.renumber_images`. Prints the median seconds of each, their
ratio, and whether every renumbered database equals the one-thread database row for row (the image
and frame ids, keypoints and descriptors), which is what makes the mapper's result the same.

Run: .venv/bin/python benchmarks/bench_sift_threads.py [DATA] --out OUT [--sequences ID,...] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path


def extract(db: Path, work: Path, names: list[str], K, threads: int) -> float:
    """Seconds of one extraction of ``names`` from ``work/images`` (masks from ``work/masks``) into ``db``."""
    import pycolmap

    db.unlink(missing_ok=True)
    ext = pycolmap.FeatureExtractionOptions()
    ext.num_threads, ext.use_gpu = threads, False
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = "PINHOLE"
    reader.camera_params = f"{K.fx},{K.fy},{K.cx},{K.cy}"
    if (work / "masks").is_dir() and any((work / "masks").iterdir()):
        reader.mask_path = str(work / "masks")
    t0 = time.perf_counter()
    pycolmap.extract_features(db, work / "images", image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
                              reader_options=reader, extraction_options=ext, device=pycolmap.Device.cpu)
    return time.perf_counter() - t0


def main() -> None:
    from showme.data import open_sequence
    from showme.poses.features.colmap_db import database_rows, renumber_images
    from showme.poses.run import estimate_poses

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", nargs="?", default="bench_data/synth_bench")
    ap.add_argument("--out", required=True)
    ap.add_argument("--sequences", default="20230101000000", help="comma-separated ids")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    rows = []
    for sid in a.sequences.split(","):
        seq = open_sequence(Path(a.data) / sid)
        out = Path(a.out) / sid
        poses = out / "poses_sfm.json"
        if not poses.is_file():  # sfm once, for its prepared images and masks
            estimate_poses(seq, "sfm", poses)
        work = out / f"sfm_{sid}"
        names = sorted(p.name for p in (work / "images").glob("*.png"))
        K = seq.intrinsics(names[0][:-4])
        one_s, all_s, same = [], [], True
        for _ in range(a.repeats):
            one_s.append(extract(work / "one.db", work, names, K, 1))
            all_s.append(extract(work / "all.db", work, names, K, -1))
            renumber_images(work / "all.db", names)
            same &= database_rows(work / "all.db") == database_rows(work / "one.db")
        rows.append((sid, len(names), statistics.median(one_s), statistics.median(all_s), same))
    print("| sequence | frames | one thread, s | all cores, s | ratio | renumbered = one-thread database |")
    print("|---|---|---|---|---|---|")
    for sid, n, one, many, same in rows:
        print(f"| {sid} | {n} | {one:.1f} | {many:.1f} | {one / many:.2f} | {'yes' if same else 'NO'} |")


if __name__ == "__main__":
    main()
