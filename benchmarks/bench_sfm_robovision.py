"""`sfm` on the three real Robovision scenes of ../shared/data/robovision, calibration as GT.

Imports each scene into the SHOWMe layout (12 calibrated cameras -> 12 frames), runs `sfm`
with the settings for dark, low-contrast images (showme.poses.sfm.REAL_DARK_CONF), the same with
COLMAP's global mapper (GLOMAP) and with the defaults, and prints the registered views and the rotation / translation error after a
similarity alignment to the calibration. Target: all 12 views, rotation error under 1 degree.

Run: .venv/bin/python benchmarks/bench_sfm_robovision.py [ROBOVISION_DIR]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    from showme.data import open_sequence
    from showme.evaluate.rigid import evaluate_rigid
    from showme.importers.robovision import import_robovision
    from showme.poses.run import estimate_poses
    from showme.poses.sfm import REAL_DARK_CONF

    src = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "shared" / "data" / "robovision"
    with tempfile.TemporaryDirectory() as tmp:
        import_robovision(src, Path(tmp) / "data")
        print(f"{'scene':22s} {'settings':18s} {'registered':>10s} {'models':>10s} {'rot.err deg':>11s} "
              f"{'trans.err mm':>12s} {'seconds':>8s}")
        for scene in sorted((Path(tmp) / "data").iterdir()):
            seq = open_sequence(scene)
            for label, conf in (("real-dark", REAL_DARK_CONF), ("real-dark, global", {**REAL_DARK_CONF, "mapper": "global"}),
                                ("default", {"masks": "none"})):
                t0 = time.time()
                pf, _ = estimate_poses(seq, "sfm", Path(tmp) / "out" / scene.name / f"{label.replace(', ', '_')}.json", conf)
                r = evaluate_rigid(pf.poses, seq.gt_poses(), metric_scale=False)
                rot = "-" if r["rot_err_deg"] is None else f"{r['rot_err_deg']:.2f}"
                tr = "-" if r["trans_err_m"] is None else f"{r['trans_err_m'] * 1e3:.2f}"
                print(f"{scene.name:22s} {label:18s} {pf.num_estimated:>7d}/12 {str(pf.info['model_sizes']):>10s} "
                      f"{rot:>11s} {tr:>12s} {time.time() - t0:8.0f}", flush=True)


if __name__ == "__main__":
    main()
