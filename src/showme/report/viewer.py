"""``showme view RUN_DIR --sequence ID``: one sequence of a benchmark run in an interactive 3D viewer.

Built on viser (the optional extra ``showme[view]``), served to a web browser. Everything is drawn
in the GT object (scan) frame, metres: the GT hand-object scan; every reconstruction of the run for
that sequence (after the alignment its score used), each with a checkbox; the GT cameras and each
pose method's cameras (aligned to GT) as frustums; a frame slider showing the current frame (its
image on the GT frustum, the hand-object mask beside it) and the hand keypoints at that frame: GT
and the detector's, both placed in the object frame by the GT pose.

:func:`build_scene` does the work on a given server and returns what it added, so it can be tested
without a browser; :func:`serve` starts the server and waits.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from showme.errors import ShowmeError

MAX_FRUSTUMS = 60
COLOURS = [(230, 90, 60), (60, 160, 90), (150, 90, 200), (220, 170, 40), (40, 150, 210), (200, 80, 150)]


def _viser():
    try:
        import viser
    except ImportError:
        raise ShowmeError("the 3D viewer needs viser, which is not installed", None,
                          "pip install 'showme[view]'") from None
    return viser


def rotation_to_wxyz(R: np.ndarray) -> np.ndarray:
    """A rotation matrix ``3x3`` as a unit quaternion ``(w, x, y, z)``."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()
    return np.array([w, x, y, z])


@dataclass
class ViewerScene:
    """What :func:`build_scene` added: node names by role, and the frame slider's update function."""

    meshes: list[str] = field(default_factory=list)
    cameras: dict[str, list[str]] = field(default_factory=dict)
    keypoints: dict[str, str] = field(default_factory=dict)
    frames: list[str] = field(default_factory=list)
    show_frame: object = None  # show_frame(index): moves the keypoints and the image to that frame
    keypoint_positions: dict[str, np.ndarray] = field(default_factory=dict)  # at the current frame


