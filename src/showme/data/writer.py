"""Writing a sequence in the SHOWMe release layout (plus the optional extras)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from showme.data import layout as L
from showme.data.images import write_png
from showme.data.intrinsics import write_intrinsics
from showme.geometry.camera import Intrinsics
from showme.geometry.transforms import invert
from showme.outputs import atomic_output, write_text


class SequenceWriter:
    """Writes the files of one sequence folder ``<root>/<seq_id>``.

    Poses are given as ``cam_from_obj`` and stored as the release does
    (``f_trans.txt`` = ``obj_from_cam``). Meshes are given in metres and
    written in ``mesh_units`` ("m" or "mm", the release has both).
    """

    def __init__(self, path: str | Path, mesh_units: str = "m", png_level: int = 6):
        self.png_level = png_level
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        if mesh_units not in ("m", "mm"):
            raise ValueError("mesh_units must be 'm' or 'mm'")
        self.mesh_units = mesh_units

    def write_rgb(self, fid: str, rgb: np.ndarray) -> Path:
        return write_png(L.rgb_path(self.path, fid), np.asarray(rgb, dtype=np.uint8), self.png_level)

    def write_pose(self, fid: str, cam_from_obj: np.ndarray) -> Path:
        p = L.pose_path(self.path, fid)
        with atomic_output(p) as tmp:
            np.savetxt(tmp, invert(cam_from_obj), fmt="%.12f")
        return p

    def write_mask(self, fid: str, labels: np.ndarray) -> Path:
        return write_png(L.mask_path(self.path, fid), np.asarray(labels, dtype=np.uint8), self.png_level)

    def write_depth(self, fid: str, depth_m: np.ndarray) -> Path:
        """Depth beside the RGB: ``depth/<id>.npz`` with key ``depth`` (``HxW`` float32 metres)."""
        p = L.depth_path(self.path, fid)
        with atomic_output(p) as tmp:
            np.savez_compressed(tmp, depth=np.asarray(depth_m, dtype=np.float32))
        return p

    def write_release_depth(self, depth_seq_dir: Path, fid: str, points_cam: np.ndarray) -> Path:
        """Depth in the release's separate tree: ``<depth_root>/<seq>/depth/<id>.xyz.npz``, key ``arr_0``."""
        p = L.release_depth_path(Path(depth_seq_dir), fid)
        with atomic_output(p) as tmp:
            np.savez_compressed(tmp, np.asarray(points_cam, dtype=np.float32))
        return p

    def write_joints(self, fid: str, joints_cam: np.ndarray) -> Path:
        p = L.joints_path(self.path, fid)
        write_text(p, json.dumps({"joints": np.asarray(joints_cam, float).round(9).tolist(),
                                 "frame": "camera", "units": "m"}))
        return p

    def write_intrinsics(self, shared: Intrinsics | None = None, per_frame: dict[str, Intrinsics] | None = None):
        write_intrinsics(self.path / L.INTRINSICS, shared, per_frame)

    def write_meta(self, meta: dict) -> Path:
        p = self.path / L.META
        write_text(p, json.dumps(meta, indent=1, sort_keys=True))
        return p

    def write_registration(self, object_pose: np.ndarray) -> Path:
        """``registration.json``; ``object_pose`` given in metres, stored in the mesh units."""
        T = np.asarray(object_pose, dtype=np.float64).copy()
        if self.mesh_units == "mm":
            T[:3, 3] *= 1e3
        p = self.path / L.REGISTRATION
        write_text(p, json.dumps({"object_pose": T.tolist()}, indent=1))
        return p

    def write_mesh(self, which: str, mesh) -> Path:
        """Write a ``trimesh.Trimesh`` (metres) as ``ho``, ``obj`` or ``hand``; textures kept for OBJ."""
        parts = {"ho": L.HO_MESH, "obj": L.OBJ_MESH, "hand": L.HAND_MESH}[which]
        p = self.path.joinpath(*parts)
        p.parent.mkdir(parents=True, exist_ok=True)
        m = mesh.copy()
        if self.mesh_units == "mm":
            m.apply_scale(1e3)
        material = {"ho": "material0", "obj": "material_0", "hand": "material_hand"}[which]
        export_obj(m, p, material)
        return p


def export_obj(mesh, path: Path, material_name: str = "material0") -> Path:
    """Write an OBJ; a textured mesh gets ``<material_name>.mtl`` and its image beside it."""
    import trimesh
    from trimesh.exchange.obj import export_obj as _export

    path = Path(path)
    has_texture = isinstance(mesh.visual, trimesh.visual.texture.TextureVisuals) and getattr(
        mesh.visual.material, "image", None) is not None
    if has_texture:
        mesh = mesh.copy()
        mesh.visual.material.name = material_name
        text, files = _export(mesh, include_texture=True, return_texture=True, mtl_name=f"{material_name}.mtl",
                              digits=7)
        for name, data in files.items():
            with atomic_output(path.parent / name) as tmp:
                tmp.write_bytes(data)
    else:
        text = _export(mesh, include_texture=False, include_color=True, digits=7)
    write_text(path, text)  # last: the OBJ that names the material and texture is whole or not there
    return path
