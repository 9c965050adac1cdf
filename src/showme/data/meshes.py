"""Loading meshes and point clouds in metres, whatever units the file uses.

The SHOWMe release mixes millimetre and metre meshes: a geometry whose
bounding-box extent (largest side) is over 1 is taken to be in millimetres
and scaled by 1e-3. Poses are metres either way.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from showme.errors import ShowmeError

MM_EXTENT_THRESHOLD = 1.0


@dataclass
class Geometry:
    """A mesh or a point cloud in metres.

    Attributes:
        vertices: ``Vx3`` metres.
        faces: ``Fx3`` vertex indices, or ``None`` for a point cloud.
        normals: ``Vx3`` unit vertex normals when the file has them (clouds) or
            computed (meshes); may be ``None`` for a cloud without normals.
        units: ``"m"`` or ``"mm"``: what the file was in.
        path: the file it came from (``None`` when built in memory).
        mesh: the ``trimesh`` object (scaled to metres), textures kept.
    """

    vertices: np.ndarray
    faces: np.ndarray | None
    normals: np.ndarray | None
    units: str
    path: Path | None = None
    mesh: object | None = None

    @property
    def is_mesh(self) -> bool:
        return self.faces is not None and len(self.faces) > 0

    @property
    def extent(self) -> float:
        """Largest side of the axis-aligned bounding box, metres."""
        return float(np.ptp(self.vertices, axis=0).max())

    @property
    def bounds(self) -> np.ndarray:
        """``2x3`` axis-aligned bounding box, metres."""
        return np.stack([self.vertices.min(0), self.vertices.max(0)])

    def transformed(self, T: np.ndarray) -> "Geometry":
        """A copy with ``T`` (4x4 rigid or similarity) applied to vertices and normals."""
        from showme.geometry.transforms import transform_points

        T = np.asarray(T, dtype=np.float64)
        V = transform_points(T, self.vertices)
        N = None
        if self.normals is not None:
            N = self.normals @ T[:3, :3].T
            N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
        mesh = None
        if self.mesh is not None:
            mesh = self.mesh.copy()
            mesh.apply_transform(T)
        return Geometry(V, self.faces, N, self.units, self.path, mesh)


def detect_units(vertices: np.ndarray) -> str:
    """``"mm"`` when the bounding-box extent is over 1, else ``"m"``."""
    extent = float(np.ptp(np.asarray(vertices), axis=0).max()) if len(vertices) else 0.0
    return "mm" if extent > MM_EXTENT_THRESHOLD else "m"


def geometry_from_arrays(vertices, faces=None, normals=None, units: str | None = None) -> Geometry:
    """A :class:`Geometry` from arrays, converting mm to m (units detected when not given)."""
    import trimesh

    V = np.asarray(vertices, dtype=np.float64)
    units = units or detect_units(V)
    scale = 1e-3 if units == "mm" else 1.0
    V = V * scale
    mesh = None
    if faces is not None and len(faces):
        F = np.asarray(faces, dtype=np.int64)
        mesh = trimesh.Trimesh(V, F, process=False)
        normals = np.asarray(mesh.vertex_normals)
    return Geometry(V, None if faces is None else np.asarray(faces, dtype=np.int64),
                    None if normals is None else np.asarray(normals, dtype=np.float64), units, None, mesh)


UNIT_MODES = ("auto", "m", "mm", "none")


def _unit_scale(vertices: np.ndarray, units: str, path: Path) -> tuple[str, float]:
    if units not in UNIT_MODES:
        raise ShowmeError(f"unknown units '{units}'", path, f"use one of {', '.join(UNIT_MODES)}")
    if units == "auto":
        units = detect_units(vertices)
    return units, (1e-3 if units == "mm" else 1.0)


def load_geometry(path: str | Path, allow_cloud: bool = True, units: str = "auto") -> Geometry:
    """Load an OBJ/PLY/GLB/OFF/STL mesh or a PLY/XYZ point cloud, in metres.

    ``units``: ``auto`` (mm when the bounding box is over 1, else m), ``m``, ``mm``, or ``none`` (kept as
    they are: a mesh in the arbitrary units of scale-free poses, such as SfM's, whose alignment gives
    the scale).

    Textured OBJ files keep their material (``Geometry.mesh.visual``); a
    missing texture image only loses the colours.

    Raises:
        ShowmeError: the file is missing, unreadable, or has no vertices or
            (for a mesh) no faces of positive area.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise ShowmeError("mesh file not found", path, "check the path, or write the mesh there")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obj = trimesh.load(str(path), process=False, maintain_order=True)
    except Exception as e:  # trimesh raises many types on corrupt files
        raise ShowmeError(f"cannot read the mesh ({e.__class__.__name__}: {str(e)[:80]})", path,
                          "re-export it as OBJ or PLY") from None
    if isinstance(obj, trimesh.Scene):
        geoms = [g for g in obj.dump() if isinstance(g, trimesh.Trimesh)] if obj.geometry else []
        obj = trimesh.util.concatenate(geoms) if geoms else trimesh.PointCloud(np.zeros((0, 3)))
    if path.suffix.lower() == ".obj":
        loaded = len(obj.vertices) if hasattr(obj, "vertices") else 0
        _check_obj_complete(path, loaded, isinstance(obj, trimesh.Trimesh) and len(obj.faces) > 0)
    if isinstance(obj, trimesh.Trimesh) and len(obj.faces) == 0:
        obj = trimesh.PointCloud(obj.vertices)
    if isinstance(obj, trimesh.PointCloud):
        V = np.asarray(obj.vertices, dtype=np.float64)
        if len(V) == 0:
            raise ShowmeError("the geometry is empty (no vertices)", path, "re-export a non-empty mesh or cloud")
        if not allow_cloud:
            raise ShowmeError("this is a point cloud, a mesh with faces is needed", path, "export the faces too")
        N = _ply_normals(obj)
        units, scale = _unit_scale(V, units, path)
        if scale != 1.0:
            obj.vertices = obj.vertices * scale
        return Geometry(V * scale, None, N, units, path, obj)
    if not isinstance(obj, trimesh.Trimesh):
        raise ShowmeError(f"unsupported geometry type {type(obj).__name__}", path, "export a triangle mesh")
    if len(obj.vertices) == 0 or len(obj.faces) == 0:
        raise ShowmeError("the mesh is empty (no faces)", path, "re-export a non-empty mesh")
    if not np.all(np.isfinite(obj.vertices)):
        raise ShowmeError("the mesh has non-finite vertex coordinates", path, "repair or re-export the mesh")
    units, scale = _unit_scale(obj.vertices, units, path)
    if scale != 1.0:
        obj.apply_scale(scale)
    V = np.asarray(obj.vertices, dtype=np.float64)
    F = np.asarray(obj.faces, dtype=np.int64)
    area = float(obj.area)
    if not area > 0:
        raise ShowmeError("the mesh has zero surface area", path, "re-export a mesh with real triangles")
    return Geometry(V, F, np.asarray(obj.vertex_normals, dtype=np.float64), units, path, obj)


