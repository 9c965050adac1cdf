"""The ``showme`` command: one typer app, each command a thin wrapper over a function."""

from __future__ import annotations

import json
import sys
from functools import wraps
from pathlib import Path
from typing import Optional

import typer

from showme.errors import ShowmeError

INTERRUPTED = "showme: interrupted; the files already written are complete, and a rerun reuses them"


def _say_interrupted() -> None:
    """The interrupt's one line on stderr, after what the command printed so far."""
    sys.stdout.flush()
    sys.stderr.write(INTERRUPTED + "\n")
    sys.stderr.flush()


class _Showme(typer.Typer):
    """The top-level app: a Ctrl-C that lands outside a command's own handling (:func:`_friendly`), while
    click parses the arguments or exits after the command returned, ends like any interrupt, with one
    line and exit code 130, not a traceback (every output is written under a temporary name and
    renamed, so what is on disk is whole)."""

    def __call__(self, *args, **kwargs):
        try:
            return super().__call__(*args, **kwargs)
        except KeyboardInterrupt:
            _say_interrupted()
            sys.exit(130)


app = _Showme(add_completion=False, no_args_is_help=True,
              help="Object-agnostic hand-object 3D reconstruction and the SHOWMe benchmark.")
evaluate_app = typer.Typer(no_args_is_help=True, help="Score poses, hand keypoints or a reconstruction "
                                                      "against ground truth (docs/metrics.md).")
import_app = typer.Typer(no_args_is_help=True, help="Import other datasets into the SHOWMe layout.")
app.add_typer(evaluate_app, name="evaluate")
app.add_typer(import_app, name="import")


def _interrupt_in_a_finaliser(unraisable) -> None:
    """``sys.unraisablehook``: a Ctrl-C that lands inside a finaliser (a ``__del__``, a weakref callback)
    cannot unwind the command, and Python would print "Exception ignored in ..." with a traceback and go
    on; it stops the command here instead, with the same line and exit code as any interrupt. Every
    output is written under a temporary name and renamed (showme.outputs), so nothing on disk is partial."""
    if isinstance(unraisable.exc_value, KeyboardInterrupt):
        import os

        _say_interrupted()
        os._exit(130)
    sys.__unraisablehook__(unraisable)


_interrupt_seen = [False]


def _on_interrupt(signum, frame):
    """SIGINT: remembered, then raised as Python's default handler does."""
    _interrupt_seen[0] = True
    raise KeyboardInterrupt


def _friendly(fn):
    """Turn a ShowmeError into a one-line message on stderr and exit code 2; an interrupt into one line
    and exit code 130, also when a library caught the interrupt and failed otherwise after it (trimesh
    keeps an exception raised while it imports an optional part and fails when that part is used)."""

    @wraps(fn)
    def wrapper(*args, **kwargs):
        import signal
        import threading

        sys.unraisablehook = _interrupt_in_a_finaliser
        _interrupt_seen[0] = False
        previous = None
        if threading.current_thread() is threading.main_thread():
            previous = signal.signal(signal.SIGINT, _on_interrupt)
        try:
            return fn(*args, **kwargs)
        except ShowmeError as e:
            typer.echo(f"showme: error: {e.one_line()}", err=True)
            raise typer.Exit(e.exit_code) from None
        except (KeyboardInterrupt, Exception) as e:
            if not (isinstance(e, KeyboardInterrupt) or _interrupt_seen[0]):
                raise
            # every output is written under a temporary name and renamed (showme.outputs): what is on disk
            # is complete, and a rerun reuses it
            typer.echo(INTERRUPTED, err=True)
            raise typer.Exit(130) from None
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)

    return wrapper


def _print_json(obj) -> None:
    sys.stdout.write(json.dumps(obj, indent=1, default=_json_default) + "\n")


def _json_default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)


def _help_with_methods(stage: str):
    """A command class whose ``--help`` ends with ``stage``'s methods, presets and settings, read from the
    registry when the help is shown (not at every start)."""
    from typer.core import TyperCommand

    class WithMethods(TyperCommand):
        def format_help(self, ctx, formatter):
            from showme.methods import help_epilog

            self.epilog = help_epilog(stage) if stage != "both" else help_epilog("poses") + "\n\n" + \
                help_epilog("recon")
            return super().format_help(ctx, formatter)

    return WithMethods


def _set_help(example: str, dict_example: str) -> str:
    """The help of a command's ``--set`` option, with its own examples."""
    return (f"Setting key=value (repeatable; values read as JSON when they parse), e.g. --set {example}; "
            f"key.sub=value sets one entry of a dict setting (--set {dict_example}).")


def _set_method_help(example: str) -> str:
    """The help of ``--set`` on a command that runs several methods."""
    return (f"Setting method.key=value (repeatable; values as JSON when they parse), e.g. --set {example} "
            "--set hybrid.sfm.features=xfeat.")


@app.command()
@_friendly
def demo(out: Path = typer.Option(Path("demo_out"), help="Folder for everything the demo writes."),
         frames: int = typer.Option(90, help="Frames of the demo sequence.")):
    """The whole pipeline on the built-in synthetic sequence: poses, reconstructions, scores, HTML report."""
    from showme.demo import run_demo

    run_demo(out, frames=frames)


