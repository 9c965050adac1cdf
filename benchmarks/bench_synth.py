"""Speed of the synthetic generator.

Prints frames rendered per second at 640x360 and at 1280x720 on this machine, all outputs
included (RGB with background, motion blur and noise, depth with noise, masks, poses,
keypoints, visibility; PNG/NPZ writing), for the per-frame loop and for the whole sequence
with its one-off set-up (object, grasp fitting, meshes); target: at least 20 frames/s at
640x360. With --bench-preset it also times `showme synth --preset bench` end to end and prints,
per sequence, the grasp fit (fingers in contact, hand and arm penetration depth into the
object) and the mean visible fraction of the hand.

Run: .venv/bin/python benchmarks/bench_synth.py [--frames N] [--bench-preset]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--bench-preset", action="store_true")
    ap.add_argument("--out", default=None, help="where to write the bench preset (default: a temporary folder; "
                                                 "it must not hold an earlier run, or nothing is regenerated)")
    args = ap.parse_args()

    from dataclasses import replace

    from showme.synth.generate import generate_dataset, preset

    print(f"cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        for w, h in ((640, 360), (1280, 720)):
            cfg = replace(preset("demo"), frames=args.frames, width=w, height=h)
            t0 = time.time()
            (path,) = generate_dataset(Path(tmp) / f"{w}x{h}", cfg)
            total = time.time() - t0
            timing = json.loads((path / "meta.json").read_text())["timing_s"]
            print(f"{w}x{h}: {timing['frames_per_s']:.1f} frames/s in the frame loop "
                  f"({args.frames} frames in {timing['frames']:.1f} s), {args.frames / total:.1f} frames/s with the "
                  f"set-up ({timing['setup']:.1f} s){'  target >= 20 frames/s' if w == 640 else ''}", flush=True)
        if args.bench_preset:
            out = Path(args.out) if args.out else Path(tmp) / "bench"
            t0 = time.time()
            paths = generate_dataset(out, preset("bench"))
            print(f"showme synth --preset bench (12 sequences x 300 frames at 640x360): {time.time() - t0:.0f} s")
            print(f"{'sequence':16s} {'object':22s} {'size':6s} {'texture':14s} {'grasp':9s} {'contacts':>8s} "
                  f"{'penetr.mm':>9s} {'arm pen.mm':>10s} {'hand vis.':>9s} {'frames/s':>8s}")
            for p in paths:
                m = json.loads((p / "meta.json").read_text())
                vis = json.loads((p / "visibility.json").read_text())
                mean_vis = sum(v["hand_visible"] for v in vis.values()) / len(vis)
                print(f"{p.name:16s} {m['object']:22s} {m['size_class']:6s} {m['texture_class']:14s} "
                      f"{m['grasp_type']:9s} {len(m['grasp']['fingers_in_contact']):8d} "
                      f"{m['grasp']['penetration_mm']:9.2f} {m['arm_penetration_mm']:10.2f} {mean_vis:9.2f} "
                      f"{m['timing_s']['frames_per_s']:8.1f}")


if __name__ == "__main__":
    main()
