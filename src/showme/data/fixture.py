"""A small procedural sequence in the release layout, with exact ground truth.

For tests and the demo only: a box-shaped object held by a hand made of
capsules (palm, five fingers with 21 keypoints) on a sleeved forearm, turning
in front of a static camera, ray-cast into RGB, depth and label masks. It is
not the SHOWMe-like synthetic generator (anny hand, real objects, textures,
a real renderer); it exists so the reader, the validator and the evaluation
can be exercised on a few files with every release quirk on demand: frame
indices that do not start at 0, a frame without a pose, a pose without a
frame, millimetre meshes, depth in the separate ``<root>_depth`` tree.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from showme.data.intrinsics import showme_intrinsics
from showme.data.layout import LABEL_ARM, LABEL_HAND, LABEL_OBJECT, frame_id
from showme.data.writer import SequenceWriter
from showme.geometry.camera import Intrinsics
from showme.geometry.raycast import pixel_rays, render_depth_labels
from showme.geometry.rotations import rotation_about_axis
from showme.geometry.transforms import camera_center, make_transform, transform_points


@dataclass
class FixtureConfig:
    """What :func:`write_fixture_sequence` writes.

    Attributes:
        num_frames: RGB frames; first_index: the index of the first one.
        width, height: image size (the SHOWMe camera scaled to it).
        missing_pose: positions (0-based, among the frames) written without a pose.
        extra_pose: also write a pose for an index that has no RGB frame.
        mesh_units: "m" or "mm" for the mesh files.
        depth: "beside" (``<seq>/depth``), "release" (``<root>_depth`` tree) or "none".
        masks, joints, meta, intrinsics_file: write those extras.
        turn_deg: total rotation of the object over the sequence.
        seed: for the small random pose wobble.
    """

    num_frames: int = 8
    first_index: int = 3
    width: int = 160
    height: int = 90
    missing_pose: tuple[int, ...] = (2,)
    extra_pose: bool = True
    mesh_units: str = "mm"
    depth: str = "beside"
    masks: bool = True
    joints: bool = True
    meta: bool = True
    intrinsics_file: bool = False
    turn_deg: float = 300.0
    seed: int = 0
    extra: dict = field(default_factory=dict)


def _capsule(a: np.ndarray, b: np.ndarray, radius: float):
    import trimesh

    axis = b - a
    length = float(np.linalg.norm(axis))
    cap = trimesh.creation.capsule(height=length, radius=radius, count=[10, 10])
    z = np.array([0.0, 0.0, 1.0])
    d = axis / length
    v = np.cross(z, d)
    if np.linalg.norm(v) < 1e-9:
        R = np.eye(3) if d[2] > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        R = rotation_about_axis(v, float(np.arccos(np.clip(z @ d, -1, 1))))
    cap.apply_transform(make_transform(R, (a + b) / 2))
    return cap


def fixture_shapes():
    """The object, hand and arm meshes (metres, scan frame) and the 21 hand keypoints (``21x3``)."""
    import trimesh

    obj = trimesh.creation.box(extents=(0.06, 0.05, 0.11))
    # palm against the +x face, fingers wrapping over the +y face
    wrist = np.array([0.045, -0.005, -0.06])
    palm = trimesh.creation.box(extents=(0.02, 0.07, 0.08))
    palm.apply_translation([0.040, 0.0, -0.01])
    joints = [wrist]
    fingers = []
    for k, z in enumerate(np.linspace(0.03, -0.03, 4)):  # index..little along z
        base = np.array([0.035, 0.030, z + 0.005])
        pts = [base, base + [-0.02, 0.005, 0.0], base + [-0.045, 0.005, 0.0], base + [-0.06, 0.0, 0.0]]
        joints_f = [np.asarray(p, float) for p in pts]
        fingers.append(joints_f)
    thumb_base = np.array([0.035, -0.03, -0.02])
    thumb = [thumb_base, thumb_base + [-0.015, -0.005, 0.01], thumb_base + [-0.03, -0.005, 0.02],
             thumb_base + [-0.045, -0.003, 0.025]]
    for f in [thumb] + fingers:
        joints.extend(np.asarray(p, float) for p in f)
    parts = [palm]
    for f in [thumb] + fingers:
        for a, b in zip(f[:-1], f[1:]):
            parts.append(_capsule(np.asarray(a), np.asarray(b), 0.008))
    hand = trimesh.util.concatenate(parts)
    arm = _capsule(wrist + [0.0, 0.0, -0.005], wrist + [0.02, 0.0, -0.25], 0.03)
    return obj, hand, arm, np.stack(joints)


def fixture_trajectory(num_frames: int, turn_deg: float, seed: int) -> np.ndarray:
    """``Fx4x4`` ``cam_from_obj``: the object turning about a tilted axis 0.45 m in front of the camera."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(num_frames):
        a = np.deg2rad(turn_deg) * k / max(num_frames - 1, 1)
        R = rotation_about_axis([0.0, 1.0, 0.25], a) @ rotation_about_axis([1.0, 0.0, 0.0], np.deg2rad(-20))
        t = np.array([0.0, 0.0, 0.45]) + rng.normal(0, 0.003, 3)
        out.append(make_transform(R, t))
    return np.stack(out)


