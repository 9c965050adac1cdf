"""A short human summary of a sequence or a dataset (``showme info``)."""

from __future__ import annotations

from pathlib import Path

from showme.data import layout as L
from showme.data.sequence import Sequence, open_dataset
from showme.errors import ShowmeError


def sequence_summary(seq: Sequence) -> dict:
    """Counts and properties of ``seq``, from file names and headers only (plus mesh files)."""
    out: dict = {
        "sequence": seq.seq_id,
        "path": str(seq.path),
        "frames": len(seq.frame_ids),
        "poses": len(seq.pose_ids),
        "frames_without_pose": len(seq.frames_without_pose),
        "poses_without_frame": len(seq.poses_without_frame),
        "first_frame": seq.frame_ids[0] if seq.frame_ids else None,
        "last_frame": seq.frame_ids[-1] if seq.frame_ids else None,
        "masks": len(L.list_frame_files(seq.path / L.MASKS_DIR, ".png")),
        "depth": str(seq.depth_dir) if seq.has_depth else None,
        "joints": len(L.list_frame_files(seq.path / L.JOINTS_DIR, ".json")),
        "meta": {k: seq.meta[k] for k in ("object", "size_class", "texture_class", "grasp_type") if k in seq.meta}
        if _safe(lambda: seq.meta) else {},
    }
    try:
        intr = seq.intrinsics()
        out["intrinsics"] = {"source": seq.intrinsics_source, "per_frame": seq.has_per_frame_intrinsics,
                             "fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
                             "width": intr.width, "height": intr.height}
    except ShowmeError as e:
        out["intrinsics"] = {"error": e.one_line()}
    meshes = {}
    for which in ("ho", "obj", "hand"):
        p = seq.mesh_path(which)
        if not p.is_file():
            meshes[which] = None
            continue
        try:
            from showme.data.meshes import load_geometry

            g = load_geometry(p, allow_cloud=True)
            meshes[which] = {"file": str(p.relative_to(seq.path)), "units": g.units,
                             "kind": "mesh" if g.is_mesh else "point cloud", "vertices": len(g.vertices),
                             "faces": 0 if g.faces is None else len(g.faces), "extent_m": round(g.extent, 4)}
        except ShowmeError as e:
            meshes[which] = {"error": e.one_line()}
    out["meshes"] = meshes
    out["missing"] = [name for name, present in (
        ("rgb frames", bool(seq.frame_ids)), ("poses", bool(seq.pose_ids)), ("hand-object scan", meshes["ho"] is not None),
        ("object scan", meshes["obj"] is not None), ("hand mesh", meshes["hand"] is not None),
        ("masks", out["masks"] > 0), ("depth", seq.has_depth), ("joints", out["joints"] > 0),
        ("intrinsics.json", (seq.path / L.INTRINSICS).is_file()), ("meta.json", (seq.path / L.META).is_file()),
    ) if not present]
    return out


def _safe(fn) -> bool:
    try:
        fn()
        return True
    except ShowmeError:
        return False


def dataset_summary(path: str | Path, depth_root: str | Path | None = None) -> dict:
    """Summaries of every sequence under ``path`` and their totals (``path`` a poses file:
    :func:`poses_file_summary`)."""
    if Path(path).is_file() and Path(path).suffix == ".json":
        return poses_file_summary(path)
    seqs = open_dataset(path, depth_root)
    per = [sequence_summary(s) for s in seqs]
    return {"path": str(path), "sequences": len(per), "frames": sum(s["frames"] for s in per),
            "poses": sum(s["poses"] for s in per), "per_sequence": per}


def features_label(info: dict) -> str:
    """The features an ``sfm`` run used, in words, from its poses file's ``info``: the backend, and
    ``+ point tracks`` when the optical-flow tracks were added."""
    return str(info.get("features")) + (" + point tracks" if info.get("point_tracks") else "")