#: fields of a complete OBJ record of each kind (the keyword included)
_OBJ_RECORD_FIELDS = {b"v": 4, b"vt": 3, b"vn": 4, b"f": 4}


def _field_shape(token: bytes) -> tuple:
    """How an OBJ field is written: which of its ``/``-separated parts are empty, and its digits after
    the decimal point (-1: none)."""
    return tuple(not part for part in token.split(b"/")), (len(token.split(b".", 1)[1]) if b"." in token else -1)


def _check_obj_complete(path: Path, loaded_vertices: int, has_faces: bool) -> None:
    """Raise ShowmeError for an OBJ file that was cut short: its last line an incomplete record (no
    newline after it), or a face list that references under 90% of the file's vertices (trimesh
    keeps only the referenced ones, so a file cut inside its faces loads as a fragment), or texture
    coordinates and no face at all (a mesh that lost its faces, not a point cloud)."""
    data = path.read_bytes()
    declared = data.count(b"\nv ") + data.startswith(b"v ")
    tail = data.rstrip(b"\r\n ").rsplit(b"\n", 1)[-1].split()
    fix = "the file is cut short (an interrupted write or copy?): copy or export it again"
    if tail and not data.endswith(b"\n") and len(tail) < _OBJ_RECORD_FIELDS.get(tail[0], 0):
        raise ShowmeError(f"the OBJ file ends inside a '{tail[0].decode(errors='replace')}' record", path, fix)
    if has_faces and declared and loaded_vertices < 0.9 * declared:
        raise ShowmeError(f"the faces reference {loaded_vertices} of the file's {declared} vertices", path, fix)
    if not has_faces and declared and (b"\nvt " in data or b"\nusemtl " in data) and b"\nf " not in data:
        raise ShowmeError("the OBJ file has texture coordinates or a material but no faces", path, fix)
    if tail and not data.endswith(b"\n") and tail[0] in _OBJ_RECORD_FIELDS:
        # a writer ends its last line: a last record with no newline whose fields are not shaped like those
        # of the record before it (fewer digits, a vertex reference without its '/t') lost its end
        before = data.rstrip(b"\r\n ").rsplit(b"\n", 2)
        prev = before[-2].split() if len(before) >= 2 else []
        if prev[:1] == tail[:1] and (len(prev) != len(tail) or any(
                _field_shape(a) != _field_shape(b) for a, b in zip(prev[1:], tail[1:]))):
            raise ShowmeError(f"the OBJ file ends inside a '{tail[0].decode(errors='replace')}' record", path, fix)
        from showme.log import logger

        logger.warning("%s: the OBJ file ends without a newline inside a record: if it was cut short, "
                       "copy or export it again", path)


def _ply_normals(cloud) -> np.ndarray | None:
    raw = cloud.metadata.get("_ply_raw") if hasattr(cloud, "metadata") else None
    try:
        data = raw["vertex"]["data"]
        N = np.stack([np.ravel(np.asarray(data[k], dtype=np.float64)) for k in ("nx", "ny", "nz")], axis=-1)
    except (TypeError, KeyError, ValueError):
        return None
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
    return N


def save_geometry(geom: Geometry, path: str | Path) -> Path:
    """Write a geometry (metres) to PLY/OBJ/GLB by extension; textures kept for OBJ/GLB."""
    import trimesh

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if geom.mesh is not None:
        geom.mesh.export(str(path))
    elif geom.is_mesh:
        trimesh.Trimesh(geom.vertices, geom.faces, process=False).export(str(path))
    else:
        trimesh.PointCloud(geom.vertices).export(str(path))
    return path
