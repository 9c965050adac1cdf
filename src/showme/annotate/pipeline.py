"""``showme annotate``: the four annotation steps in order, each also runnable alone, with files as the
interface between them.

Outputs go into the annotation root (the sequence itself by default, or ``--out DIR``) in the
release layout:

- ``seg/<fid>.png`` (+ ``seg/points/<fid>.npz``): step 1;
- ``icp_res/<fid>/f_trans.txt``: the latest poses (step 2, then replaced by step 3), and
  ``annotation/track.json`` / ``annotation/refine.json``: the same as poses files with per-frame
  statistics;
- ``gt_mesh/mano_mesh/mano.obj`` and ``annotation/hand_fit.json``: step 4;
- ``annotation/<step>.settings.json``: each step's settings.

The release's own files (``icp_res/``, ``gt_mesh/mano_mesh/mano.obj``) are never replaced unless
``overwrite``; files an earlier ``showme annotate`` wrote (listed in ``annotation/written.json``) are.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from showme.annotate.hand_fit import HandFitConfig
from showme.annotate.refine import RefineConfig
from showme.annotate.track import TrackConfig
from showme.data import layout as L
from showme.data.poses_file import PosesFile, read_poses, write_poses
from showme.data.sequence import Sequence, open_sequence, read_pose_matrix
from showme.errors import ShowmeError
from showme.geometry.transforms import invert
from showme.log import logger
from showme.masks.depth import SegmentConfig
from showme.outputs import write_json

STEPS = ("segment", "track", "refine", "register-hand")
ANNOTATION_DIR = "annotation"


@dataclass
class AnnotateConfig:
    """Everything ``showme annotate`` needs besides the sequence; saved beside each step's output."""

    scan: str | None = None
    object_mesh: str | None = None
    init: str | None = None
    keypoints: str | None = None
    overwrite: bool = False
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    track: TrackConfig = field(default_factory=TrackConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    hand: HandFitConfig = field(default_factory=HandFitConfig)


class AnnotationRoot:
    """Where the outputs of one sequence's annotation go, and what may be written there."""

    def __init__(self, seq: Sequence, out: str | Path | None, overwrite: bool):
        self.seq = seq
        self.path = Path(out) if out is not None else seq.path
        self.overwrite = overwrite
        self.dir = self.path / ANNOTATION_DIR
        self.dir.mkdir(parents=True, exist_ok=True)
        self._written_p = self.dir / "written.json"
        self.written = set(json.loads(self._written_p.read_text())) if self._written_p.is_file() else set()

    def claim(self, rel: str) -> Path:
        """The path ``rel`` under the root, after checking that it is ours to write."""
        p = self.path / rel
        if p.exists() and rel not in self.written and not self.overwrite:
            raise ShowmeError(f"{rel} exists and was not written by showme annotate", p,
                              "give --out DIR to annotate into another folder, or --overwrite to replace it")
        self.written.add(rel)
        write_json(self._written_p, sorted(self.written), indent=0)
        return p

    def save_settings(self, step: str, settings: dict, summary: dict) -> None:
        write_json(self.dir / f"{step}.settings.json", {"settings": settings, "summary": summary}, default=str)

    def write_poses(self, step: str, poses: dict, info: dict) -> Path:
        """``annotation/<step>.json`` and the release's ``icp_res/`` from ``cam_from_obj`` per frame."""
        pf = PosesFile(self.seq.seq_id, f"annotate-{step}", poses, True, info)
        write_poses(self.dir / f"{step}.json", pf)
        from showme.data.writer import SequenceWriter

        self.claim(L.POSES_DIR)
        writer = SequenceWriter(self.path)
        for fid, P in poses.items():
            if P is not None:
                writer.write_pose(fid, P)
            elif L.pose_path(self.path, fid).is_file():  # an earlier step's pose of a frame now skipped
                L.pose_path(self.path, fid).unlink()
        return self.dir / f"{step}.json"

    def latest_poses(self) -> dict:
        """The poses of the last pose step run here (refine, else track)."""
        for step in ("refine", "track"):
            p = self.dir / f"{step}.json"
            if p.is_file():
                return read_poses(p, expected_sequence=self.seq.seq_id).poses
        raise ShowmeError("no tracked poses in this annotation", self.dir,
                          "run `showme annotate track` first (or the whole pipeline)")


def _scan_mesh(seq: Sequence, scan: str | None):
    from showme.data.meshes import load_geometry

    g = load_geometry(scan, allow_cloud=False) if scan else None
    if g is None:
        if not seq.has_mesh("ho"):
            raise ShowmeError("no scan given and the sequence has no gt_mesh/ho/homesh.obj", seq.path,
                              "give --scan MESH (the 3D scan of the grasp)")
        g = seq.ho_mesh()
        if not g.is_mesh:
            raise ShowmeError("the scan must be a triangle mesh", seq.mesh_path("ho"), "give --scan MESH")
    return g.mesh


def _init_pose(path: str | None) -> np.ndarray | None:
    """``cam_from_obj`` of ``--init``: a release ``f_trans.txt`` (obj_from_cam) or a poses file (its first pose)."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix == ".json":
        pf = read_poses(p)
        first = next((P for P in pf.poses.values() if P is not None), None)
        if first is None:
            raise ShowmeError("the poses file has no pose", p, "give a file with the first frame's pose")
        return first
    return invert(read_pose_matrix(p))


def run_segment(seq: Sequence, root: AnnotationRoot, cfg: AnnotateConfig) -> dict:
    from showme.annotate.segment import segment_sequence
    from showme.masks.depth import SEG_DIR

    root.claim(SEG_DIR)
    t0 = time.time()
    res = segment_sequence(seq, root.path, cfg.segment)
    summary = {"frames": len(res.frames), "empty": res.empty, "sleeve_rgb": res.sleeve_rgb,
               "seconds": round(time.time() - t0, 1)}
    root.save_settings("segment", asdict(cfg.segment), summary)
    return summary


def run_track(seq: Sequence, root: AnnotationRoot, cfg: AnnotateConfig) -> dict:
    from showme.geometry.clouds import ScanModel
    from showme.annotate.segment import frame_points
    from showme.masks.depth import SEG_DIR
    from showme.annotate.track import track_sequence

    if not (root.path / SEG_DIR).is_dir():
        raise ShowmeError("no segmentation in this annotation", root.path / SEG_DIR,
                          "run `showme annotate segment` first (or the whole pipeline)")
    t0 = time.time()
    model = ScanModel.from_mesh(_scan_mesh(seq, cfg.scan), cfg.track.scan_samples, cfg.track.seed)
    res = track_sequence(model, lambda f: frame_points(seq, root.path, f), seq.frame_ids, cfg.track,
                         _init_pose(cfg.init))
    if not any(P is not None for P in res.poses.values()):
        raise ShowmeError("the scan could not be fitted to any frame", root.path / SEG_DIR,
                          "check the scan (metres, the same grasp) or give --init with the first frame's pose")
    summary = {"posed": sum(P is not None for P in res.poses.values()), "frames": len(res.poses),
               "skipped": res.skipped, "seconds": round(time.time() - t0, 1)}
    root.write_poses("track", res.poses, {"stats": res.stats, "skipped": res.skipped})
    root.save_settings("track", asdict(cfg.track), summary)
    return summary


def run_refine(seq: Sequence, root: AnnotationRoot, cfg: AnnotateConfig) -> dict:
    from showme.annotate.refine import refine_poses
    from showme.masks.depth import read_segmentation
    from showme.annotate.voxel_scan import voxelize_scan

    track_p = root.dir / "track.json"
    if not track_p.is_file():
        raise ShowmeError("no tracked poses in this annotation", track_p, "run `showme annotate track` first")
    poses = read_poses(track_p, expected_sequence=seq.seq_id).poses
    mesh = _scan_mesh(seq, cfg.scan)
    vox = voxelize_scan(mesh, cfg.refine.resolution, seed=cfg.refine.seed)

    def masks(fid):
        m = read_segmentation(root.path, fid)
        if m is None and seq.has_masks:
            lab = seq.mask(fid)
            m = None if lab is None else np.isin(lab, (L.LABEL_HAND, L.LABEL_OBJECT))
        return m

    res = refine_poses(mesh, vox, seq.frame_ids, poses, seq.rgb, masks, lambda f: seq.intrinsics(f).K, cfg.refine)
    summary = {"chosen_lambda_smooth_wd": res.chosen, "grid": res.grid_losses, "kept_icp": len(res.kept_input),
               "frames": len(seq.frame_ids), "seconds": round(res.seconds, 1)}
    root.write_poses("refine", res.poses, {"frame_loss": res.frame_loss, "kept_input": res.kept_input,
                                           "chosen": res.chosen})
    root.save_settings("refine", asdict(cfg.refine), summary)
    return summary


def read_keypoints_file(path: str | Path) -> np.ndarray:
    """``21x3`` keypoints (metres, scan frame) from JSON: a list, or ``{"keypoints": [...]}``."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
        kp = np.asarray(data["keypoints"] if isinstance(data, dict) else data, dtype=np.float64)
    except FileNotFoundError:
        raise ShowmeError("keypoints file not found", p, "give a JSON file with 21 [x, y, z] points (m)") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError):
        raise ShowmeError("keypoints file must hold 21 [x, y, z] points", p,
                          'write {"keypoints": [[x, y, z], ...]} in metres, scan frame') from None
    if kp.shape != (21, 3) or not np.isfinite(kp).all():
        raise ShowmeError(f"keypoints file holds shape {kp.shape}, expected 21x3", p,
                          "give the 21 keypoints in the usual order (wrist, then thumb to little finger)")
    return kp