def poses_file_summary(path: str | Path) -> dict:
    """What a poses file says of itself: its sequence, method, frames with a pose, scale, and for ``sfm``
    (or the ``sfm`` run inside ``hybrid``) the feature backend and mask source that ran."""
    from showme.data.poses_file import read_poses

    pf = read_poses(path)
    out = {"poses_file": str(path), "sequence": pf.sequence, "method": pf.method, "frames": len(pf.poses),
           "estimated": pf.num_estimated, "metric_scale": pf.metric_scale, "seconds": pf.info.get("seconds")}
    if "features" in pf.info:
        out["features"] = features_label(pf.info)
        out["mask_source"] = pf.info.get("mask_source")
        out["pairing"] = pf.info.get("pairing")
    elif pf.info.get("sfm_features"):  # hybrid: the features of the SfM run inside it
        out["features"] = pf.info["sfm_features"]
    merged = [m for m in (pf.info.get("merged_models") or []) if m.get("merged")] if "features" in pf.info else []
    if merged:  # sfm's later models placed into its largest one by their shared frames
        out["merged_models"] = (f"{len(merged)} later model(s) placed into the largest "
                                f"(+{sum(m.get('added', 0) for m in merged)} frames)")
    registered = pf.info.get("left_out_registered") if "features" in pf.info else None
    if registered and registered.get("tried"):  # sfm's left-out frames registered against its points
        out["left_out_registered"] = f"{registered['registered']} of {registered['tried']}"
    refined = pf.info.get("silhouette_refine") if "features" in pf.info else None
    if refined:  # sfm's refinement of its largest model against the masks
        if refined.get("kept"):
            passes = refined.get("passes")  # files before silhouette_passes have one pass and no count
            out["silhouette_refine"] = ((f"{passes} passes, " if passes and passes > 1 else "")
                                        + f"corrections {refined['median_correction_deg']:.1f}° median, "
                                        f"{refined['max_correction_deg']:.1f}° at most")
        else:
            out["silhouette_refine"] = "not applied: " + refined.get("skipped", "it did not lower the misfit")
    scale = pf.info.get("scale") if pf.metric_scale else None
    if isinstance(scale, dict) and scale.get("source"):  # hybrid: where its metric scale comes from
        out["scale_source"] = scale["source"]
        out["scale_rel_std"] = scale.get("rel_std")
    check = pf.info.get("silhouette_check")
    if check and "frames_checked" in check:  # hybrid's check of its SfM frames against the masks' hull
        models = check.get("models_dropped") or []
        left = check.get("frames_dropped", 0) + sum(m["frames"] for m in models)
        out["silhouette_check"] = (f"{left} of {check['frames_checked']} SfM frames left out"
                                   + (f" ({len(models)} model(s) whole)" if models else ""))
    return out


def format_poses_file_summary(s: dict) -> str:
    line = (f"{s['poses_file']}: sequence {s['sequence']}, method {s['method']}, {s['estimated']}/{s['frames']} "
            f"frames with a pose, {'metric' if s['metric_scale'] else 'unknown'} scale")
    if s.get("scale_source"):
        line += f" (from {s['scale_source']}" + (f", +-{100 * s['scale_rel_std']:.0f}% 1 sd" if s.get("scale_rel_std")
                                                 else "") + ")"
    if "features" in s:
        line += f", features {s['features']}"
    if s.get("mask_source"):
        line += f", masks {s['mask_source']}"
    if s.get("pairing"):
        line += f", pairing {s['pairing']}"
    if s.get("merged_models"):
        line += f", models merged: {s['merged_models']}"
    if s.get("left_out_registered"):
        line += f", left-out frames registered: {s['left_out_registered']}"
    if s.get("silhouette_refine"):
        line += f", silhouette refinement: {s['silhouette_refine']}"
    if s.get("silhouette_check"):
        line += f", silhouette check: {s['silhouette_check']}"
    return line


def format_summary(summary: dict) -> str:
    """Plain text for the terminal."""
    if "poses_file" in summary:
        return format_poses_file_summary(summary)
    lines = [f"{summary['path']}: {summary['sequences']} sequence(s), {summary['frames']} frames, "
             f"{summary['poses']} poses"]
    for s in summary["per_sequence"]:
        lines.append(f"  {s['sequence']}: {s['frames']} frames ({s['first_frame']}..{s['last_frame']}), "
                     f"{s['poses']} poses, {s['frames_without_pose']} frame(s) without pose")
        intr = s["intrinsics"]
        if "error" in intr:
            lines.append(f"    intrinsics: {intr['error']}")
        else:
            lines.append(f"    intrinsics: {intr['source']}{' (per frame)' if intr['per_frame'] else ''}, "
                         f"fx={intr['fx']:.2f} fy={intr['fy']:.2f} cx={intr['cx']:.2f} cy={intr['cy']:.2f}, "
                         f"{intr['width']}x{intr['height']}")
        for which, m in s["meshes"].items():
            if m is None:
                continue
            if "error" in m:
                lines.append(f"    {which} mesh: {m['error']}")
            else:
                lines.append(f"    {which} mesh: {m['file']} ({m['kind']}, {m['vertices']} vertices, "
                             f"{m['faces']} faces, file units {m['units']}, extent {m['extent_m']} m)")
        extras = [f"{s['masks']} masks"] if s["masks"] else []
        if s["depth"]:
            extras.append(f"depth in {s['depth']}")
        if s["joints"]:
            extras.append(f"{s['joints']} joint files")
        if s["meta"]:
            extras.append("meta: " + ", ".join(f"{k}={v}" for k, v in s["meta"].items()))
        if extras:
            lines.append("    " + "; ".join(extras))
        if s["missing"]:
            lines.append("    missing: " + ", ".join(s["missing"]))
    return "\n".join(lines)