def _shade(labels: np.ndarray, depth: np.ndarray, intr: Intrinsics, cam_from_obj: np.ndarray) -> np.ndarray:
    """Colours of the ray-cast pixels: a checker-textured object, skin, a green sleeve, grey background."""
    h, w = labels.shape
    rgb = np.full((h, w, 3), 90, dtype=np.float64)
    rgb[..., 2] = 110
    dirs, _ = pixel_rays(intr)
    z_axis = dirs[:, 2].reshape(h, w)
    pts_cam = dirs.reshape(h, w, 3) * (depth / np.maximum(z_axis, 1e-9))[..., None]
    pts_obj = transform_points(np.linalg.inv(cam_from_obj), pts_cam.reshape(-1, 3)).reshape(h, w, 3)
    checker = (np.floor(pts_obj / 0.012).astype(int).sum(-1) % 2).astype(bool)
    obj = labels == LABEL_OBJECT
    rgb[obj & checker] = (220, 180, 40)
    rgb[obj & ~checker] = (40, 60, 170)
    rgb[labels == LABEL_HAND] = (205, 150, 120)
    rgb[labels == LABEL_ARM] = (30, 160, 60)
    shade = np.clip(1.2 - 1.5 * (depth - depth[depth > 0].min(initial=0.4)), 0.6, 1.0) if np.any(depth > 0) else 1.0
    fg = labels > 0
    rgb[fg] *= np.broadcast_to(shade, labels.shape)[fg][:, None] if np.ndim(shade) else shade
    return np.clip(rgb, 0, 255).astype(np.uint8)


def write_fixture_sequence(root: str | Path, seq_id: str = "20220705173214",
                           config: FixtureConfig | None = None) -> Path:
    """Write one procedural sequence as ``root/seq_id``; returns its folder."""
    cfg = config or FixtureConfig()
    root = Path(root)
    intr = showme_intrinsics(cfg.width, cfg.height)
    obj, hand, arm, joints_obj = fixture_shapes()
    poses = fixture_trajectory(cfg.num_frames, cfg.turn_deg, cfg.seed)
    w = SequenceWriter(root / seq_id, mesh_units=cfg.mesh_units)
    depth_seq = root.parent / f"{root.name}_depth" / seq_id
    import trimesh

    for k in range(cfg.num_frames):
        fid = frame_id(cfg.first_index + k)
        T = poses[k]
        depth, labels = render_depth_labels([(obj, LABEL_OBJECT), (hand, LABEL_HAND), (arm, LABEL_ARM)], intr, T)
        w.write_rgb(fid, _shade(labels, depth, intr, T))
        if k not in cfg.missing_pose:
            w.write_pose(fid, T)
        if cfg.masks:
            w.write_mask(fid, labels)
        if cfg.depth == "beside":
            w.write_depth(fid, depth)
        elif cfg.depth == "release":
            dirs, _ = pixel_rays(intr)
            pts = dirs * (depth.reshape(-1) / np.maximum(dirs[:, 2], 1e-9))[:, None]
            w.write_release_depth(depth_seq, fid, pts.reshape(cfg.height, cfg.width, 3))
        if cfg.joints:
            w.write_joints(fid, transform_points(T, joints_obj))
    if cfg.extra_pose:
        w.write_pose(frame_id(cfg.first_index + cfg.num_frames + 5), poses[-1])
    # object scan in its own frame (centred, rotated), registration.json places it in the scan frame
    obj_pose = make_transform(rotation_about_axis([0, 0, 1], 0.3), [0.01, 0.02, -0.005])
    obj_local = obj.copy()
    obj_local.apply_transform(np.linalg.inv(obj_pose))
    w.write_mesh("ho", trimesh.util.concatenate([obj, hand]))
    w.write_mesh("obj", obj_local)
    w.write_mesh("hand", hand)
    w.write_registration(obj_pose)
    if cfg.intrinsics_file:
        w.write_intrinsics(shared=intr)
    if cfg.meta:
        w.write_meta({"object": "box", "size_class": "large", "texture_class": "textured", "grasp_type": "power",
                      "generator": "showme.data.fixture", "settings": asdict(cfg),
                      "camera_path_length_m": float(np.linalg.norm(np.diff(camera_center(poses), axis=0),
                                                                   axis=1).sum())})
    return w.path
