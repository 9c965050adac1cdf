"""Running one cell in a worker process: the stage, its evaluation, and the outcome as plain data.

:func:`run_cell` never raises: a cell whose method fails returns ``status: failed`` with a one-line
error (the traceback of an unexpected exception goes to ``RUN_DIR/logs/``), so one bad sequence
never stops a run. It writes only into the run's cache (poses files, meshes) and returns the
metrics; the runner alone writes the results database.
"""

from __future__ import annotations

import os
import time
import traceback
from pathlib import Path


def _reset_peak_memory() -> None:
    try:  # Linux: writing 5 to clear_refs resets the peak resident set size (VmHWM)
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def _peak_memory_mb() -> float | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    try:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    except (ImportError, OSError):  # pragma: no cover - not Linux
        return None


def run_cell(payload: dict) -> dict:
    """Run the cell described by ``payload`` (``Cell.to_json()`` plus ``run_dir``, ``config`` and, for a
    ``recon`` cell, ``poses_output``: the poses file of its ``poses`` cell). Returns the outcome:
    ``status`` (``ok`` | ``failed``), ``error``, ``metrics``, ``outputs``, ``wall_s``, ``peak_mem_mb``,
    ``started_at``."""
    from showme.errors import ShowmeError

    _reset_peak_memory()
    t0 = time.time()
    outcome: dict = {"status": "ok", "error": None, "metrics": {}, "outputs": {}, "started_at": t0}
    try:
        threads = int(payload.get("threads") or 0)
        if threads > 0:
            import torch

            torch.set_num_threads(threads)
        if payload["kind"] == "poses":
            outcome["metrics"], outcome["outputs"] = _poses_cell(payload)
        elif payload["kind"] == "recon":
            outcome["metrics"], outcome["outputs"] = _recon_cell(payload)
        elif payload["kind"] == "noop":  # the runner's own overhead (benchmarks/bench_runner.py)
            outcome["metrics"] = {"value": payload["settings"].get("value")}
        else:
            raise ValueError(f"unknown cell kind {payload['kind']!r}")
    except ShowmeError as e:
        outcome.update(status="failed", error=e.one_line())
    except Exception as e:  # noqa: BLE001 - a failing method must not stop the run
        outcome.update(status="failed", error=f"{type(e).__name__}: {' '.join(str(e).split())}")
        log = Path(payload["run_dir"]) / "logs" / (payload["cell_id"].replace("/", "__") + ".txt")
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text(traceback.format_exc())
        outcome["outputs"] = {"traceback": str(log)}
    if outcome["status"] == "failed" and payload["kind"] == "recon":
        from showme.evaluate.recon import ReconEvalConfig, failed_result

        outcome["metrics"] = failed_result(outcome["error"], ReconEvalConfig())
    outcome["wall_s"] = time.time() - t0
    outcome["peak_mem_mb"] = _peak_memory_mb()
    outcome["worker_pid"] = os.getpid()
    return outcome


def _poses_cell(p: dict) -> tuple[dict, dict]:
    from showme.data.joints_file import read_joints
    from showme.data.sequence import open_sequence
    from showme.evaluate.hand import evaluate_hand
    from showme.evaluate.rigid import evaluate_rigid
    from showme.poses.run import estimate_poses

    seq = open_sequence(p["seq_dir"])
    out = Path(p["output"])
    pf, path = estimate_poses(seq, p["poses_method"], out=out, conf=p["settings"]["conf"])
    gt = seq.gt_poses()
    metrics = evaluate_rigid(pf.poses, gt, metric_scale=pf.metric_scale, max_pairs=p["settings"]["max_pairs"])
    metrics["seconds"] = pf.info.get("seconds")
    metrics["method_info"] = {k: v for k, v in pf.info.items() if isinstance(v, (int, float, str, bool))}
    outputs = {"poses": str(path)}
    joints = path.with_name(path.stem + ".joints.json")
    if joints.is_file():
        outputs["joints"] = str(joints)
        gt_joints = seq.gt_joints()
        if gt_joints:
            h = evaluate_hand(read_joints(joints, expected_sequence=seq.seq_id).joints, gt_joints)
            h.pop("per_frame_mpjpe_mm", None)
            metrics["hand"] = h
    return metrics, outputs


