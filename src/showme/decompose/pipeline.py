"""``showme decompose``: one fused hand-object mesh and its poses in, the object, the hand and the grasp out.

Steps (each module's docstring has the details):

1. the detector's 2-D hand keypoints of every posed frame, triangulated through the poses, and the
   parametric hand (anny, or MANO from the user's file) fitted to them, then to the surface with the
   keypoints' reprojection over the frames (:mod:`showme.decompose.hand_fit`);
2. each vertex of the fused mesh labelled hand or object from the fitted hand, the sequence's label
   masks where it has them and the frame colours, smoothed by a graph cut (:mod:`showme.decompose.labels`);
3. the object's part closed into a watertight mesh (:mod:`showme.decompose.object_fill`), and the hand
   fitted once more with a penetration term against it;
4. the contacts of each finger and the palm (:mod:`showme.decompose.contacts`).

Poses without a metric scale (SfM's) are made metric first by the hand: the model's mean bone lengths
against the triangulated ones (``scale_from: hand``; a hand size is a 10-15% prior, not a measurement).

Outputs in ``out``: ``object.ply`` / ``object.glb`` (watertight, object frame, metres), ``object_part.ply``
(the labelled part, open), ``labels.ply`` (the fused mesh, hand vertices red, object grey),
``hand_keypoints_only.obj`` (the hand fitted to the triangulated keypoints alone), ``hand.obj`` and ``hand.json`` (the model's parameters, its placement ``obj_from_hand``, its 21
keypoints), ``contacts.json`` and ``decompose.json`` (settings, what each step found, seconds).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np

from showme.data.sequence import Sequence
from showme.errors import ShowmeError
from showme.log import logger
from showme.masks.source import MaskSettings
from showme.settings import setting

#: the files ``decompose`` writes, by what they hold
OUTPUTS = {"object": "object.ply", "object_glb": "object.glb", "object_part": "object_part.ply",
           "labels": "labels.ply", "hand_mesh": "hand.obj", "hand_keypoints_only": "hand_keypoints_only.obj", "hand": "hand.json", "contacts": "contacts.json",
           "record": "decompose.json"}


@dataclass(frozen=True)
class DecomposeSettings(MaskSettings):
    """What ``showme decompose`` does (``--set key=value``)."""

    owner: ClassVar[str] = "decompose"
    hand_model: Literal["anny", "mano"] = setting("anny", "the parametric hand (mano needs --mano PATH)")
    mano_path: str | None = setting(None, "MANO_RIGHT.pkl of the user's own MANO download")
    hand: Literal["right", "left"] = setting("right", "which hand holds the object")
    min_views: int = setting(8, "frames with a detection a keypoint needs to be triangulated")
    keypoint_iterations: int = setting(150, "L-BFGS iterations of the keypoint fit")
    surface_iterations: int = setting(90, "L-BFGS iterations of the surface fit")
    near_m: float = setting(0.012, "surface points within this distance of the keypoint fit make its data term, m")
    reproj_weight: float = setting(0.05, "weight of the 2-D keypoints' reprojection in the surface fit")
    penetration_weight: float = setting(10.0, "weight of the hand's penetration into the object part")
    hand_margin_m: float = setting(0.004, "vertices nearer the fitted hand than this are the hand's, m")
    unseen_hand_margin_m: float = setting(0.016, "the same for the vertices no view sees, where the sequence has "
                                                 "label masks (they decide the others), m")
    label_views: int = setting(24, "frames whose colours and masks vote on the labels")
    mask_weight: float = setting(1.5, "weight of the label masks' votes (where the sequence has them)")
    colour_weight: float = setting(0.7, "weight of the colour cue")
    smoothness: float = setting(1.0, "the graph cut's cost of an edge between a hand and an object vertex")
    poisson_depth: int = setting(8, "octree depth of the Poisson surface of the object")
    touch_mm: float = setting(4.0, "a hand region this close to the object is in contact, mm")
    seed: int = setting(0, "random seed of the samples")

    def check(self) -> None:
        if self.hand_model == "mano" and not self.mano_path:
            self.fail("mano_path", "the path of MANO_RIGHT.pkl with hand_model mano",
                      "give --mano PATH/MANO_RIGHT.pkl (licence-gated, not bundled), or use --hand-model anny")
        if self.min_views < 2:
            self.fail("min_views", "2 or more", "e.g. --set min_views=8")


def _load_mesh(path: Path):
    import trimesh

    if not path.is_file():
        raise ShowmeError("mesh file not found", path, "give the fused mesh of `showme reconstruct` (--mesh FILE)")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - trimesh raises many kinds on a broken file
        raise ShowmeError(f"cannot read the mesh ({type(e).__name__})", path, "give a PLY, OBJ or GLB mesh") from None
    if not len(getattr(mesh, "faces", [])):
        raise ShowmeError("the mesh has no faces", path, "give a triangle mesh, not a point cloud")
    if mesh.volume < 0:  # wound inwards (the marching cubes of showme before 2026-12-18): normals outwards
        mesh = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)[:, ::-1], process=False)
    return mesh


def frame_keypoints(seq: Sequence, poses: dict, conf: DecomposeSettings, work_dir: Path | None, scale: float = 1.0):
    """The detector's keypoints of the frames that have a pose (:class:`FrameKeypoints`), the poses'
    translations times ``scale``."""
    from showme.decompose.hand_fit import FrameKeypoints
    from showme.poses.hand import DetectionSettings, detect_sequence

    # the detector takes any hand (its own handedness labels are those of a mirrored view): the cache of
    # the pose methods' detections is shared
    dets = detect_sequence(seq, DetectionSettings.from_dict(conf.mask_settings()), work_dir)
    frames = [f for f in seq.frame_ids if poses.get(f) is not None and dets.get(f) is not None]
    uv = np.stack([dets[f]["px"] for f in frames]) if frames else np.zeros((0, 21, 2))
    T = np.stack([np.asarray(poses[f], float) for f in frames]) if frames else np.zeros((0, 4, 4))
    T[:, :3, 3] *= scale
    return FrameKeypoints(uv=uv, score=np.array([dets[f]["score"] for f in frames]),
                          K=np.stack([seq.intrinsics(f).K for f in frames]) if frames else np.zeros((0, 3, 3)),
                          poses=T), len([f for f in seq.frame_ids if poses.get(f) is not None])


#: the hand's bones as keypoint index pairs (wrist to each finger base, then along each finger)
BONES = [(0, 1), (1, 2), (2, 3), (3, 4)] + [(0, b) for b in (5, 9, 13, 17)] + \
    [(b + k, b + k + 1) for b in (5, 9, 13, 17) for k in range(3)]


def hand_scale(model, keypoints: np.ndarray) -> float:
    """Metres per unit of ``keypoints`` (``21x3``): the median ratio of the model's mean-shape bone
    lengths to theirs."""
    import torch

    with torch.no_grad():
        _, kp = model.forward(torch.zeros(model.pose_size, dtype=torch.float64),
                              torch.zeros(model.shape_size, dtype=torch.float64))
    kp = kp.numpy()
    ratios = [np.linalg.norm(kp[a] - kp[b]) / max(np.linalg.norm(keypoints[a] - keypoints[b]), 1e-12)
              for a, b in BONES]
    return float(np.median(ratios))


def _keypoint_fit(model, target: np.ndarray, conf: DecomposeSettings):
    """The keypoint fit of :func:`showme.annotate.hand_fit.fit_hand_keypoints`; a left hand is fitted as
    the mirror image of the targets and its placement mirrored back (the model's x flipped)."""
    import torch

    from showme.annotate.hand_fit import HandFitConfig, fit_hand_keypoints
    from showme.geometry.rotations import matrix_to_rotvec, rotvec_to_matrix

    left = conf.hand == "left"
    F = np.diag([-1.0, 1.0, 1.0])
    params, rmse = fit_hand_keypoints(model, target @ F.T if left else target,
                                      HandFitConfig(keypoint_iterations=conf.keypoint_iterations))
    if left:
        pose, shape, g, t = params
        R = F @ rotvec_to_matrix(g.detach().numpy()) @ F
        g = torch.as_tensor(matrix_to_rotvec(R), dtype=torch.float64).requires_grad_(True)
        t = torch.as_tensor(F @ t.detach().numpy(), dtype=torch.float64).requires_grad_(True)
        params = (pose, shape, g, t)
    return params, rmse


def decompose(seq: Sequence, mesh_path: str | Path, poses_path: str | Path, out: str | Path,
              conf: DecomposeSettings | None = None, work_dir: str | Path | None = None) -> dict:
    """Split the fused mesh ``mesh_path`` of ``seq`` (object frame of the poses file ``poses_path``) into
    the object, the hand and their contacts, written into ``out`` (module docstring); returns the
    record written as ``decompose.json``. ``work_dir`` caches the hand detections."""
    import trimesh
    from scipy.spatial import cKDTree

    from showme.annotate.hand_models import hand_model
    from showme.data.poses_file import read_poses
    from showme.decompose.contacts import fingers_in_contact, hand_contacts
    from showme.decompose.hand_fit import SurfaceFitConfig, fit_to_surface, placed_hand, triangulated_keypoints
    from showme.decompose.labels import (MASK_ARM, MASK_HAND, MASK_OBJECT, LabelConfig, colour_odds,
                                         geometry_odds, label_vertices, mask_odds)
    from showme.decompose.object_fill import ObjectFillConfig, largest_part, watertight_object
    from showme.geometry.sampling import sample_triangles
    from showme.outputs import atomic_output, check_writable, write_json
    from showme.geometry.vertex_views import vertex_means

    conf = conf or DecomposeSettings()
    out = check_writable(out)
    t_start = time.perf_counter()
    timings = {}
    mesh_path, poses_path = Path(mesh_path), Path(poses_path)
    fused = _load_mesh(mesh_path)
    pf = read_poses(poses_path, expected_sequence=seq.seq_id)
    model = hand_model(conf.hand_model, conf.mano_path)

    # 1. keypoints, the scale, the hand fit
    t0 = time.perf_counter()
    frames, num_posed = frame_keypoints(seq, pf.poses, conf, Path(work_dir) if work_dir else None)
    if len(frames) < conf.min_views:
        raise ShowmeError(f"the detector found the hand in {len(frames)} of the {num_posed} posed frames "
                          f"(decompose needs {conf.min_views})", seq.path / "rgb",
                          "check that the hand is in view (or lower --set min_views); the fused mesh is kept as it is")
    kp3 = triangulated_keypoints(frames, min_views=conf.min_views)
    if kp3 is None or not np.all(np.isfinite(kp3)):
        raise ShowmeError("some hand keypoints were detected in too few posed frames to be triangulated",
                          seq.path / "rgb", "lower --set min_views, or give poses for more frames; the fused mesh "
                                            "is kept as it is")
    scale, scale_from = 1.0, "poses (metric)"
    if not pf.metric_scale:
        scale, scale_from = hand_scale(model, kp3), "hand (the model's mean bone lengths)"
        kp3 = kp3 * scale
        frames.poses[:, :3, 3] *= scale
        logger.info("%s [decompose]: the poses are not metric; %.4g m a unit from the hand", seq.seq_id, scale)
    V = np.asarray(fused.vertices, float) * scale
    fused = trimesh.Trimesh(V, np.asarray(fused.faces), process=False)
    params, kp_rmse = _keypoint_fit(model, kp3, conf)
    kp_only_V, _ = placed_hand(model, params, mirror=conf.hand == "left")
    timings["keypoints_s"] = round(time.perf_counter() - t0, 2)
    # 2. what the frames say of each vertex: its colour and, where the sequence has label masks, the share
    # of the views that see it as hand, object or arm
    t0 = time.perf_counter()
    lcfg = LabelConfig(hand_margin_m=conf.hand_margin_m, mask_weight=conf.mask_weight,
                       colour_weight=conf.colour_weight, smoothness=conf.smoothness)
    posed = [f for f in seq.frame_ids if pf.poses.get(f) is not None]
    pick = [posed[i] for i in np.unique(np.linspace(0, len(posed) - 1, min(conf.label_views, len(posed))).astype(int))]
    label_masks = seq.has_masks and conf.masks in ("auto", "sequence")
    views, mask_frames = [], 0
    for f in pick:
        img = seq.rgb(f).astype(np.float32)
        votes = np.zeros(img.shape[:2] + (3,), np.float32)
        m = seq.mask(f) if label_masks else None
        if m is not None and np.any(m == MASK_OBJECT) and np.any(m == MASK_HAND):
            for c, lab in enumerate((MASK_HAND, MASK_OBJECT, MASK_ARM)):
                votes[..., c] = m == lab
            mask_frames += 1
        T = np.asarray(pf.poses[f], float).copy()
        T[:3, 3] *= scale
        views.append((np.concatenate([img, votes], axis=2), seq.intrinsics(f), T))
    means, seen_w = vertex_means(fused, views)
    seen = seen_w > 0
    votes = means[:, 3:6]  # hand, object, arm: the weighted share of the views that see the vertex so
    timings["views_s"] = round(time.perf_counter() - t0, 2)

    # 3. the hand fitted to the surface: to the vertices the masks call hand where there are masks, else to
    # the surface near the keypoint fit
    t0 = time.perf_counter()
    surf_pts, _ = sample_triangles(V, fused.faces, 100_000, seed=conf.seed)
    hand_votes = seen & (votes[:, 0] > 0.5)
    by_masks = bool(mask_frames) and hand_votes.sum() >= 200
    scfg = SurfaceFitConfig(near_m=0.0 if by_masks else conf.near_m, reproj_weight=conf.reproj_weight,
                            penetration_weight=conf.penetration_weight, iterations=conf.surface_iterations,
                            seed=conf.seed)
    left = conf.hand == "left"
    fit_pts = V[hand_votes] if by_masks else surf_pts
    fit1 = fit_to_surface(model, params, fit_pts, frames, scfg, mirror=left)
    fit1["data_points"] = "the vertices the label masks call hand" if by_masks else "the surface near the hand"
    timings["hand_fit_s"] = round(time.perf_counter() - t0, 2)

    # 4. labels
    t0 = time.perf_counter()
    hand_V, _ = placed_hand(model, params, mirror=left)
    hand_pts, _ = sample_triangles(hand_V, np.asarray(model.faces), 60_000, seed=conf.seed + 1)
    dist, _ = cKDTree(hand_pts).query(V, workers=1)
    # with label masks, the masks decide the vertices they see and the geometry the unseen ones (the palm
    # against the object, which the fit misses by a centimetre where the detector is off): wider there
    margin = np.where(seen, lcfg.hand_margin_m, conf.unseen_hand_margin_m) if mask_frames else lcfg.hand_margin_m
    odds = {"geometry": geometry_odds(dist, lcfg, margin)}
    if mask_frames:
        not_object = np.stack([votes[:, 0] + votes[:, 2], votes[:, 1]], axis=1)
        odds["mask"] = mask_odds(not_object, seen_w, lcfg)
        sure_hand, sure_object = seen & (not_object[:, 0] > 0.8), seen & (not_object[:, 1] > 0.8)
    else:
        sure_hand, sure_object = dist < lcfg.sure_hand_m, dist > lcfg.sure_object_m
    odds["colour"] = colour_odds(means[:, :3], seen, sure_hand, sure_object, lcfg)
    is_hand = label_vertices(fused.faces, odds, lcfg)
    timings["labels_s"] = round(time.perf_counter() - t0, 2)
    if is_hand.all() or not is_hand.any():
        raise ShowmeError(f"every vertex was labelled {'hand' if is_hand.all() else 'object'}", mesh_path,
                          "check that the mesh and the poses belong together (the hand fit is in decompose.json "
                          "when written); the fused mesh is kept as it is")

    # 3. the object alone, and the hand again against it
    t0 = time.perf_counter()
    obj_faces = np.asarray(fused.faces)[~is_hand[np.asarray(fused.faces)].any(1)]
    part = trimesh.Trimesh(V, obj_faces, process=False)
    part.remove_unreferenced_vertices()
    main = largest_part(part, min_share=0.1)
    obj_mesh, fill_info = watertight_object(np.array(main.vertices), np.array(main.vertex_normals),
                                            ObjectFillConfig(depth=conf.poisson_depth))
    fill_info["part_area_kept"] = round(float(main.area / max(part.area, 1e-12)), 4)
    timings["object_s"] = round(time.perf_counter() - t0, 2)
    t0 = time.perf_counter()
    obj_samples, obj_normals = sample_triangles(obj_mesh.vertices, obj_mesh.faces, 60_000, seed=conf.seed + 2)
    fit2 = fit_to_surface(model, params, fit_pts, frames, SurfaceFitConfig(**{**asdict(scfg),
                                                                               "iterations": max(3, scfg.iterations // 3)}),
                          object_part=(obj_samples, obj_normals), mirror=left)
    hand_V, hand_kp = placed_hand(model, params, mirror=left)
    timings["hand_refit_s"] = round(time.perf_counter() - t0, 2)

    # 4. contacts
    contacts = hand_contacts(hand_V, model.regions(), obj_samples, touch_m=conf.touch_mm * 1e-3)

    # outputs
    hand_faces = np.asarray(model.faces)[:, ::-1] if left else np.asarray(model.faces)
    hand_mesh = trimesh.Trimesh(hand_V, hand_faces, process=False)
    colours = np.where(is_hand[:, None], [220, 60, 50, 255], [180, 180, 180, 255]).astype(np.uint8)
    labelled = trimesh.Trimesh(V, np.asarray(fused.faces), vertex_colors=colours, process=False)
    kp_only = trimesh.Trimesh(kp_only_V, hand_faces, process=False)
    for key, mesh in (("object", obj_mesh), ("object_glb", obj_mesh), ("object_part", part), ("labels", labelled),
                      ("hand_mesh", hand_mesh), ("hand_keypoints_only", kp_only)):
        path = out / OUTPUTS[key]
        with atomic_output(path) as tmp:
            mesh.export(tmp, file_type=path.suffix[1:])
    pose, shape, g, t = (p.detach().numpy() for p in params)
    from showme.geometry.rotations import rotvec_to_matrix
    from showme.geometry.transforms import make_transform

    obj_from_hand = make_transform(rotvec_to_matrix(g), t)
    if left:
        obj_from_hand = obj_from_hand @ np.diag([-1.0, 1.0, 1.0, 1.0])
    write_json(out / OUTPUTS["hand"], {
        "hand_model": model.name, "hand": conf.hand, "pose": pose.round(6).tolist(), "shape": shape.round(6).tolist(),
        "global_rotvec": g.round(8).tolist(), "global_translation_m": t.round(8).tolist(),
        "obj_from_hand": obj_from_hand.round(8).tolist(), "wrist_m": hand_kp[0].round(6).tolist(),
        "keypoints_m": hand_kp.round(6).tolist(), "keypoints_triangulated_m": kp3.round(6).tolist()})
    write_json(out / OUTPUTS["contacts"], {"touch_mm": conf.touch_mm, "fingers_in_contact": fingers_in_contact(contacts),
                                           "regions": contacts})
    record = {
        "sequence": seq.seq_id, "mesh": str(mesh_path), "poses": str(poses_path), "poses_method": pf.method,
        "settings": conf.to_dict(), "scale_m_per_unit": scale, "scale_from": scale_from,
        "frames_with_keypoints": len(frames), "frames_posed": num_posed, "keypoint_rmse_mm": round(kp_rmse * 1e3, 2),
        "hand_fit": fit1, "hand_refit": fit2,
        "labels": {"hand_vertices": int(is_hand.sum()), "object_vertices": int((~is_hand).sum()),
                   "cues": sorted(odds), "mask_frames": mask_frames, "views": len(views),
                   "unseen_vertices": int((~seen).sum()) if mask_frames else None},
        "object": fill_info, "fingers_in_contact": fingers_in_contact(contacts),
        "outputs": dict(OUTPUTS), "timings": {**timings, "total_s": round(time.perf_counter() - t_start, 2)},
    }
    write_json(out / OUTPUTS["record"], record)
    logger.info("%s [decompose]: %d hand and %d object vertices, fingers in contact: %s, %.0f s", seq.seq_id,
                int(is_hand.sum()), int((~is_hand).sum()), ", ".join(record["fingers_in_contact"]) or "none",
                record["timings"]["total_s"])
    return record