def _transform(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def build_scene(server, run_dir: str | Path, seq_id: str) -> ViewerScene:
    """Fill ``server`` (a ``viser.ViserServer``) with sequence ``seq_id`` of the run in ``run_dir``."""
    from showme.bench.store import open_store
    from showme.data.joints_file import read_joints
    from showme.data.meshes import load_geometry
    from showme.data.poses_file import read_poses
    from showme.data.sequence import open_sequence
    from showme.geometry.trajectory import apply_alignment_to_poses

    store = open_store(run_dir)
    seqs = store.sequences()
    if seq_id not in seqs:
        raise ShowmeError(f"sequence {seq_id} is not in this run", store.path, f"use one of {sorted(seqs)}")
    seq = open_sequence(seqs[seq_id]["seq_dir"])
    cells = [c for c in store.cells() if c["sequence"] == seq_id and c["status"] == "ok"]
    gt = seq.gt_poses()
    frames = [f for f in seq.frame_ids if f in gt]
    if not frames:
        raise ShowmeError("the sequence has no GT poses to place the cameras", seq.path, "view a sequence with GT")
    scene = ViewerScene(frames=frames)

    ho = seq.ho_mesh()
    server.scene.add_mesh_simple("/gt_scan", ho.vertices.astype(np.float32), ho.faces.astype(np.int32),
                                 color=(200, 200, 200), opacity=0.6)
    scene.meshes.append("/gt_scan")
    toggles = server.gui.add_folder("Reconstructions")
    with toggles:
        for i, c in enumerate(c for c in cells if c["kind"] == "recon"):
            mesh_path = Path(c["outputs"].get("mesh", ""))
            if not mesh_path.is_file():
                continue
            g = load_geometry(mesh_path, units="none")
            M = np.asarray((c["metrics"].get("alignment") or {}).get("matrix", np.eye(4)))
            name = f"/recon/{c['poses_method']}_{c['recon_method']}"
            handle = server.scene.add_mesh_simple(name, _transform(g.vertices, M).astype(np.float32),
                                                  g.faces.astype(np.int32), color=COLOURS[i % len(COLOURS)])
            scene.meshes.append(name)
            box = server.gui.add_checkbox(f"{c['poses_method']} + {c['recon_method']} "
                                          f"(F@5mm {c['metrics'].get('fscore_5mm', 0):.1f}%)", initial_value=True)
            box.on_update(lambda ev, h=handle, b=box: setattr(h, "visible", b.value))

    step = max(1, len(frames) // MAX_FRUSTUMS)
    intr = seq.intrinsics(frames[0])
    fov, aspect = 2 * np.arctan(intr.height / (2 * intr.fy)), intr.width / intr.height
    trajectories = {"gt": gt}
    for c in cells:
        if c["kind"] == "poses" and c["poses_method"] != "gt" and Path(c["outputs"].get("poses", "")).is_file():
            M = np.asarray(c["metrics"]["alignment"]["matrix"])
            trajectories[c["poses_method"]] = apply_alignment_to_poses(read_poses(c["outputs"]["poses"]).poses, M)
    for k, (method, poses) in enumerate(trajectories.items()):
        colour = (20, 20, 20) if method == "gt" else COLOURS[k % len(COLOURS)]
        names = []
        for f in frames[::step]:
            T = poses.get(f)
            if T is None:
                continue
            obj_from_cam = np.linalg.inv(T)
            name = f"/cameras/{method}/{f}"
            server.scene.add_camera_frustum(name, fov=float(fov), aspect=float(aspect), scale=0.03, color=colour,
                                            wxyz=rotation_to_wxyz(obj_from_cam[:3, :3]), position=obj_from_cam[:3, 3])
            names.append(name)
        scene.cameras[method] = names

    gt_joints = seq.gt_joints()
    detected = {}
    for c in cells:
        j = c["outputs"].get("joints")
        if c["kind"] == "poses" and j and Path(j).is_file() and not detected:
            detected = read_joints(j).joints

    def show_frame(index: int) -> None:
        f = frames[int(index)]
        T_inv = np.linalg.inv(gt[f])
        for label, source, colour in (("gt", gt_joints, (20, 20, 20)), ("detector", detected, (240, 60, 40))):
            J = source.get(f)
            name = f"/keypoints/{label}"
            if J is None:
                J = np.zeros((0, 3))
            pts = _transform(np.asarray(J, float), T_inv)
            server.scene.add_point_cloud(name, pts.astype(np.float32), colors=colour, point_size=0.006)
            scene.keypoints[label] = name
            scene.keypoint_positions[label] = pts
        rgb = seq.rgb(f)
        obj_from_cam = T_inv
        small = rgb[::4, ::4]
        server.scene.add_camera_frustum(
            "/current/frame", fov=float(fov), aspect=float(aspect), scale=0.08, image=small,
            wxyz=rotation_to_wxyz(obj_from_cam[:3, :3]), position=obj_from_cam[:3, 3], color=(255, 200, 0))
        m = seq.mask(f)
        if m is not None:
            ho = (np.isin(m, (1, 2)) * 255).astype(np.uint8)[::4, ::4]
            mask_image.image = np.repeat(ho[..., None], 3, axis=2)

    with server.gui.add_folder("Frame"):
        slider = server.gui.add_slider("frame", min=0, max=len(frames) - 1, step=1, initial_value=0)
        mask_image = server.gui.add_image(np.zeros((8, 8, 3), np.uint8), label="hand-object mask")
    slider.on_update(lambda ev: show_frame(slider.value))
    show_frame(0)
    scene.show_frame = show_frame
    return scene


def serve(run_dir: str | Path, seq_id: str, port: int = 8080, host: str = "127.0.0.1") -> None:
    """Start the viewer at ``http://host:port`` and wait (Ctrl-C to stop)."""
    import time

    viser = _viser()
    server = viser.ViserServer(host=host, port=port, verbose=False)
    build_scene(server, run_dir, seq_id)
    print(f"showme view: open http://{host}:{server.get_port()} (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        server.stop()
