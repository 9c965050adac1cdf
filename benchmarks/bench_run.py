"""`showme run` on a 20-second 640x360 video: wall time per stage (target: under 10 minutes in total on
2 cores) and the F-score of the mesh against the GT scan.

The video is encoded here from a synthetic sequence (`--frames` frames at 30 frames/s, generated once into
bench_data/run_video/); `showme run` then runs with its defaults (hybrid poses, the vh preview, sdf) and
no intrinsics, in a fresh folder, as a user's video would. With --true-intrinsics it is given the
sequence's camera instead; --set METHOD.KEY=VALUE passes settings as `showme run --set` does (e.g.
--set hybrid.sfm.static_filter=false for SfM without its static-pixel filter, also in the focal-length run;
--sleeve-shades for masks without the sleeve's shades). Prints the
rotation error of the poses against the sequence's GT (after a similarity alignment) too, and, with metric
poses, the mesh scored again with ICP's scale free (the shape apart from the scale the hand gave;
--hand-length-cm CM gives a hand length as `showme run --hand-length-cm` does, and --hand-length-cm person
the person's, from the sequence's GT keypoints, as a user who measured it would).

With --focal-scale F the synthetic camera's focal length is F times the release camera's (the object held
F times farther away), for a camera far from the default intrinsics.

With --reuse-from DIR the run starts from a copy of an earlier run's folder (DIR, e.g. the default's
bench_data/run_video_600/out_sdf): `showme run` reuses the stages whose inputs and settings are unchanged,
so a mesh setting (--set sdf.KEY=VALUE) reruns the mesh stage alone on the same poses and masks; the
reused stages keep the seconds of the run that computed them.

Run: .venv/bin/python benchmarks/bench_run.py [--frames 600] [--recon sdf] [--true-intrinsics] [--set METHOD.K=V]
     [--focal-scale F] [--reuse-from DIR] [--sleeve-shades]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    import cv2
    import numpy as np

    from showme.data import open_sequence
    from showme.evaluate.hand import gt_hand_length
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
    from showme.synth.generate import HAND_SHAPES, SequenceSpec, SynthConfig, generate_dataset

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--recon", default="sdf")
    ap.add_argument("--true-intrinsics", action="store_true")
    ap.add_argument("--set", dest="settings", action="append", default=[],
                    help="setting METHOD.KEY=VALUE of showme run (repeatable)")
    ap.add_argument("--sleeve-shades", action="store_true",
                    help="showme run --sleeve-shades: the masks drop the sleeve's shades too")
    ap.add_argument("--hand-length-cm", default=None,
                    help="showme run --hand-length-cm: a length in cm, or 'person' for the GT hand's")
    ap.add_argument("--focal-scale", type=float, default=1.0,
                    help="the synthetic camera's focal length over the release camera's (showme synth --focal-scale)")
    ap.add_argument("--reuse-from", type=Path, default=None,
                    help="an earlier run's folder to start from (its unchanged stages are reused)")
    args = ap.parse_args()
    base = ROOT / "bench_data" / (f"run_video_{args.frames}" + (f"_f{args.focal_scale:g}" if args.focal_scale != 1.0 else ""))
    video = base / "video.mp4"
    if not video.is_file():
        t0 = time.time()
        cfg = SynthConfig(sequences=1, frames=args.frames, width=640, height=360, background="photo",
                          focal_scale=args.focal_scale, specs=[SequenceSpec("006_mustard_bottle", "textured", "power", HAND_SHAPES[1], 2, 1)])
        (seq_dir,) = generate_dataset(base / "data", cfg, overwrite=True)
        seq = open_sequence(seq_dir)
        vw = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (640, 360))
        for f in seq.frame_ids:
            vw.write(cv2.cvtColor(seq.rgb(f), cv2.COLOR_RGB2BGR))
        vw.release()
        print(f"generated {args.frames} frames and encoded {video} in {time.time() - t0:.0f} s")
    seq = open_sequence(next(p for p in (base / "data").iterdir() if p.is_dir()))
    hand_cm = None
    if args.hand_length_cm is not None:
        hand_cm = 100 * gt_hand_length(seq.gt_joints()) if args.hand_length_cm == "person" else float(args.hand_length_cm)
    tag = "".join(c if c.isalnum() else "_" for c in "_".join(args.settings))[:40] + ("_shades" if args.sleeve_shades else "")
    tag += "" if hand_cm is None else f"_hand{hand_cm:.1f}cm"
    out = base / f"out_{args.recon}{'_K' if args.true_intrinsics else ''}{'_' + tag if tag else ''}"
    if args.reuse_from is not None and args.reuse_from.resolve() == out.resolve():
        raise SystemExit(f"--reuse-from {args.reuse_from} is this run's own folder, which a run starts by removing: "
                         f"copy it elsewhere first (cp -r {out} {out}_base) and pass the copy")
    shutil.rmtree(out, ignore_errors=True)
    if args.reuse_from is not None:
        if not (args.reuse_from / "run.json").is_file():
            raise SystemExit(f"--reuse-from {args.reuse_from}: no run.json there; pass the folder of an earlier run")
        shutil.copytree(args.reuse_from, out)
    cmd = [sys.executable, "-m", "showme", "run", str(video), "--out", str(out), "--recon", args.recon]
    for item in args.settings:
        cmd += ["--set", item]
    if args.sleeve_shades:
        cmd += ["--sleeve-shades"]
    if hand_cm is not None:
        cmd += ["--hand-length-cm", repr(hand_cm)]
    if args.true_intrinsics:
        K = seq.intrinsics()
        cmd += ["--fx", str(K.fx), "--fy", str(K.fy), "--cx", str(K.cx), "--cy", str(K.cy)]
    t0 = time.time()
    res = subprocess.run(cmd, capture_output=True, text=True)
    total = time.time() - t0
    if res.returncode != 0:
        print(res.stdout[-2000:], res.stderr[-3000:])
        raise SystemExit(f"showme run failed (exit {res.returncode})")
    rec = json.loads((out / "run.json").read_text())
    print(f"showme run on a {args.frames / 30:.0f}-second 640x360 video ({args.frames} frames), recon {args.recon}, "
          f"{'true intrinsics' if args.true_intrinsics else 'no intrinsics given'}:")
    for name, st in rec["stages"].items():
        extra = {k: v for k, v in st.items() if k in ("frames", "source", "posed", "metric_scale", "faces", "units")}
        print(f"   {name:10s} {st.get('seconds') or 0:7.1f} s  {extra}")
    print(f"   total      {total:7.1f} s wall (target: under 600 s on 2 cores)")
    metric = rec["stages"]["poses"]["metric_scale"]
    print(f"   poses      rotation error {pose_rotation_error(out, seq, metric):.2f} deg against the GT "
          f"(after a {'rigid' if metric else 'similarity'} alignment){'; settings ' + str(args.settings) if args.settings else ''}")
    if (out / "mesh.poses.json").is_file():
        print(f"   poses      rotation error {pose_rotation_error(out, seq, metric, 'mesh.poses.json'):.2f} deg "
              f"after {args.recon}'s refinement (mesh.poses.json)")
    for mesh in ("preview_vh.ply", "mesh.ply"):
        if (out / mesh).is_file():
            r = evaluate_reconstruction(out / mesh, seq.ho_mesh(), ReconEvalConfig(
                align="icp", icp_scale=not metric, pred_units="m" if metric else "none"))
            print(f"   {mesh:15s} F@5mm {r['fscore_5mm']:.1f}%, F@2mm {r['fscore_2mm']:.1f}%, Acc. {r['acc_cm']:.2f} cm, "
                  f"Comp. {r['comp_cm']:.2f} cm (after a global registration + ICP"
                  f"{' with scale' if not metric else ''})")
            if metric and mesh == "mesh.ply":  # the shape apart from the metric scale
                r = evaluate_reconstruction(out / mesh, seq.ho_mesh(), ReconEvalConfig(
                    align="icp", icp_scale=True, pred_units="m"))
                factor = float(np.cbrt(np.linalg.det(np.asarray(r["alignment"]["matrix"])[:3, :3])))
                person = gt_hand_length(seq.gt_joints())
                print(f"   {mesh:15s} F@5mm {r['fscore_5mm']:.1f}%, F@2mm {r['fscore_2mm']:.1f}% with ICP's scale "
                      f"too, which scales the mesh by {factor:.3f} (the poses' "
                      f"{rec['stages']['poses'].get('scale', 'scale')}; the person's hand is {100 * person:.1f} cm: "
                      f"--hand-length-cm {100 * person:.1f} gives it)")


def pose_rotation_error(out: Path, seq, metric: bool, name: str = "poses.json") -> float:
    """Mean rotation error (degrees) of ``OUT/name`` (the run's poses, or ``mesh.poses.json``: those
    refined by ``sdf``) against ``seq``'s GT poses; the imported frames map onto the source frames through
    ``OUT/sequence/import.json``'s input indices."""
    from showme.data.poses_file import read_poses
    from showme.evaluate.rigid import evaluate_rigid

    pf = read_poses(out / name)
    frames = json.loads((out / "sequence" / "import.json").read_text())["frames"]
    est = {seq.frame_ids[int(frames[f]["input_index"])]: T for f, T in pf.poses.items() if f in frames}
    return float(evaluate_rigid(est, seq.gt_poses(), metric_scale=metric)["rot_err_deg"])


if __name__ == "__main__":
    main()
