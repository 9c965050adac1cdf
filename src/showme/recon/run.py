"""Running a stage-2 method on a sequence: ``showme reconstruct``.

Writes the mesh (PLY, frame and units of the poses), its settings beside it
(``<mesh stem>.json``: method, settings, poses file, mask source, views used,
timing, method info) and, for methods that refine the cameras, the refined
poses (``<mesh stem>.poses.json``). Every file is written atomically (:mod:`showme.outputs`) and the
settings file last, with the mesh's size and digest: a mesh is reused when its settings match and the
file on disk is the one recorded (a partial or changed file is computed again, with a warning).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from showme.data.poses_file import PosesFile, read_poses, write_poses
from showme.data.sequence import Sequence, open_sequence
from showme.errors import ShowmeError
from showme.log import logger
from showme.outputs import atomic_output, check_writable, file_record, matches_record, write_json
from showme.recon.base import ReconResult, get_method
from showme.recon.views import load_views
from showme.reuse import same_settings


def default_output(seq: Sequence, method: str, poses_method: str) -> Path:
    return Path("estimates") / seq.seq_id / f"recon_{method}_{poses_method}.ply"


def settings_path(mesh_path: Path) -> Path:
    return mesh_path.with_suffix(".json")


def refined_poses_path(mesh_path: Path) -> Path:
    return mesh_path.with_name(mesh_path.stem + ".poses.json")


def reconstruct(sequence: str | Path | Sequence, poses: str | Path | PosesFile, method: str,
                out: str | Path | None = None, conf: dict | None = None, masks: str = "auto",
                max_views: int | None = None, force: bool = False,
                preset: str | None = None) -> tuple[ReconResult | None, Path]:
    """Reconstruct ``sequence`` from ``poses`` with ``method``; returns the result (``None`` when reused) and the mesh path.

    ``poses``: a poses file, a :class:`PosesFile`, or ``"gt"`` for the sequence's GT poses (oracle runs);
    ``method``: a method or ``<method>-<preset>`` name (or ``preset`` named apart).
    """
    seq = sequence if isinstance(sequence, Sequence) else open_sequence(sequence)
    poses_path = None
    if isinstance(poses, str) and poses == "gt":
        poses = seq.gt_poses_file()
        if poses.num_estimated == 0:
            from showme.data import layout as L

            raise ShowmeError("the sequence has no GT poses (icp_res/<frame>/f_trans.txt)", seq.path / L.POSES_DIR,
                              "pass --poses POSES_FILE from `showme poses`, or add the icp_res/ folder")
    elif not isinstance(poses, PosesFile):
        poses_path = Path(poses)
        poses = read_poses(poses_path, expected_sequence=seq.seq_id)
    m = get_method(method, conf, preset)
    out = Path(out) if out is not None else default_output(seq, m.label, poses.method or "poses")
    if out.suffix.lower() not in (".ply", ".obj", ".glb"):
        raise ShowmeError("the mesh must be written as .ply, .obj or .glb", out, "give --out a file name like mesh.ply")
    settings = {"method": m.name, "conf": m.conf.to_dict(), "poses_method": poses.method,
                "poses_settings": poses.settings, "masks": masks, "max_views": max_views}
    sp = settings_path(out)
    check_writable(out.parent)
    seq.check_sizes()  # frames, masks and intrinsics agree, before any work
    if out.is_file() and sp.is_file() and not force:
        try:
            old = json.loads(sp.read_text())
            if same_settings(old.get("settings"), settings) and matches_record(out, old.get("mesh_file")) and \
                    (old.get("refined_poses") is None or Path(old["refined_poses"]).is_file()):
                logger.info("%s: reusing %s (same settings)", seq.seq_id, out)
                return None, out
        except (json.JSONDecodeError, UnicodeDecodeError):
            pass
    t0 = time.time()
    views = load_views(seq, poses, masks=masks, with_rgb=m.needs_rgb, max_views=max_views)
    t_load = time.time() - t0
    result = m.reconstruct(views, out.parent)
    seconds = time.time() - t0
    if len(result.mesh.faces) == 0:
        raise ShowmeError(f"method '{m.name}' produced an empty mesh", out,
                          "check the poses and masks (`showme evaluate poses`), or lower --alpha for vh")
    with atomic_output(out) as tmp:
        result.mesh.export(str(tmp))
    record = {"format": "showme.recon", "version": 1, "sequence": seq.seq_id, "settings": settings,
              "poses_file": None if poses_path is None else str(poses_path),
              "mask_source": views.mask_source, "views": len(views),
              "skipped_no_pose": len(views.skipped_no_pose), "skipped_empty_mask": len(views.skipped_empty_mask),
              "faces": int(len(result.mesh.faces)), "seconds": round(seconds, 2), "preset": m.preset,
              "seconds_loading": round(t_load, 2), "interrupted": result.interrupted, "info": result.info}
    if result.refined_poses is not None:
        refined = PosesFile(seq.seq_id, f"{poses.method}+{m.name}", dict(result.refined_poses),
                            poses.metric_scale, {"refined_by": m.name, "input": poses.settings},
                            {"input_method": poses.method})
        write_poses(refined_poses_path(out), refined)
        record["refined_poses"] = str(refined_poses_path(out))
    # the record that marks the mesh reusable: written last, with the mesh's size and digest
    record["mesh_file"] = file_record(out)
    write_json(sp, record, default=str)
    logger.info("%s: %s mesh with %d faces -> %s (%.1f s)", seq.seq_id, m.name, len(result.mesh.faces), out, seconds)
    return result, out