def detected_keypoints(seq: Sequence, root_path: Path, poses: dict, frames: int = 30,
                       behind_m: float = 0.008) -> np.ndarray:
    """The hand's 21 keypoints in the scan frame from the detector: on up to ``frames`` frames spread
    over the sequence, each 2-D keypoint lifted with the depth there (plus ``behind_m``: a joint lies
    under the skin), moved into the scan frame with the frame's pose; the per-joint median over frames."""
    from showme.masks.depth import read_segmentation
    from showme.geometry.camera import backproject
    from showme.geometry.transforms import transform_points
    from showme.poses.detector import HandDetector, mask_roi

    have = [f for f in seq.frame_ids if poses.get(f) is not None]
    pick = [have[int(i)] for i in np.linspace(0, len(have) - 1, min(frames, len(have)))] if have else []
    samples = []
    with HandDetector(video=False) as det:
        for fid in pick:
            m = read_segmentation(root_path, fid)
            d = det.detect(seq.rgb(fid), roi=mask_roi(m) if m is not None else None, crop_size=256)
            depth = seq.depth(fid)
            if d is None or depth is None:
                continue
            px = np.round(d.keypoints_px).astype(int)
            h, w = depth.shape
            ok = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
            z = np.full(21, np.nan)
            z[ok] = depth[px[ok, 1], px[ok, 0]]
            z[~(z > 0)] = np.nan
            X = backproject(seq.intrinsics(fid).K, d.keypoints_px, z + behind_m)
            samples.append(transform_points(invert(poses[fid]), X))
    if len(samples) < 3:
        raise ShowmeError(f"the hand detector found the hand in {len(samples)} of {len(pick)} frames",
                          seq.path / L.RGB_DIR, "give the keypoints with --keypoints FILE (21 points, scan frame)")
    kp = np.nanmedian(np.stack(samples), axis=0)
    if not np.isfinite(kp).all():
        raise ShowmeError("some hand keypoints have no depth in any frame", seq.path,
                          "give the keypoints with --keypoints FILE (21 points, scan frame)")
    return kp


