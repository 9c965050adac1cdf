"""The focal length of a video without intrinsics: the default, SfM's free focal length, and which one
`showme run` keeps (its intrinsics stage, `showme.run.focal`), against the true camera.

Each sequence is made into a user's video as `showme run` sees it: its frames and masks, no depth, and the
default intrinsics of its image size (a 70-degree horizontal field of view). `sfm` then runs as the run's
intrinsics stage runs it (`sfm-video` with the focal length free), and the table prints, per sequence, the
true focal length, the default's and SfM's errors, SfM's standard deviation from its bundle adjustment
(`info.focal_std`), and the focal length each rule keeps: today's rule (the uncertainty, `choose_focal`)
beside the band it replaced (SfM's value when its fx and fy agree within 2% and it lies within 0.87-1.15
times the default). The bench sequences have the release camera (2% from the default); with
--focal-scales F,... one more sequence per factor is generated (`showme synth --focal-scale F`: the
camera's focal length F times the release camera's, the object held F times farther away).

Run: .venv/bin/python benchmarks/bench_focal.py [DATA] [--sequences ID,...] [--focal-scales 0.7,1.4]
     [--frames 300] [--out bench_data/focal]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

OLD_BAND = (0.87, 1.15)


def as_video(seq_dir: Path, out: Path) -> Path:
    """``seq_dir`` as a video without intrinsics: frames and masks linked, the default intrinsics written."""
    from showme.data.intrinsics import write_intrinsics
    from showme.data.sequence import open_sequence
    from showme.run.pipeline import default_intrinsics

    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    for name in ("rgb", "masks", "meta.json"):
        if (seq_dir / name).exists():
            os.symlink((seq_dir / name).resolve(), out / name)
    intr = open_sequence(seq_dir).intrinsics()
    write_intrinsics(out / "intrinsics.json", default_intrinsics(intr.width, intr.height))
    return out


def old_band(default_f: float, fx: float, fy: float) -> bool:
    return abs(fx - fy) < 0.02 * fx and OLD_BAND[0] < fx / default_f < OLD_BAND[1]


def main() -> None:
    from showme.data import open_dataset
    from showme.data.sequence import open_sequence
    from showme.poses.run import estimate_poses
    from showme.run.focal import choose_focal
    from showme.run.pipeline import VIDEO_PRESET
    from showme.synth.generate import HAND_SHAPES, SequenceSpec, SynthConfig, generate_dataset

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", nargs="?", default="bench_data/synth_bench")
    ap.add_argument("--sequences", default="20230101000000,20230101000001,20230101000003,20230101000005")
    ap.add_argument("--focal-scales", default="0.7,1.4")
    ap.add_argument("--frames", type=int, default=300, help="frames of the generated focal-scaled sequences")
    ap.add_argument("--out", default="bench_data/focal")
    args = ap.parse_args()
    out = Path(args.out)

    seqs = [s.path for s in open_dataset(args.data) if args.sequences == "all" or s.seq_id in args.sequences.split(",")]
    labels = {p: f"{p.name} (release camera)" for p in seqs}
    for f in [float(x) for x in args.focal_scales.split(",") if x]:
        cfg = SynthConfig(sequences=1, frames=args.frames, focal_scale=f,
                          specs=[SequenceSpec("006_mustard_bottle", "textured", "power", HAND_SHAPES[1], 2, 1)])
        (p,) = generate_dataset(out / f"synth_f{f:g}", cfg)
        seqs.append(p)
        labels[p] = f"mustard bottle, focal x{f:g}"

    print("| sequence | true f px | default: error | SfM: error, sd (1 sigma) | band (before): kept, error | "
          "uncertainty (now): kept, error | s |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for p in seqs:
        t0 = time.time()
        true_f = open_sequence(p).intrinsics().fx
        video = open_sequence(as_video(p, out / "videos" / p.parent.name / p.name))
        default_f = video.intrinsics().fx
        # a folder per case: the generated sequences share their ids with the bench's, and sfm's work folder
        # beside the poses file is named by the id
        pf, _ = estimate_poses(video, f"sfm-{VIDEO_PRESET}", out / "poses" / f"{p.parent.name}_{p.name}" / "sfm.json",
                               {"refine_focal": True}, force=True)
        registered = sum(T is not None for T in pf.poses.values())
        cams = (pf.info.get("cameras") or [[]])[0]
        stds = (pf.info.get("focal_std") or [None])[0]
        err = lambda f: 100 * (f / true_f - 1)  # noqa: E731
        row = {"sequence": labels[p], "true_f": true_f, "default_f": default_f, "registered": registered,
               "frames": len(pf.poses)}
        if registered >= 0.5 * len(pf.poses) and cams:
            fx, fy = cams[0][:2]
            sd = stds[0] if stds else None
            band_f = fx if old_band(default_f, fx, fy) else default_f
            choice = choose_focal(default_f, fx, fy, sd)
            row.update(sfm_f=fx, sd=sd, band_f=band_f, now_f=choice.fx, verdict=choice.verdict)
            sd_txt = "none" if sd is None else f"{100 * max(sd) / fx:.2f}%"
            print(f"| {labels[p]} | {true_f:.1f} | {err(default_f):+.1f}% | {err(fx):+.1f}%, {sd_txt} "
                  f"({registered}/{len(pf.poses)} frames) | {'SfM' if band_f != default_f else 'default'}, "
                  f"{err(band_f):+.1f}% | {'SfM' if choice.from_sfm else 'default'}, {err(choice.fx):+.1f}% | "
                  f"{time.time() - t0:.0f} |", flush=True)
        else:
            print(f"| {labels[p]} | {true_f:.1f} | {err(default_f):+.1f}% | {registered}/{len(pf.poses)} frames "
                  f"registered | default | default | {time.time() - t0:.0f} |", flush=True)
        rows.append(row)
    (out / "focal.json").write_text(json.dumps(rows, indent=1))
    for r in rows:
        if "verdict" in r:
            print(f"{r['sequence']}: {r['verdict']}")


if __name__ == "__main__":
    main()
