"""Stage 2 on a dataset (default: the synthetic `--preset bench` in bench_data/synth_bench).

For each pose source (GT poses with the sequences' label masks; a stage-1 method's poses with masks
not from GT, the static-background model by default) and each method, reconstructs every sequence
(meshes cached under OUT and reused on a rerun), scores it against the GT scan and prints the
paper's Table 3 layout: Rec. rate, Acc.+, Comp.+ (cm, over reconstructed sequences), Acc. ratio,
Comp. ratio, F-score @5mm (and @2mm), time per sequence; then F@5mm split by object size and
texture class; then, for `sdf`, the rotation error of its input poses before and after its pose
refinement. With GT poses the meshes are scored as they are (align none); with estimated poses
after the trajectory's alignment to GT refined by ICP (align icp), as the paper did. A strict
visual hull (vh with alpha = 0) is printed as a reference row, and with GT poses `sdf` also
runs without its pose refinement (`sdf-fixed`), since exact poses need none; a method may carry settings
as `--set` reads them (`sdf:pose_pass_iterations=500`, its meshes in a folder of that name); `--methods sdf-decay` is
`sdf` with its carving after the pose pass decaying its step as the carving without a pass does. With --robovision, the three real
scenes of ../shared/data/robovision are reconstructed from their calibration (masks splatted
from the reference cloud) and scored against the reference at 1 and 2 mm.

With --profile every mesh is computed again with the loop's parts timed (``showme.recon.profile``:
set-up, rays, the window march, field and colour, loss, regularisers, backward, optimiser, mesh
extraction), and the mean seconds of each part per method are printed after the tables.

Run: .venv/bin/python benchmarks/bench_recon.py [DATA] [--out OUT] [--methods vh,fdr,sdf]
         [--poses gt,hybrid] [--sequences all|ID,ID,...] [--robovision [DIR]] [--no-synth] [--profile]
         [--no-reference]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[2] / "shared"


#: (method, poses source, sequence, {part: seconds}) of every mesh made with --profile
PROFILES: list[tuple[str, str, str, dict]] = []


def split_methods(text: str) -> list[str]:
    """``--methods`` at its commas outside brackets (a setting's value may be a list: ``sdf:stages=[[192,500,0]]``)."""
    out, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += {"[": 1, "]": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            out.append(text[start:i])
            start = i + 1
    return out + [text[start:]]


def run_one(seq, poses, source, name, out_dir, masks):
    from showme.errors import ShowmeError
    from showme.recon.profile import profiling_enabled
    from showme.recon.run import reconstruct, settings_path

    from showme.cli import _parse_settings

    out = out_dir / source / name / f"{seq.seq_id}.ply"
    method, *settings = name.split(":")  # METHOD:key=value:... as --set reads them
    try:
        t0 = time.time()
        # a method, or a preset of one (`showme methods`); --profile computes every mesh again
        reconstruct(seq, poses, method, out=out, masks=masks, force=profiling_enabled(),
                    conf=_parse_settings(settings))
        rec = json.loads(settings_path(out).read_text())
        if rec.get("info", {}).get("profile_s"):
            PROFILES.append((name, source, seq.seq_id, rec["info"]["profile_s"]))
        return out, rec, None, time.time() - t0
    except ShowmeError as e:
        print(f"  {seq.seq_id} {source} {name}: failed: {e.one_line()}", flush=True)
        return None, None, e.one_line(), None


def score(seq, mesh_path, est_poses, metric_scale):
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
    from showme.evaluate.rigid import evaluate_rigid

    if est_poses is None:
        return evaluate_reconstruction(mesh_path, seq.ho_mesh(), ReconEvalConfig(align="none"))
    r = evaluate_rigid(est_poses, seq.gt_poses(), metric_scale=metric_scale)
    M = np.asarray(r["alignment"]["matrix"])
    return evaluate_reconstruction(mesh_path, seq.ho_mesh(), ReconEvalConfig(align="icp"), transform=M)


def rotation_error(poses, seq, metric_scale):
    from showme.evaluate.rigid import evaluate_rigid

    return evaluate_rigid(poses, seq.gt_poses(), metric_scale=metric_scale)["rot_err_deg"]


def view_spread_deg(seq) -> float:
    """The largest angle (degrees) between a camera's direction from the scan's centre and the mean
    direction, over the GT poses: near 180 when the object is seen from every side, small when one
    side is never seen (no silhouette can carve it)."""
    verts = np.asarray(seq.ho_mesh().vertices)
    centre = 0.5 * (verts.min(0) + verts.max(0))
    dirs = np.array([np.linalg.inv(T)[:3, 3] - centre for T in seq.gt_poses().values() if T is not None])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    mean = dirs.mean(0) / np.linalg.norm(dirs.mean(0))
    return float(np.degrees(np.arccos(np.clip(dirs @ mean, -1, 1))).max())


def synthetic(args) -> dict:
    from showme.data import open_dataset
    from showme.data.poses_file import read_poses
    from showme.evaluate.recon import failed_result, ReconEvalConfig
    from showme.recon.run import refined_poses_path

    seqs = open_dataset(args.data)
    if args.sequences != "all":
        keep = set(args.sequences.split(","))
        seqs = [s for s in seqs if s.seq_id in keep]
    for seq in seqs:  # once per sequence, not once per pose source
        print(f"  {seq.seq_id} {seq.meta.get('object')}: views within {view_spread_deg(seq):.0f} deg of their "
              f"mean direction", flush=True)
    out_dir = Path(args.out)
    methods = split_methods(args.methods)
    results = defaultdict(dict)  # (source, method) -> seq -> record
    refinement = defaultdict(list)
    for source in args.poses.split(","):
        names = (["vh-strict"] if source == "gt" and not args.no_reference else []) + methods
        if source == "gt" and "sdf" in methods and not args.no_reference:
            names.append("sdf-fixed")  # exact poses need no refinement
        for seq in seqs:
            if source == "gt":
                poses, masks, est = seq.gt_poses_file(), "sequence", None
            else:
                poses = read_poses(Path(args.poses_dir) / seq.seq_id / f"poses_{source}.json", seq.seq_id)
                masks, est = args.estimated_masks, poses.poses
            for name in names:
                mesh, rec, err, _ = run_one(seq, poses, source, name, out_dir, masks)
                res = failed_result(err, ReconEvalConfig()) if mesh is None else score(seq, mesh, est, poses.metric_scale)
                res["seconds"] = None if rec is None else rec["seconds"]
                res["meta"] = {k: seq.meta.get(k) for k in ("size_class", "texture_class", "object")}
                results[(source, name)][seq.seq_id] = res
                print(f"  {seq.seq_id} {source:8s} {name:9s} F@5mm {res['fscore_5mm']:6.1f} F@2mm "
                      f"{res['fscore_2mm']:6.1f} {res['seconds'] or 0:6.0f} s", flush=True)
                if name.split(":")[0] == "sdf" and rec is not None and rec.get("refined_poses"):
                    refined = read_poses(refined_poses_path(mesh)).poses
                    pair = (rotation_error(poses.poses, seq, poses.metric_scale),
                            rotation_error(refined, seq, poses.metric_scale))
                    refinement[source].append(pair)
                    print(f"  {seq.seq_id} {source:8s} {name:9s} rotation error {pair[0]:.3f} -> {pair[1]:.3f} deg "
                          "(pose refinement)", flush=True)
    print_tables(results, refinement, len(seqs))
    return {f"{s}/{m}": v for (s, m), v in results.items()}


def print_tables(results, refinement, n_seqs) -> None:
    from showme.evaluate.recon import summarize_reconstructions

    print(f"\nTable 3 layout ({n_seqs} sequences; Acc.+/Comp.+ over reconstructed sequences; ratios and F @5mm, %)")
    head = (f"{'poses':8s} {'method':9s} {'Rec.rate':>8s} {'Acc.+cm':>8s} {'Comp.+cm':>8s} {'Acc.r':>6s} "
            f"{'Comp.r':>6s} {'F@5mm':>6s} {'F@2mm':>6s} {'s/seq':>6s}")
    print(head)
    for (source, name), per in results.items():
        rs = list(per.values())
        s = summarize_reconstructions(rs)
        secs = [r["seconds"] for r in rs if r.get("seconds") is not None]
        f2 = float(np.mean([r["fscore_2mm"] for r in rs]))

        def fmt(x, w=8, p=2):
            return f"{'-':>{w}s}" if x is None else f"{x:{w}.{p}f}"
        print(f"{source:8s} {name:9s} {s['rec_rate']:8.1f} {fmt(s['acc_cm_dagger'])} {fmt(s['comp_cm_dagger'])} "
              f"{s['acc_ratio_5mm']:6.1f} {s['comp_ratio_5mm']:6.1f} {s['fscore_5mm']:6.1f} {f2:6.1f} "
              f"{fmt(np.mean(secs) if secs else None, 6, 0)}")
    print("\nF@5mm by split")
    splits = [("small", "size_class"), ("large", "size_class"), ("textured", "texture_class"),
              ("less-textured", "texture_class")]
    print(f"{'poses':8s} {'method':9s} " + " ".join(f"{n:>13s}" for n, _ in splits))
    for (source, name), per in results.items():
        cells = []
        for value, key in splits:
            fs = [r["fscore_5mm"] for r in per.values() if r["meta"].get(key) == value]
            cells.append(f"{np.mean(fs):13.1f}" if fs else f"{'-':>13s}")
        print(f"{source:8s} {name:9s} " + " ".join(cells))
    if refinement:
        print("\nsdf pose refinement: mean rotation error of its input poses (deg, after alignment to GT)")
        for source, pairs in refinement.items():
            a = np.array(pairs, dtype=float)
            print(f"{source:8s} before {np.nanmean(a[:, 0]):.3f}  after {np.nanmean(a[:, 1]):.3f}  "
                  f"(lower on {int((a[:, 1] < a[:, 0]).sum())}/{len(a)} sequences)")


def robovision(src: Path, methods: list[str], out_dir: Path) -> dict:
    from showme.data import open_sequence
    from showme.data.masks import render_gt_masks
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
    from showme.importers.robovision import import_robovision

    print(f"\nRobovision scenes (calibrated poses, masks splatted from the reference; F-score vs the reference, %)")
    print(f"{'scene':22s} {'method':9s} {'F@1mm':>6s} {'F@2mm':>6s} {'Acc.cm':>7s} {'Comp.cm':>7s} {'s':>5s}")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        import_robovision(src, Path(tmp) / "data")
        for scene in sorted((Path(tmp) / "data").iterdir()):
            render_gt_masks(scene)
            seq = open_sequence(scene)
            for name in ["vh-strict"] + methods:
                mesh, rec, err, _ = run_one(seq, seq.gt_poses_file(), "robovision", name, out_dir, "sequence")
                if mesh is None:
                    print(f"{scene.name:22s} {name:9s} failed: {err}")
                    continue
                r = evaluate_reconstruction(mesh, seq.ho_mesh(), ReconEvalConfig(align="none"))
                out[f"{scene.name}/{name}"] = r
                print(f"{scene.name:22s} {name:9s} {r['fscore_curve']['1']:6.1f} {r['fscore_2mm']:6.1f} "
                      f"{r['acc_cm']:7.3f} {r['comp_cm']:7.3f} {rec['seconds']:5.0f}", flush=True)
    return out


def print_profile() -> list:
    """The --profile table: per method and pose source, the mean seconds per sequence of each part of
    the loop and its share of their sum."""
    from showme.recon.profile import PARTS

    groups = defaultdict(list)
    for name, source, _, table in PROFILES:
        groups[(name, source)].append(table)
    print("\nProfile (mean seconds per sequence, share of the timed total)")
    out = []
    for (name, source), tables in groups.items():
        parts = [p for p in PARTS if any(p in t for t in tables)]
        mean = {p: float(np.mean([t.get(p, 0.0) for t in tables])) for p in parts}
        total = sum(mean.values())
        print(f"  {name} from {source} ({len(tables)} sequences, {total:.1f} s timed):")
        for p in parts:
            print(f"    {p:<22s} {mean[p]:8.2f} s  {100 * mean[p] / max(total, 1e-9):5.1f}%")
        out.append({"method": name, "poses": source, "sequences": len(tables), "mean_s": mean})
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default="bench_data/synth_bench")
    ap.add_argument("--out", default="bench_data/recon")
    ap.add_argument("--poses-dir", default="bench_data/poses", help="where bench_poses.py wrote the poses files")
    ap.add_argument("--methods", default="vh,fdr,sdf")
    ap.add_argument("--poses", default="gt,hybrid", help="gt and/or stage-1 method names")
    ap.add_argument("--estimated-masks", default="background", help="mask source with estimated poses")
    ap.add_argument("--sequences", default="all")
    ap.add_argument("--robovision", nargs="?", const=str(SHARED / "data" / "robovision"), default=None)
    ap.add_argument("--no-synth", action="store_true")
    ap.add_argument("--no-reference", action="store_true",
                    help="with GT poses, leave out the reference rows (vh-strict, sdf-fixed)")
    ap.add_argument("--profile", action="store_true",
                    help="time each part of the optimised methods' loop (every mesh computed again) and print the table")
    args = ap.parse_args()
    if args.profile:
        os.environ["SHOWME_PROFILE"] = "1"
    report = {}
    if not args.no_synth:
        report["synthetic"] = synthetic(args)
    if PROFILES:
        report["profile"] = print_profile()
    if args.robovision:
        report["robovision"] = robovision(Path(args.robovision), split_methods(args.methods), Path(args.out))
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "results.json").write_text(json.dumps(report, indent=1, default=str))


if __name__ == "__main__":
    main()