def run_register_hand(seq: Sequence, root: AnnotationRoot, cfg: AnnotateConfig) -> dict:
    from showme.annotate.hand_fit import register_hand
    from showme.data.meshes import load_geometry
    from showme.data.writer import export_obj

    mesh = _scan_mesh(seq, cfg.scan)
    if cfg.object_mesh:
        obj = load_geometry(cfg.object_mesh, allow_cloud=False).mesh
    elif seq.has_mesh("obj"):
        obj = seq.obj_mesh().mesh
    else:
        obj = None
        logger.warning("%s: no object mesh: every scan point is compared with the hand", seq.seq_id)
    if cfg.keypoints:
        kp, source = read_keypoints_file(cfg.keypoints), "file"
    else:
        kp, source = detected_keypoints(seq, root.path, root.latest_poses()), "detector"
    fit = register_hand(mesh, obj, kp, cfg.hand)
    import trimesh

    out_p = root.claim("/".join(L.HAND_MESH))
    out_p.parent.mkdir(parents=True, exist_ok=True)
    export_obj(trimesh.Trimesh(fit.vertices, fit.faces, process=False), out_p, "material_hand")
    summary = {"keypoints_from": source, "keypoint_rmse_mm": round(fit.keypoint_rmse_m * 1e3, 2),
               "surface_objective": fit.surface_loss, "seconds": round(fit.seconds, 1), "mesh": str(out_p)}
    write_json(root.dir / "hand_fit.json", {**fit.params, "keypoints_init": kp.tolist(),
                                            "keypoints_fitted": fit.keypoints.tolist(), **summary})
    root.save_settings("register-hand", asdict(cfg.hand), summary)
    return summary


RUNNERS = {"segment": run_segment, "track": run_track, "refine": run_refine, "register-hand": run_register_hand}


def annotate(sequence: str | Path, cfg: AnnotateConfig | None = None, steps: list[str] | None = None,
             out: str | Path | None = None, depth_root: str | Path | None = None) -> dict:
    """Run ``steps`` (default: all four, in order) on one sequence; returns each step's summary.

    A step that fails raises ShowmeError; the steps before it have written their outputs."""
    cfg = cfg or AnnotateConfig()
    steps = list(steps or STEPS)
    for s in steps:
        if s not in RUNNERS:
            raise ShowmeError(f"unknown annotation step '{s}'", None, f"use one of {', '.join(STEPS)}")
    seq = open_sequence(sequence, depth_root)
    root = AnnotationRoot(seq, out, cfg.overwrite)
    results = {}
    for s in STEPS:
        if s in steps:
            logger.info("%s: annotate %s", seq.seq_id, s)
            results[s] = RUNNERS[s](seq, root, cfg)
    return results