def _recon_cell(p: dict) -> tuple[dict, dict]:
    import json

    import numpy as np

    from showme.data.poses_file import read_poses
    from showme.data.sequence import open_sequence
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction
    from showme.evaluate.rigid import evaluate_rigid
    from showme.recon.run import reconstruct, refined_poses_path, settings_path

    s = p["settings"]
    seq = open_sequence(p["seq_dir"])
    poses = read_poses(p["poses_output"], expected_sequence=seq.seq_id)
    out = Path(p["output"])
    reconstruct(seq, poses, p["recon_method"], out=out, conf=s["conf"], masks=s["masks"])
    record = json.loads(settings_path(out).read_text())
    gt = seq.gt_poses()
    # the mesh is in the units of its poses: metres, or SfM's arbitrary units that the alignment scales
    cfg = ReconEvalConfig(samples=s["eval_samples"], seed=s["eval_seed"], align=s["align"],
                          pred_units="m" if poses.metric_scale else "none")
    refined = refined_poses_path(out)
    # the input poses against GT: their alignment places the mesh, and they are the "before" of a refinement
    before = (evaluate_rigid(poses.poses, gt, metric_scale=poses.metric_scale)
              if s["align"] != "none" or refined.is_file() else None)
    transform = None if s["align"] == "none" else np.asarray(before["alignment"]["matrix"])
    metrics = evaluate_reconstruction(out, seq.ho_mesh(), cfg, transform=transform)
    metrics["recon_seconds"] = record.get("seconds")
    metrics["views"] = record.get("views")
    metrics["mask_source"] = record.get("mask_source")
    metrics["interrupted"] = record.get("interrupted")
    outputs = {"mesh": str(out), "settings": str(settings_path(out)), "poses": p["poses_output"]}
    if refined.is_file():
        rp = read_poses(refined, expected_sequence=seq.seq_id)
        after = evaluate_rigid(rp.poses, gt, metric_scale=rp.metric_scale)
        metrics["pose_refinement"] = {"rot_err_deg_before": before["rot_err_deg"],
                                      "rot_err_deg_after": after["rot_err_deg"],
                                      "trans_err_m_before": before["trans_err_m"],
                                      "trans_err_m_after": after["trans_err_m"]}
        outputs["refined_poses"] = str(refined)
    if s.get("decompose"):
        metrics["decompose"], folder = _decompose(seq, out, refined if refined.is_file() else Path(p["poses_output"]),
                                                  s["decompose"], metrics.get("alignment", {}).get("matrix"),
                                                  s["align"] == "none")
        outputs["decompose"] = str(folder)
    return metrics, outputs


def _decompose(seq, mesh: Path, poses_path: Path, conf: dict, alignment, same_frame: bool) -> tuple[dict, Path]:
    """The mesh decomposed into ``<mesh>_decompose/`` and scored against the GT (moved by the mesh's own
    alignment to the GT scan unless it is already in that frame); a failure is the score's ``error``, the
    reconstruction's scores stand."""
    import time

    import numpy as np

    from showme.decompose import DecomposeSettings, decompose
    from showme.errors import ShowmeError
    from showme.evaluate.decompose import evaluate_decomposition

    folder = mesh.with_name(mesh.stem + "_decompose")
    t0 = time.time()
    try:
        rec = decompose(seq, mesh, poses_path, folder, DecomposeSettings.from_dict(conf), work_dir=folder / "work")
        res = evaluate_decomposition(seq, folder, None if same_frame or alignment is None else np.asarray(alignment))
    except ShowmeError as e:
        return {"error": e.one_line()}, folder
    res["seconds"] = round(time.time() - t0, 2)
    res["watertight"] = rec["object"]["watertight"]
    return res, folder