@app.command()
@_friendly
def info(path: Path = typer.Argument(..., help="A dataset root, one sequence folder, or a poses file."),
         depth_root: Optional[Path] = typer.Option(None, help="Where <seq_id>/depth/*.xyz.npz live, if not "
                                                  "beside the RGB or in <root>_depth."),
         as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Summarise a dataset or a sequence (frames, poses, meshes and their units, what is missing), or a poses
    file (method, frames with a pose, and for sfm the feature backend that ran)."""
    from showme.data.summary import dataset_summary, format_summary

    summary = dataset_summary(path, depth_root)
    _print_json(summary) if as_json else typer.echo(format_summary(summary))


@app.command()
@_friendly
def validate(path: Path = typer.Argument(..., help="A dataset root or one sequence folder."),
             depth_root: Optional[Path] = typer.Option(None, help="Where <seq_id>/depth/*.xyz.npz live, if not "
                                                      "beside the RGB or in <root>_depth."),
             fast: bool = typer.Option(False, help="Read image headers only (skip full decoding): a truncated PNG "
                                          "whose header reads is not found."),
             as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Check every file; list each problem with its file. Exit code 1 when there is any."""
    from showme.data.validate import validate_path

    if not path.exists():
        raise ShowmeError("no such folder", path, "give a dataset root or a sequence folder")
    reports = validate_path(path, decode_images=not fast, depth_root=depth_root)
    n_problems = sum(len(r.problems) for r in reports)
    if as_json:
        _print_json({"ok": n_problems == 0, "problems": n_problems,
                     "sequences": [{"sequence": r.seq_id, "path": str(r.path), "ok": r.ok,
                                    "problems": [{"file": f, "problem": m} for f, m in r.problems],
                                    "notes": r.notes} for r in reports]})
    else:
        for r in reports:
            typer.echo(f"{r.seq_id}: {'ok' if r.ok else f'{len(r.problems)} problem(s)'}")
            for f, m in r.problems:
                typer.echo(f"  {f}: {m}")
            for note in r.notes:
                typer.echo(f"  note: {note}")
        typer.echo(f"{len(reports)} sequence(s), {n_problems} problem(s)")
    if n_problems:
        raise typer.Exit(1)


@import_app.command("robovision")
@_friendly
def import_robovision_cmd(src: Path = typer.Argument(..., help="The robovision folder, or one scene."),
                          dst: Path = typer.Argument(..., help="Dataset root to write into.")):
    """Import Robovision multi-view scenes (12 calibrated cameras -> 12 frames), checked by reprojection."""
    from showme.importers.robovision import import_robovision

    checks = import_robovision(src, dst)
    for scene, per in checks.items():
        ratio = min(c["shifted_error"] / c["error"] for c in per.values())
        typer.echo(f"{scene}: {len(per)} frames -> {dst / scene}; the reference cloud projects inside every image "
                   f"({min(c['inside'] for c in per.values()):.0%} or more of its points) and is photo-consistent "
                   f"across views (error {ratio:.2f}x lower than with a 25 px shift, worst camera)")


def _read_transform(path: Path):
    import numpy as np

    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ShowmeError("transform file not found", path, "check the path") from None
    except json.JSONDecodeError:
        raise ShowmeError("transform file is not JSON", path, "write a 4x4 list or the output of "
                                                              "`showme evaluate poses --json`") from None
    if isinstance(data, dict):
        data = (data.get("alignment") or {}).get("matrix", data.get("matrix"))
    M = np.asarray(data, dtype=np.float64) if data is not None else np.zeros(0)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ShowmeError("transform is not a finite 4x4 matrix", path,
                          "write a 4x4 list or the output of `showme evaluate poses --json`")
    return M


@evaluate_app.command("recon")
@_friendly
def evaluate_recon(pred: Path = typer.Option(..., help="Predicted mesh or point cloud."),
                   gt: Path = typer.Option(..., help="GT mesh or point cloud (or a sequence folder: its scan)."),
                   align: str = typer.Option("none", help="none | poses | icp"),
                   transform: Optional[Path] = typer.Option(None, help="Sim(3) pred->GT: a 4x4 JSON list, or "
                                                            "the JSON of `showme evaluate poses`."),
                   icp_scale: bool = typer.Option(False, help="Let ICP estimate a scale."),
                   pred_units: str = typer.Option("auto", help="Units of the prediction: auto (mm when its box "
                                                  "is over 1) | m | mm | none (as they are: a mesh from SfM "
                                                  "poses, scaled by --transform)."),
                   samples: int = typer.Option(200_000, help="Samples per surface."),
                   seed: int = typer.Option(0, help="Sampling seed."),
                   as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Accuracy, completeness, ratios and F-score (1..15 mm) of a reconstruction."""
    from showme.data.sequence import is_sequence_dir, open_sequence
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction

    if gt.is_dir() and is_sequence_dir(gt):
        gt = open_sequence(gt).mesh_path("ho")
    M = _read_transform(transform) if transform is not None else None
    res = evaluate_reconstruction(pred, gt, ReconEvalConfig(samples=samples, seed=seed, align=align,
                                                            icp_scale=icp_scale, pred_units=pred_units),
                                 transform=M)
    if as_json:
        _print_json(res)
        return
    if not res["reconstructed"]:
        typer.echo(f"not reconstructed: {res['failure']} (F-score 0)")
        return
    typer.echo(f"Acc. {res['acc_cm']:.3f} cm  Comp. {res['comp_cm']:.3f} cm  "
               f"Acc. ratio@5mm {res['acc_ratio_5mm']:.1f}%  Comp. ratio@5mm {res['comp_ratio_5mm']:.1f}%  "
               f"F@5mm {res['fscore_5mm']:.1f}%  F@2mm {res['fscore_2mm']:.1f}%")


@evaluate_app.command("poses")
@_friendly
def evaluate_poses(pred: Path = typer.Option(..., help="Poses file (showme.poses JSON)."),
                   gt: Path = typer.Option(..., help="The sequence folder with the GT poses."),
                   max_pairs: Optional[int] = typer.Option(None, help="Use a seeded random subset of this many "
                                                           "ordered pairs for relative pose quality."),
                   seed: int = typer.Option(0, help="Seed of the pair subset."),
                   per_frame: bool = typer.Option(False, help="Include per-frame errors in the JSON."),
                   as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Rotation / translation error after alignment, detection rate, relative pose quality."""
    from showme.data.poses_file import read_poses
    from showme.data.sequence import open_sequence
    from showme.evaluate.rigid import evaluate_rigid

    seq = open_sequence(gt)
    pf = read_poses(pred, expected_sequence=seq.seq_id)
    gt_poses = seq.gt_poses()
    if not gt_poses:
        raise ShowmeError("the sequence has no GT poses", seq.path / "icp_res", "evaluate against a sequence with "
                                                                                 "icp_res/*/f_trans.txt")
    unknown = [f for f in pf.poses if f not in gt_poses and f not in seq.frame_ids]
    if pf.poses and len(unknown) == len(pf.poses):
        raise ShowmeError(f"none of the {len(pf.poses)} frames of the poses file is a frame of {seq.seq_id}", pred,
                          "pass the poses file of this sequence")
    res = evaluate_rigid(pf.poses, gt_poses, metric_scale=pf.metric_scale, max_pairs=max_pairs, seed=seed)
    res["sequence"], res["method"] = seq.seq_id, pf.method
    if not per_frame:
        res.pop("per_frame")
    if as_json:
        _print_json(res)
        return
    rq = res["rel_pose_quality"]
    rot = "n/a" if res["rot_err_deg"] is None else f"{res['rot_err_deg']:.2f} deg"
    tr = "n/a" if res["trans_err_m"] is None else f"{res['trans_err_m']:.4f} m"
    typer.echo(f"{seq.seq_id} [{pf.method}] rot. error {rot}, trans. error {tr}, detection "
               f"{res['detection_rate']:.1f}%, relative pose quality @2cm&4deg {rq['2cm_4deg']:.1f}% "
               f"@5cm&10deg {rq['5cm_10deg']:.1f}% @10cm&20deg {rq['10cm_20deg']:.1f}% "
               f"({'subset of ' if res['pairs']['subset'] else ''}{res['pairs']['pairs_evaluated']} pairs; "
               f"alignment {res['alignment']['method']}, scale {res['alignment']['scale']:.4f})")


@evaluate_app.command("hand")
@_friendly
def evaluate_hand_cmd(pred: Path = typer.Option(..., help="Joints file (showme.joints JSON)."),
                      gt: Path = typer.Option(..., help="The sequence folder with joints/*.json."),
                      as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """MPJPE, PA-MPJPE, PCK@30mm, AUC of the PCK curve (0-100 mm), detection rate."""
    from showme.data.joints_file import read_joints
    from showme.data.sequence import open_sequence
    from showme.evaluate.hand import evaluate_hand

    seq = open_sequence(gt)
    jf = read_joints(pred, expected_sequence=seq.seq_id)
    gt_joints = seq.gt_joints()
    if not gt_joints:
        raise ShowmeError("the sequence has no GT keypoints", seq.path / "joints", "evaluate against a sequence "
                                                                                   "with joints/*.json")
    res = evaluate_hand(jf.joints, gt_joints)
    res["sequence"], res["method"] = seq.seq_id, jf.method
    res.pop("per_frame_mpjpe_mm", None)
    if as_json:
        _print_json(res)
        return
    fmt = (lambda v: "n/a" if v is None else f"{v:.1f} mm")
    typer.echo(f"{seq.seq_id} [{jf.method}] MPJPE {fmt(res['mpjpe_mm'])}, PA-MPJPE {fmt(res['pa_mpjpe_mm'])}, "
               f"PCK@30mm {res['pck_30mm']:.1f}%, AUC(0-100mm) {res['auc_0_100mm']:.1f}%, "
               f"detection {res['detection_rate']:.1f}%")


@evaluate_app.command("decompose")
@_friendly
def evaluate_decompose_cmd(folder: Path = typer.Option(..., "--dir", help="The --out folder of `showme decompose`."),
                           gt: Path = typer.Option(..., help="The sequence folder with the GT meshes."),
                           transform: Optional[Path] = typer.Option(None, help="Sim(3) of the decomposition's frame "
                                                                    "to the GT scan (a 4x4 JSON list, or the JSON "
                                                                    "of `showme evaluate recon --align icp`); "
                                                                    "default: the same frame (GT poses)."),
                           as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Object F-score against the GT object, label IoU, hand vertex error and MPJPE, finger contacts."""
    from showme.data.sequence import open_sequence
    from showme.evaluate.decompose import evaluate_decomposition

    seq = open_sequence(gt)
    M = _read_transform(transform) if transform is not None else None
    res = evaluate_decomposition(seq, folder, transform=M)
    if as_json:
        _print_json(res)
        return
    o, f, h, c = res["object"], res["fused_as_object"], res["hand"], res["contacts"]
    typer.echo(f"{seq.seq_id}: object F@5mm {o['fscore_5mm']:.1f}% (the fused mesh as the object: "
               f"{f['fscore_5mm']:.1f}%), object label IoU {res['labels']['object_iou']:.3f}, hand vertex error "
               f"{h['mean_vertex_error_mm']:.1f} mm (keypoints alone {h['keypoints_only_vertex_error_mm']:.1f} mm), "
               f"MPJPE {h['mpjpe_mm']:.1f} mm" + ("" if c is None else
                                                 f", fingers in contact {', '.join(c['predicted']) or 'none'} "
                                                 f"(truth {', '.join(c['truth']) or 'none'})"))


@app.command()
@_friendly
def decompose(sequence: Path = typer.Argument(..., help="A sequence folder."),
              mesh: Path = typer.Option(..., help="The fused hand-object mesh (from `showme reconstruct`)."),
              poses: str = typer.Option(..., help="The poses file the mesh was made from, or 'gt'."),
              hand_model: str = typer.Option("anny", help="anny | mano (with --mano)."),
              mano: Optional[Path] = typer.Option(None, help="Your MANO_RIGHT.pkl (licence-gated, not bundled)."),
              out: Optional[Path] = typer.Option(None, help="Output folder (default: estimates/<seq_id>/decompose)."),
              setting: list[str] = typer.Option([], "--set", help=_set_help("label_views=40", "hand=left")),
              as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """The fused mesh split into the object (watertight), the parametric hand on it, and their contacts."""
    from showme.data.poses_file import write_poses
    from showme.data.sequence import open_sequence
    from showme.decompose import DecomposeSettings
    from showme.decompose import decompose as run_decompose

    seq = open_sequence(sequence)
    out = out or Path("estimates") / seq.seq_id / "decompose"
    conf = DecomposeSettings.from_dict({"hand_model": hand_model, "mano_path": str(mano) if mano else None,
                                        **_parse_settings(setting)})
    poses_path = Path(poses)
    if poses == "gt":
        if not seq.gt_poses():
            raise ShowmeError("the sequence has no GT poses", seq.path / "icp_res", "give --poses FILE")
        poses_path = write_poses(Path(out) / "poses_gt.json", seq.gt_poses_file())
    rec = run_decompose(seq, mesh, poses_path, out, conf, work_dir=Path(out) / "work")
    if as_json:
        _print_json(rec)
        return
    typer.echo(f"{seq.seq_id}: {rec['labels']['hand_vertices']} hand and {rec['labels']['object_vertices']} object "
               f"vertices; fingers in contact: {', '.join(rec['fingers_in_contact']) or 'none'}; "
               f"{rec['timings']['total_s']:.0f} s -> {out}")


@app.command()
@_friendly
def synth(out_dir: Path = typer.Argument(..., help="Dataset root to write the sequences into."),
          preset_name: Optional[str] = typer.Option(None, "--preset", help="demo | bench (docs/synthetic.md)."),
          sequences: Optional[int] = typer.Option(None, help="Number of sequences."),
          frames: Optional[int] = typer.Option(None, help="Frames per sequence."),
          resolution: Optional[str] = typer.Option(None, help="WxH, e.g. 640x360 or 1280x720."),
          seed: Optional[int] = typer.Option(None, help="Base seed: the same seed gives the same files."),
          objects: Optional[list[str]] = typer.Option(None, "--objects", help="Object names of the library or "
                                                      "mesh files (repeat the option)."),
          depth_noise: Optional[bool] = typer.Option(None, help="RealSense-like depth noise and holes."),
          motion_blur: Optional[bool] = typer.Option(None, help="Motion blur."),
          focal_scale: Optional[float] = typer.Option(None, help="Focal length over the release camera's "
                                                      "(the object is held that much farther away)."),
          contact_sheet_path: Optional[Path] = typer.Option(None, "--contact-sheet",
                                                            help="Also write a PNG grid of frames with masks."),
          overwrite: bool = typer.Option(False, help="Regenerate sequences that already exist.")):
    """Write SHOWMe-like synthetic sequences with exact ground truth in the release layout."""
    from dataclasses import replace

    from showme.synth.contact_sheet import contact_sheet
    from showme.synth.generate import SynthConfig, generate_dataset, preset

    cfg = preset(preset_name) if preset_name else SynthConfig()
    changes = {}
    if sequences is not None:
        changes["sequences"] = sequences
    if frames is not None:
        changes["frames"] = frames
    if seed is not None:
        changes["seed"] = seed
    if objects:
        changes["objects"] = list(objects)
        changes["specs"] = []
    if depth_noise is not None:
        changes["depth_noise"] = depth_noise
    if motion_blur is not None:
        changes["motion_blur"] = motion_blur
    if focal_scale is not None:
        changes["focal_scale"] = focal_scale
    if resolution:
        try:
            w, h = (int(v) for v in resolution.lower().split("x"))
        except ValueError:
            raise ShowmeError(f"--resolution '{resolution}' is not WxH", None, "write e.g. 640x360") from None
        if w < 64 or h < 36:
            raise ShowmeError(f"--resolution {w}x{h} is too small", None, "use at least 64x36")
        changes.update(width=w, height=h)
    cfg = replace(cfg, **changes)
    if cfg.sequences < 1 or cfg.frames < 2:
        raise ShowmeError("need at least 1 sequence of 2 frames", None, "raise --sequences / --frames")
    paths = generate_dataset(out_dir, cfg, overwrite=overwrite)
    typer.echo(f"wrote {len(paths)} sequence(s) of {cfg.frames} frames at {cfg.width}x{cfg.height} into {out_dir}")
    if contact_sheet_path is not None:
        typer.echo(f"contact sheet: {contact_sheet(paths, contact_sheet_path)}")


def _parse_rgb(text: str | None):
    if text is None:
        return None
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(0 <= v <= 255 for v in vals):
        raise ShowmeError(f"colour '{text}' is not R,G,B", None, "write three values 0-255, e.g. 30,160,60")
    return vals


@app.command(cls=_help_with_methods("poses"))
@_friendly
def poses(sequence: Path = typer.Argument(..., help="A sequence folder."),
          method: str = typer.Option(..., help="Stage-1 method or <method>-<preset> (listed below)."),
          preset: Optional[str] = typer.Option(None, help="A preset of the method (listed below)."),
          out: Optional[Path] = typer.Option(None, help="Poses file to write (default: "
                                             "estimates/<seq_id>/poses_<method>.json)."),
          masks: str = typer.Option("auto", help="Hand-object masks: auto | sequence | depth | background | gt."),
          hand: str = typer.Option("auto", help="Which hand holds the object: auto | right | left."),
          sleeve_color: Optional[str] = typer.Option(None, help="Sleeve colour R,G,B (default: estimated)."),
          force: bool = typer.Option(False, help="Recompute even if the poses file exists with the same settings."),
          setting: list[str] = typer.Option([], "--set", help=_set_help("depth=off", "sfm.features=xfeat")),
          as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Stage 1: one rigid transform (cam_from_obj) per frame, written as a poses file."""
    from showme.data.summary import features_label
    from showme.poses.base import REGISTRY
    from showme.poses.run import estimate_poses

    conf = _parse_settings(setting)
    defaults = REGISTRY.resolve(method, preset)[0].defaults()
    for key, val in (("masks", masks), ("hand", hand), ("sleeve_rgb", _parse_rgb(sleeve_color))):
        if key in defaults and val != defaults[key]:
            conf[key] = val
    pf, path = estimate_poses(sequence, method, out, conf, force=force, preset=preset)
    summary = {"sequence": pf.sequence, "method": pf.method, "poses_file": str(path), "frames": len(pf.poses),
               "estimated": pf.num_estimated, "metric_scale": pf.metric_scale, "seconds": pf.info.get("seconds")}
    if "features" in pf.info:
        summary["features"] = features_label(pf.info)
    if as_json:
        _print_json(summary)
    else:
        features = f", features {summary['features']}" if "features" in summary else ""
        typer.echo(f"{pf.sequence} [{pf.method}{features}]: {pf.num_estimated}/{len(pf.poses)} frames with a pose "
                   f"-> {path}")


def _parse_settings(items: list[str]) -> dict:
    """``key=value`` pairs; values are read as JSON when they parse (numbers, lists, booleans), else as text."""
    conf = {}
    for item in items or []:
        if "=" not in item:
            raise ShowmeError(f"setting '{item}' is not key=value", None, "write e.g. --set resolution=192")
        k, v = item.split("=", 1)
        try:
            conf[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            conf[k.strip()] = v
    return conf


@app.command(cls=_help_with_methods("recon"))
@_friendly
def reconstruct(sequence: Path = typer.Argument(..., help="A sequence folder."),
                poses: str = typer.Option(..., help="Poses file (from `showme poses`), or 'gt' for the "
                                          "sequence's GT poses."),
                method: str = typer.Option("vh", help="Stage-2 method or <method>-<preset> (listed below)."),
                preset: Optional[str] = typer.Option(None, help="A preset of the method (listed below)."),
                out: Optional[Path] = typer.Option(None, help="Mesh to write, .ply/.obj/.glb (default: "
                                                   "estimates/<seq_id>/recon_<method>_<poses method>.ply)."),
                masks: str = typer.Option("auto", help="Hand-object masks: auto | sequence | depth | background | gt."),
                max_views: Optional[int] = typer.Option(None, help="Use at most this many posed frames, evenly spread."),
                setting: list[str] = typer.Option([], "--set", help=_set_help("resolution=192",
                                                                          "pose_pass.fine_samples=8")),
                force: bool = typer.Option(False, help="Recompute even if the mesh exists with the same settings."),
                as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Stage 2: the hand-object surface from posed frames and masks, in the frame of the poses."""
    from showme.recon.run import reconstruct as run_reconstruct
    from showme.recon.run import settings_path

    result, path = run_reconstruct(sequence, poses, method, out, _parse_settings(setting), masks=masks,
                                   max_views=max_views, force=force, preset=preset)
    record = json.loads(settings_path(path).read_text())
    summary = {"sequence": record["sequence"], "method": method, "mesh": str(path), "views": record["views"],
               "faces": record["faces"], "seconds": record["seconds"], "reused": result is None,
               "refined_poses": record.get("refined_poses")}
    if as_json:
        _print_json(summary)
    else:
        extra = f", refined poses -> {summary['refined_poses']}" if summary["refined_poses"] else ""
        typer.echo(f"{summary['sequence']} [{method}]: {summary['faces']} faces from {summary['views']} views "
                   f"-> {path}{extra}")


def _split(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def _parse_method_settings(items: list[str], methods: list[str]) -> dict[str, dict]:
    """``method.key=value`` pairs -> ``{method: {key: value}}`` (values as in ``--set``; ``key`` may be a
    dotted path into a dict setting); ``method`` must be one of ``methods``, the ones the command runs."""
    out: dict[str, dict] = {}
    for k, v in _parse_settings(items).items():
        if "." not in k:
            raise ShowmeError(f"setting '{k}' does not name its method", None,
                              "write method.key=value, e.g. --set vh.resolution=192")
        method, key = k.split(".", 1)
        if method not in methods:
            raise ShowmeError(f"setting '{k}' is for method '{method}', which this command does not run", None,
                              f"name one of: {', '.join(methods)}")
        out.setdefault(method, {})[key] = v
    return out


@app.command(cls=_help_with_methods("both"))
@_friendly
def bench(data_dir: Path = typer.Argument(..., help="A dataset root (or one sequence) in the SHOWMe layout."),
          poses: str = typer.Option("gt,sfm,hand-fixed,hybrid", help="Stage-1 methods or <method>-<preset> names, "
                                    "comma-separated (listed below)."),
          recon: str = typer.Option("vh,fdr,sdf", help="Stage-2 methods or <method>-<preset> names, comma-separated "
                                    "('' for none)."),
          out: Path = typer.Option(..., help="Run folder: results.sqlite, bench.json, cache/, logs/."),
          sequences: str = typer.Option("", help="Sequence ids to run, comma-separated (default: all)."),
          executor: str = typer.Option("local", help="local (process pool) | ray | inline (this process)."),
          workers: Optional[int] = typer.Option(None, help="Parallel cells (default: half the cores)."),
          address: Optional[str] = typer.Option(None, help="Ray cluster address (with --executor ray); "
                                                "default: start a local one."),
          setting: list[str] = typer.Option([], "--set", help=_set_method_help("vh.resolution=192")),
          estimated_masks: str = typer.Option("auto", help="Masks for stage 2 from estimated poses: auto (the "
                                              "sequence's own, else the background model) | background | gt."),
          eval_samples: int = typer.Option(200_000, help="Surface samples of each reconstruction score."),
          retry_failed: bool = typer.Option(False, help="Also redo failed cells whose settings are unchanged."),
          report: bool = typer.Option(True, help="Write the HTML report at the end."),
          decompose: bool = typer.Option(False, help="Also split each reconstruction into the object, the hand "
                                         "and their contacts and score them (--set decompose.KEY=VALUE).")):
    """Run the benchmark grid (sequences x pose methods x reconstruction methods), resumably."""
    from showme.bench.grid import BenchConfig
    from showme.bench.runner import run_bench
    pose_list, recon_list = _split(poses), _split(recon)
    conf = _parse_method_settings(setting, pose_list + recon_list + (["decompose"] if decompose else []))
    cfg = BenchConfig(str(data_dir), poses=pose_list, recon=recon_list, sequences=_split(sequences) or None,
                      poses_conf={m: c for m, c in conf.items() if m in pose_list},
                      recon_conf={m: c for m, c in conf.items() if m in recon_list},
                      estimated_masks=estimated_masks, eval_samples=eval_samples, decompose=decompose,
                      decompose_conf=conf.get("decompose", {}))
    summary = run_bench(cfg, out, executor=executor, workers=workers, address=address, retry_failed=retry_failed)
    typer.echo(f"benchmark: {summary['cells']} cells ({summary['reused']} reused, {summary['ran']} run, "
               f"{summary['failed']} failed) in {summary['seconds']} s -> {Path(out) / 'results.sqlite'}")
    if report:
        from showme.report.build import write_report

        written = write_report(out, "html,md")
        typer.echo(f"report: {written['html']}")


@app.command("report")
@_friendly
def report_cmd(run_dir: Path = typer.Argument(..., help="A run folder of `showme bench`."),
               fmt: str = typer.Option("html", "--format", help="md | latex | csv | html (comma-separated for "
                                       "several)."),
               out: Optional[Path] = typer.Option(None, help="Report folder (default: RUN_DIR/report)."),
               thumbnails: bool = typer.Option(True, help="Render the per-sequence figures (HTML).")):
    """Write the paper's tables and figures for a benchmark run."""
    from showme.report.build import write_report

    for f, path in write_report(run_dir, fmt, out, thumbnails=thumbnails).items():
        typer.echo(f"{f}: {path}")


@app.command()
@_friendly
def view(run_dir: Path = typer.Argument(..., help="A run folder of `showme bench`."),
         sequence: str = typer.Option(..., help="The sequence id to show."),
         port: int = typer.Option(8080, help="Port of the viewer's web page."),
         host: str = typer.Option("127.0.0.1", help="Address to serve on (0.0.0.0 for other machines).")):
    """An interactive 3D view of one sequence of a run (needs the extra: pip install 'showme[view]')."""
    from showme.report.viewer import serve

    serve(run_dir, sequence, port=port, host=host)


@app.command("run", cls=_help_with_methods("both"))
@_friendly
def run_cmd(input_path: Path = typer.Argument(..., metavar="INPUT", help="A video file (mp4/mov/avi/...), a folder "
                                            "of images, or a sequence folder in the SHOWMe layout."),
            out: Path = typer.Option(..., help="Output folder (mesh, poses, masks, report; reused on a rerun)."),
            fx: Optional[float] = typer.Option(None, help="Focal length x in pixels of the input video or images."),
            fy: Optional[float] = typer.Option(None, help="Focal length y (default: fx)."),
            cx: Optional[float] = typer.Option(None, help="Principal point x (default: the image centre)."),
            cy: Optional[float] = typer.Option(None, help="Principal point y (default: the image centre)."),
            intrinsics: Optional[Path] = typer.Option(None, help="intrinsics.json (SHOWMe layout format) instead."),
            poses: str = typer.Option("hybrid", help="Stage-1 method or <method>-<preset> (a method with a "
                                      "'video' preset runs with it unless another is named)."),
            recon: str = typer.Option("sdf", help="Stage-2 method or <method>-<preset> (vh is written first as a "
                                      "quick preview)."),
            preview: bool = typer.Option(True, help="Write the vh preview before the main method."),
            decompose: bool = typer.Option(True, help="Split the mesh into the object, the fitted hand and their "
                                           "contacts (OUT/decompose/; --set decompose.KEY=VALUE)."),
            sleeve_color: Optional[str] = typer.Option(None, help="Sleeve colour R,G,B to remove (default: estimated)."),
            sleeve_shades: bool = typer.Option(False, help="The masks also drop the sleeve's shades (its "
                                               "chromaticity at 0.3-1.6 times its brightness): cleaner masks, "
                                               "measured slower and no better on a video (docs/benchmarks.md)."),
            hand_length_cm: Optional[float] = typer.Option(
                None, help="Your hand's length in cm (the wrist crease to the tip of the middle finger, the hand "
                "flat): the mesh's metric size comes from it (default: an adult's mean, 18.3 cm, +-7%)."),
            frames: int = typer.Option(1, help="Keep every N-th frame of the input."),
            max_size: int = typer.Option(640, help="Resize so that the longest side is at most this (0: keep)."),
            max_frames: int = typer.Option(300, help="At most this many frames, evenly spread (0: all)."),
            setting: list[str] = typer.Option([], "--set", help=_set_method_help("sdf.rays=2048")
                                                 + " Name the method as --poses / --recon do.")):
    """Your own video in, a textured mesh out: import, masks, poses, reconstruction, report.

    Exit codes: 0 done, 2 bad input, 3 no hand in the video, 4 nothing moves in the video.
    """
    from showme.run.pipeline import RunConfig, run_pipeline

    intr = None
    if intrinsics is not None:
        from showme.data.intrinsics import read_intrinsics

        shared, _ = read_intrinsics(intrinsics)
        if shared is None:
            raise ShowmeError("no shared camera in the file", intrinsics, "give one \"K\" for all frames")
        intr = [shared.fx, shared.fy, shared.cx, shared.cy]
    elif fx is not None:
        intr = [fx, fy if fy is not None else fx, cx, cy]
    elif any(v is not None for v in (fy, cx, cy)):
        raise ShowmeError("--fy/--cx/--cy need --fx", None, "give --fx (and optionally the others)")
    conf = _parse_method_settings(setting, [poses, recon, "decompose"])
    cfg = RunConfig(poses=poses, recon=recon, preview=preview, intrinsics=intr, sleeve_rgb=_parse_rgb(sleeve_color),
                    sleeve_shades=sleeve_shades, step=frames, max_size=max_size, max_frames=max_frames,
                    hand_length_m=None if hand_length_cm is None else hand_length_cm / 100.0,
                    recon_conf=conf.get(recon, {}),
                    poses_conf=conf.get(poses, {}), decompose=decompose, decompose_conf=conf.get("decompose", {}))
    run_pipeline(input_path, out, cfg)


@app.command("annotate")
@_friendly
def annotate_cmd(first: str = typer.Argument(..., metavar="[STEP] SEQUENCE_DIR",
                                             help="segment | track | refine | register-hand to run one step, "
                                                  "then the sequence folder; or only the folder for all four."),
                 second: Optional[Path] = typer.Argument(None, metavar="", show_default=False),
                 scan: Optional[Path] = typer.Option(None, help="The 3D scan of the grasp (default: the "
                                                     "sequence's gt_mesh/ho/homesh.obj)."),
                 init: Optional[Path] = typer.Option(None, help="First frame's pose: an f_trans.txt or a poses "
                                                     "file (default: global registration, FPFH + RANSAC)."),
                 out: Optional[Path] = typer.Option(None, help="Annotation folder (default: the sequence itself)."),
                 depth_root: Optional[Path] = typer.Option(None, help="Root of the SHOWMe_depth tree."),
                 sleeve_color: Optional[str] = typer.Option(None, help="Sleeve colour R,G,B (default: estimated)."),
                 near: Optional[float] = typer.Option(None, help="Near end of the depth band, metres (default: auto)."),
                 far: Optional[float] = typer.Option(None, help="Far end of the depth band, metres (default: auto)."),
                 save_points: bool = typer.Option(False, help="Also write each frame's hand-object point cloud."),
                 keypoints: Optional[Path] = typer.Option(None, help="21 hand keypoints (JSON, metres, scan frame) "
                                                          "to start the hand fit (default: detected)."),
                 object_mesh: Optional[Path] = typer.Option(None, help="Object mesh in the scan frame (default: "
                                                            "gt_mesh/obj_mesh with registration.json)."),
                 hand_model: str = typer.Option("anny", help="anny | mano."),
                 mano: Optional[Path] = typer.Option(None, help="Your MANO_RIGHT.pkl (for --hand-model mano)."),
                 refine_iterations: int = typer.Option(250, help="Adam steps of the pose refinement."),
                 refine_grid: bool = typer.Option(True, help="Grid search over the refinement's λ_smooth, λ_wd "
                                                  "(off: the first pair only)."),
                 overwrite: bool = typer.Option(False, help="Replace the release's own icp_res/ and hand mesh."),
                 as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Annotate an RGB-D capture as SHOWMe did: segment, ICP tracking, pose refinement, hand registration."""
    from showme.annotate.pipeline import STEPS, AnnotateConfig, annotate

    if first in STEPS:
        if second is None:
            raise ShowmeError(f"`showme annotate {first}` needs the sequence folder", None,
                              f"run showme annotate {first} SEQUENCE_DIR")
        steps, sequence = [first], Path(second)
    else:
        if second is not None:
            raise ShowmeError(f"unknown step '{first}'", None, f"use one of {', '.join(STEPS)}, or give only the folder")
        steps, sequence = list(STEPS), Path(first)
    cfg = AnnotateConfig(scan=str(scan) if scan else None, init=str(init) if init else None,
                         keypoints=str(keypoints) if keypoints else None,
                         object_mesh=str(object_mesh) if object_mesh else None, overwrite=overwrite)
    cfg.segment.sleeve_rgb = _parse_rgb(sleeve_color)
    cfg.segment.near_m, cfg.segment.far_m, cfg.segment.save_points = near, far, save_points
    cfg.hand.hand_model, cfg.hand.mano_path = hand_model, str(mano) if mano else None
    cfg.refine.iterations = refine_iterations
    if not refine_grid:
        cfg.refine.grid = cfg.refine.grid[:1]
    results = annotate(sequence, cfg, steps, out=out, depth_root=depth_root)
    if as_json:
        _print_json(results)
        return
    for step, summary in results.items():
        short = {k: v for k, v in summary.items() if k not in ("grid", "skipped", "empty")}
        typer.echo(f"{step}: " + ", ".join(f"{k}={v}" for k, v in short.items()))


@app.command("methods")
@_friendly
def methods_cmd(name: Optional[str] = typer.Argument(None, help="One method (or <method>-<preset>); default: all."),
                brief: bool = typer.Option(False, help="Names and presets only, without the settings."),
                as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """List the stage-1 and stage-2 methods, their presets and their settings with defaults and help."""
    from showme.methods import describe_methods, format_methods

    listed = describe_methods(name)
    if as_json:
        _print_json({"methods": listed})
    else:
        typer.echo(format_methods(listed, settings=not brief))


@app.command("render-masks")
@_friendly
def render_masks_cmd(sequence: Path = typer.Argument(..., help="A sequence folder with GT poses and meshes."),
                     overwrite: bool = typer.Option(False, help="Replace existing masks.")):
    """Render label masks (hand / object) from the registered GT meshes (the release has none)."""
    from showme.data.masks import render_gt_masks

    written = render_gt_masks(sequence, overwrite=overwrite)
    typer.echo(f"wrote {len(written)} mask(s) into {Path(sequence) / 'masks'}")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
