"""Scores of a decomposition (``showme decompose``'s folder) against the sequence's ground truth.

- **object**: Acc. / Comp. / F-score of ``object.ply`` against the GT object scan
  (``gt_mesh/obj_mesh/objmesh.obj`` placed by ``registration.json``; predictions cropped to the
  hand-object scan's box, so a hand left on the object counts against it), after the same alignment as the
  fused mesh (``transform``: the fused mesh's alignment to the GT hand-object scan; identity for GT
  poses), beside the fused mesh itself scored against the same GT object (the baseline: a fused mesh
  taken for the object) and the labelled object part before its hole is filled;
- **labels**: the IoU of the vertices labelled object with those nearer to the GT object than to the
  GT hand, over the fused vertices within ``label_tol_m`` of either (the others are the
  reconstruction's errors or the arm, neither hand nor object; their share is reported);
- **hand**: the mean vertex error of ``hand.obj`` against the GT hand (``gt_mesh/mano_mesh/mano.obj``)
  when both have the same vertices (the same model), else the mean symmetric surface distance; MPJPE of
  the 21 fitted keypoints against the GT joints moved into the object frame by the GT poses; both
  beside the keypoints triangulated from the detector alone (no surface term);
- **contacts**: per finger, in contact or not against the synthetic truth (``meta.json``
  ``grasp.fingers_in_contact``): true / false positives and negatives.

Distances in mm, ratios and F-scores in percent.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from showme.data.sequence import Sequence
from showme.errors import ShowmeError

FINGERS = ("thumb", "index", "middle", "ring", "little")


def _score(mesh, gt, crop_bounds: np.ndarray) -> dict:
    from showme.evaluate.recon import ReconEvalConfig, evaluate_reconstruction

    return evaluate_reconstruction(mesh, gt, ReconEvalConfig(align="none", pred_units="m", samples=100_000),
                                   crop_bounds=crop_bounds)


def _brief(r: dict) -> dict:
    keys = ("reconstructed", "acc_cm", "comp_cm", "acc_ratio_5mm", "comp_ratio_5mm", "fscore_5mm", "fscore_2mm")
    return {k: r.get(k) for k in keys}


def gt_object_frame_joints(seq: Sequence) -> np.ndarray | None:
    """The GT 21 keypoints in the object (scan) frame (``21x3``, m): each frame's camera-frame joints moved
    by its GT pose, the median over frames (the grasp is rigid)."""
    from showme.geometry.transforms import transform_points

    gt = seq.gt_poses()
    out = []
    for fid, J in seq.gt_joints().items():
        if fid in gt and gt[fid] is not None:
            out.append(transform_points(np.linalg.inv(gt[fid]), J))
    return np.median(np.stack(out), axis=0) if out else None


def contact_counts(pred: list[str], truth: list[str]) -> dict:
    """True / false positives and negatives of the fingers in contact."""
    p, t = set(pred), set(truth)
    return {"tp": len(p & t), "fp": len(p - t), "fn": len(t - p), "tn": len(set(FINGERS) - p - t)}


def evaluate_decomposition(seq: Sequence, folder: str | Path, transform: np.ndarray | None = None,
                           label_tol_m: float = 0.01) -> dict:
    """Scores of the decomposition in ``folder`` (module docstring). ``transform`` ``4x4`` Sim(3) from the
    fused mesh's frame (its poses', in their units) to the GT scan frame, as ``evaluate recon --align
    icp`` gives it (``None``: they are the same, as with GT poses); the decomposition's own frame is the
    fused mesh's times its metric scale (``decompose.json``)."""
    import trimesh
    from scipy.spatial import cKDTree

    from showme.data.meshes import geometry_from_arrays
    from showme.geometry.sampling import sample_triangles
    from showme.geometry.transforms import transform_points

    folder = Path(folder)
    rec_path = folder / "decompose.json"
    if not rec_path.is_file():
        raise ShowmeError("no decompose.json in the folder", folder, "give the --out folder of `showme decompose`")
    record = json.loads(rec_path.read_text())
    OUTPUTS = record["outputs"]  # the names of the files, by what they hold
    if not seq.has_mesh("obj") or not seq.has_mesh("hand"):
        raise ShowmeError("the sequence has no GT object or hand mesh", seq.path / "gt_mesh",
                          "evaluate against a sequence with gt_mesh/obj_mesh/objmesh.obj and gt_mesh/mano_mesh/mano.obj")
    scale = float(record.get("scale_m_per_unit", 1.0))
    S = np.diag([scale, scale, scale, 1.0])  # the fused mesh's frame -> the decomposition's (metric) frame
    fused_to_gt = np.eye(4) if transform is None else np.asarray(transform, float)
    M = fused_to_gt @ np.linalg.inv(S)  # the decomposition's frame -> the GT scan
    gt_obj = seq.obj_mesh(in_scan_frame=True)
    gt_hand = seq.hand_mesh()

    def load(name):
        m = trimesh.load(folder / OUTPUTS[name], force="mesh", process=False)
        return geometry_from_arrays(transform_points(M, np.asarray(m.vertices)), np.asarray(m.faces), units="m")

    fused_raw = trimesh.load(record["mesh"], force="mesh", process=False)
    fused = geometry_from_arrays(transform_points(fused_to_gt, np.asarray(fused_raw.vertices)),
                                 np.asarray(fused_raw.faces), units="m")
    box = seq.ho_mesh().bounds  # predictions are cropped to the hand-object scan's box, not the object's
    out = {"sequence": seq.seq_id, "object": _brief(_score(load("object"), gt_obj, box)),
           "object_part": _brief(_score(load("object_part"), gt_obj, box)),
           "fused_as_object": _brief(_score(fused, gt_obj, box))}

    # labels against the GT: a fused vertex is the object's when the GT object explains it
    labelled = trimesh.load(folder / OUTPUTS["labels"], force="mesh", process=False)
    is_hand = np.asarray(labelled.visual.vertex_colors)[:, 0] > 200
    Vf = np.asarray(fused.vertices)
    go, _ = sample_triangles(gt_obj.vertices, gt_obj.faces, 200_000, seed=0)
    gh, _ = sample_triangles(gt_hand.vertices, gt_hand.faces, 100_000, seed=1)
    d_obj, _ = cKDTree(go).query(Vf, workers=1)
    d_hand, _ = cKDTree(gh).query(Vf, workers=1)
    near = np.minimum(d_obj, d_hand) < label_tol_m
    true_obj = (d_obj <= d_hand)[near]
    pred_obj = ~is_hand[near]
    union = np.sum(true_obj | pred_obj)
    out["labels"] = {"object_iou": float(np.sum(true_obj & pred_obj) / union) if union else None,
                     "hand_precision": float(np.mean(~true_obj[~pred_obj])) if (~pred_obj).any() else None,
                     "vertices_scored": float(np.mean(near))}

    # the hand
    def hand_error(name):
        hand = load(name)
        hv, gv = np.asarray(hand.vertices), np.asarray(gt_hand.vertices)
        if len(hv) == len(gv):
            return float(np.linalg.norm(hv - gv, axis=1).mean() * 1e3), "vertex to vertex"
        hp, _ = sample_triangles(hv, np.asarray(hand.faces), 50_000, seed=2)
        a, _ = cKDTree(gh).query(hp, workers=1)
        b, _ = cKDTree(hp).query(gh, workers=1)
        return float((a.mean() + b.mean()) / 2 * 1e3), "symmetric surface distance"

    vert_mm, how = hand_error("hand_mesh")
    kp_only_mm, _ = hand_error("hand_keypoints_only")
    hand_json = json.loads((folder / OUTPUTS["hand"]).read_text())
    kp = transform_points(M, np.asarray(hand_json["keypoints_m"]))
    kp_det = transform_points(M, np.asarray(hand_json["keypoints_triangulated_m"]))
    gj = gt_object_frame_joints(seq)
    out["hand"] = {"mean_vertex_error_mm": vert_mm, "vertex_error_kind": how,
                   "keypoints_only_vertex_error_mm": kp_only_mm,
                   "mpjpe_mm": None if gj is None else float(np.linalg.norm(kp - gj, axis=1).mean() * 1e3),
                   "detector_mpjpe_mm": None if gj is None else float(np.linalg.norm(kp_det - gj, axis=1).mean() * 1e3)}

    truth = (seq.meta.get("grasp") or {}).get("fingers_in_contact")
    contacts = json.loads((folder / OUTPUTS["contacts"]).read_text())
    out["contacts"] = None if truth is None else {"predicted": contacts["fingers_in_contact"], "truth": truth,
                                                  **contact_counts(contacts["fingers_in_contact"], truth)}
    return out
