"""`sfm` with each feature backend, beside COLMAP's SIFT measured in the same run.

Two parts, one table each:
- the three real Robovision scenes of ../shared/data/robovision (12 calibrated cameras, no masks),
  with default settings but the backend (``auto``: the default itself, and the backend it ran): registered views and rotation / translation error after a
  similarity alignment to the calibration (target: 12/12 and under 1 degree on each);
- the `--preset bench` sequences (bench_data/synth_bench, generated when missing), `sfm` alone with the
  sequences' own masks: registered-frame share and relative pose quality @(5cm & 10deg), mean over the
  sequences and per split (small / large / textured / less-textured), and per sequence the time of each
  step (extraction and matching per frame, verification, mapping) and the peak memory.

Each (backend, sequence) runs in its own process, so that its peak memory (ru_maxrss) is its own.

An entry of ``--backends`` may set more of ``sfm``'s settings: ``auto:tracks=off`` is the default backend
without the optical-flow point tracks (so ``--backends auto,auto:tracks=off`` measures what they add).

Run: .venv/bin/python benchmarks/bench_sfm_features.py [--backends sift,xfeat,...] [--sequences ID,...|all]
     [--no-robovision] [--no-synth] [--data DIR] [--out DIR] [--jobs N]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROBOVISION = ROOT.parent / "shared" / "data" / "robovision"

CHILD = r"""
import json, resource, sys, time
from showme.data import open_sequence
from showme.evaluate.rigid import evaluate_rigid
from showme.poses.run import estimate_poses
seq_dir, conf, out = sys.argv[1:4]
seq = open_sequence(seq_dir)
t0 = time.time()
pf, _ = estimate_poses(seq, "sfm", out, json.loads(conf), force=True)
seconds = time.time() - t0
r = evaluate_rigid(pf.poses, seq.gt_poses(), metric_scale=False)
print("RESULT " + json.dumps({"registered": pf.num_estimated, "frames": len(seq), "rot_err_deg": r["rot_err_deg"],
      "trans_err_m": r["trans_err_m"], "rpq": r["rel_pose_quality"], "seconds": seconds,
      "timings": pf.info.get("timings", {}), "models": pf.info.get("model_sizes"), "features": pf.info.get("features"),
      "point_tracks": pf.info.get("point_tracks"), "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def variant_settings(variant: str) -> dict:
    """The ``sfm`` settings of a ``--backends`` entry: ``NAME`` is ``{"features": NAME}``, and
    ``NAME:key=value:...`` sets more, read as ``--set`` reads them (``auto:tracks=off``: the default
    backend without point tracks)."""
    from showme.cli import _parse_settings

    name, *rest = variant.split(":")
    return {"features": name, **_parse_settings(rest)}


def run_one(seq_dir: Path, backend: str, out: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", CHILD, str(seq_dir), json.dumps(variant_settings(backend)),
                           str(out)], capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    tail = (proc.stderr or "").strip().splitlines()[-1:] or ["no output"]
    return {"error": tail[0]}


def fmt(v, spec=".2f"):
    return "-" if v is None else format(v, spec)


def robovision(backends: list[str], work: Path) -> None:
    from showme.importers.robovision import import_robovision

    if not ROBOVISION.is_dir():
        print(f"(no {ROBOVISION}: Robovision part skipped)")
        return
    data = work / "robovision"
    import_robovision(ROBOVISION, data)
    print("\nRobovision, default settings but the backend (calibration as GT)")
    print(f"| scene | backend | ran | registered | rot. err deg | trans. err mm | extract s | match s | s | peak MB |\n"
          "|---|---|---|---|---|---|---|---|---|---|")
    for scene in sorted(p for p in data.iterdir() if p.is_dir()):
        for b in backends:
            r = run_one(scene, b, work / "out" / scene.name / f"{b.replace(':', '_')}.json")
            if "error" in r:
                print(f"| {scene.name} | {b} | error: {r['error']} | | | | | | | |", flush=True)
                continue
            tr = None if r["trans_err_m"] is None else r["trans_err_m"] * 1e3
            t = r["timings"]
            print(f"| {scene.name} | {b} | {r['features']} | {r['registered']}/{r['frames']} | {fmt(r['rot_err_deg'])} | "
                  f"{fmt(tr)} | {t.get('extract_s', 0):.0f} | {t.get('match_s', 0):.0f} | {r['seconds']:.0f} | "
                  f"{r['peak_mb']:.0f} |", flush=True)


def synth(backends: list[str], data: Path, sequences: str, out: Path, jobs: int = 1) -> None:
    from showme.data import open_dataset

    if not data.is_dir():
        from showme.synth.generate import generate_dataset, preset

        print(f"generating the bench preset into {data} ...", flush=True)
        generate_dataset(data, preset("bench"))
    seqs = list(open_dataset(data))
    if sequences != "all":
        keep = set(sequences.split(","))
        seqs = [s for s in seqs if s.seq_id in keep]
    rows = defaultdict(list)
    print("\nbench sequences, sfm alone with the sequences' own masks")
    print("| sequence | backend | ran | registered % | @5cm10deg | rot. err deg | extract s/frame | match s/frame | "
          "tracks s | verify s | mapping s | total s | peak MB |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    cells = [(seq, b) for seq in seqs for b in backends]
    # each cell in its own process; with --jobs N, N of them at a time (each then under the others' load)
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        # each backend in its own folder: sfm's work folder (images, masks, database) sits beside the poses
        # file, and two cells of one sequence running at once must not share it
        futures = [pool.submit(run_one, seq.path, b, out / seq.seq_id / b.replace(':', '_') / "poses_sfm.json")
                   for seq, b in cells]
        for (seq, b), future in zip(cells, futures):
            r = future.result()
            if "error" in r:
                print(f"| {seq.seq_id} | {b} | error: {r['error']} | | | | | | | | | | |", flush=True)
                continue
            r["split"] = {"size": seq.meta.get("size_class"), "texture": seq.meta.get("texture_class")}
            rows[b].append(r)
            t, n = r["timings"], r["frames"]
            ran = r["features"] + (" + tracks" if r.get("point_tracks") else "")
            print(f"| {seq.seq_id} | {b} | {ran} | {100 * r['registered'] / n:.1f} | {r['rpq']['5cm_10deg']:.1f} | "
                  f"{fmt(r['rot_err_deg'])} | {t.get('extract_s', 0) / n:.3f} | {t.get('match_s', 0) / n:.3f} | "
                  f"{t.get('track_s', 0):.1f} | {t.get('verify_s', 0) + t.get('track_verify_s', 0):.1f} | "
                  f"{t.get('mapping_s', 0) + t.get('mapping_tracks_s', 0):.1f} | {r['seconds']:.0f} | "
                  f"{r['peak_mb']:.0f} |", flush=True)
    print("\n| backend | registered % | @5cm10deg all | small | large | textured | less-textured | s/seq | peak MB |")
    print("|---|---|---|---|---|---|---|---|---|")
    for b in backends:
        rs = rows[b]
        if not rs:
            continue

        def mean(vals):
            vals = list(vals)
            return sum(vals) / len(vals) if vals else None

        def split(key, value):
            return mean(r["rpq"]["5cm_10deg"] for r in rs if r["split"].get(key) == value)

        print(f"| {b} | {mean(100 * r['registered'] / r['frames'] for r in rs):.1f} | "
              f"{mean(r['rpq']['5cm_10deg'] for r in rs):.1f} | {fmt(split('size', 'small'), '.1f')} | "
              f"{fmt(split('size', 'large'), '.1f')} | {fmt(split('texture', 'textured'), '.1f')} | "
              f"{fmt(split('texture', 'less-textured'), '.1f')} | {mean(r['seconds'] for r in rs):.0f} | "
              f"{max(r['peak_mb'] for r in rs):.0f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--backends", default="auto,sift,xfeat,xfeat-dense,xfeat+lighterglue,aliked+lightglue,disk+lightglue",
                    help="backends, comma-separated; auto is sfm's default (the backend it picks is the 'ran' column); "
                         "NAME:key=value sets more of sfm's settings (auto:tracks=off: without point tracks)")
    ap.add_argument("--sequences", default="all")
    ap.add_argument("--data", default=str(ROOT / "bench_data" / "synth_bench"))
    ap.add_argument("--out", default=str(ROOT / "bench_data" / "sfm_features"))
    ap.add_argument("--no-robovision", action="store_true")
    ap.add_argument("--no-synth", action="store_true")
    ap.add_argument("--jobs", type=int, default=1, help="bench cells run at a time (each its own process; on 2 "
                                                         "cores, 2 halves the wall time and slows each cell)")
    args = ap.parse_args()
    backends = args.backends.split(",")
    if not args.no_robovision:
        with tempfile.TemporaryDirectory() as tmp:
            robovision(backends, Path(tmp))
    if not args.no_synth:
        synth(backends, Path(args.data), args.sequences, Path(args.out), args.jobs)


if __name__ == "__main__":
    main()
