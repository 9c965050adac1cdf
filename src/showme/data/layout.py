"""File names of the SHOWMe release layout (and of this project's extra files).

::

    <root>/<seq_id>/rgb/0000000000.png
    <root>/<seq_id>/icp_res/0000000000/f_trans.txt     obj_from_cam, 4x4 text
    <root>/<seq_id>/gt_mesh/ho/homesh.obj             hand+object scan
    <root>/<seq_id>/gt_mesh/obj_mesh/objmesh.obj      object scan
    <root>/<seq_id>/gt_mesh/mano_mesh/mano.obj        hand mesh
    <root>/<seq_id>/registration.json                 {"object_pose": 4x4}
    <depth_root>/<seq_id>/depth/0000000000.xyz.npz    release depth ("arr_0": HxWx3)
    extras: intrinsics.json, masks/*.png, depth/*.npz, joints/*.json, meta.json
"""

from __future__ import annotations

import re
from pathlib import Path

FRAME_DIGITS = 10
FRAME_RE = re.compile(r"^\d{10}$")

RGB_DIR = "rgb"
POSES_DIR = "icp_res"
POSE_FILE = "f_trans.txt"
GT_MESH_DIR = "gt_mesh"
HO_MESH = ("gt_mesh", "ho", "homesh.obj")
OBJ_MESH = ("gt_mesh", "obj_mesh", "objmesh.obj")
HAND_MESH = ("gt_mesh", "mano_mesh", "mano.obj")
REGISTRATION = "registration.json"
INTRINSICS = "intrinsics.json"
MASKS_DIR = "masks"
DEPTH_DIR = "depth"
JOINTS_DIR = "joints"
META = "meta.json"
RELEASE_DEPTH_SUFFIX = ".xyz.npz"
DEPTH_SUFFIX = ".npz"

# Label values in masks/*.png
LABEL_BACKGROUND, LABEL_HAND, LABEL_OBJECT, LABEL_ARM = 0, 1, 2, 3
LABEL_NAMES = {0: "background", 1: "hand", 2: "object", 3: "arm"}


def frame_id(index: int) -> str:
    """The 10-digit zero-padded name of frame ``index``."""
    return f"{int(index):0{FRAME_DIGITS}d}"


def is_frame_id(name: str) -> bool:
    return bool(FRAME_RE.match(name))


def rgb_path(seq_dir: Path, fid: str) -> Path:
    return seq_dir / RGB_DIR / f"{fid}.png"


def pose_path(seq_dir: Path, fid: str) -> Path:
    return seq_dir / POSES_DIR / fid / POSE_FILE


def mask_path(seq_dir: Path, fid: str) -> Path:
    return seq_dir / MASKS_DIR / f"{fid}.png"


def depth_path(seq_dir: Path, fid: str) -> Path:
    return seq_dir / DEPTH_DIR / f"{fid}{DEPTH_SUFFIX}"


def release_depth_path(depth_seq_dir: Path, fid: str) -> Path:
    return depth_seq_dir / DEPTH_DIR / f"{fid}{RELEASE_DEPTH_SUFFIX}"


def joints_path(seq_dir: Path, fid: str) -> Path:
    return seq_dir / JOINTS_DIR / f"{fid}.json"


def list_frame_files(folder: Path, suffix: str) -> dict[str, Path]:
    """Frame id -> file for every ``<10 digits><suffix>`` in ``folder`` (no reading)."""
    out: dict[str, Path] = {}
    if not folder.is_dir():
        return out
    n = len(suffix)
    for entry in _scandir(folder):
        name = entry.name
        if name.endswith(suffix) and is_frame_id(name[:-n]):
            out[name[:-n]] = Path(entry.path)
    return dict(sorted(out.items()))


def list_pose_dirs(seq_dir: Path) -> dict[str, Path]:
    """Frame id -> ``icp_res/<id>/f_trans.txt`` for every 10-digit pose folder (the file may be missing)."""
    folder = seq_dir / POSES_DIR
    out: dict[str, Path] = {}
    if not folder.is_dir():
        return out
    for entry in _scandir(folder):
        if entry.is_dir() and is_frame_id(entry.name):
            out[entry.name] = Path(entry.path) / POSE_FILE
    return dict(sorted(out.items()))


def _scandir(folder: Path):
    import os

    with os.scandir(folder) as it:
        return list(it)
