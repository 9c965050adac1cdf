"""A sequence in the SHOWMe release layout, opened lazily.

Opening lists file names only; images, depth, masks, poses and meshes are
read when asked for. Poses are matched to frames by their 10-digit index,
never by position: the release has frames without a pose.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import numpy as np

from showme.data import layout as L
from showme.data.images import image_size, read_depth, read_label_mask, read_rgb
from showme.data.intrinsics import SHOWME_INTRINSICS, read_intrinsics
from showme.data.joints_file import read_frame_joints
from showme.data.meshes import Geometry, load_geometry
from showme.data.poses_file import PosesFile
from showme.errors import ShowmeError
from showme.geometry.camera import Intrinsics
from showme.geometry.transforms import invert, is_finite_transform
from showme.log import logger


def read_pose_matrix(path: Path) -> np.ndarray:
    """Read one ``f_trans.txt``: a 4x4 whitespace-separated rigid matrix (obj_from_cam)."""
    try:
        values = np.array(Path(path).read_text().split(), dtype=np.float64)
    except FileNotFoundError:
        raise ShowmeError("pose file not found", path, "the frame has no pose; delete its icp_res folder") from None
    except (ValueError, UnicodeDecodeError):
        raise ShowmeError("pose file is not 16 numbers", path, "rewrite it as a 4x4 matrix or delete it") from None
    if values.size != 16:
        raise ShowmeError(f"pose file has {values.size} numbers, expected 16", path,
                          "rewrite it as a 4x4 matrix or delete it")
    T = values.reshape(4, 4)
    if not is_finite_transform(T, rigid=True, tol=1e-3):
        raise ShowmeError("pose is not a finite rigid 4x4 matrix", path, "rewrite it or delete the frame's pose")
    return T


def find_depth_dir(seq_dir: Path, depth_root: Path | None) -> tuple[Path | None, str]:
    """Where a sequence's depth lives: ``(folder, suffix)``.

    Order: ``<seq>/depth/*.npz`` beside the RGB; ``<depth_root>/<seq_id>/depth/``;
    the release's sibling tree ``<root>_depth/<seq_id>/depth/`` (``SHOWMe`` ->
    ``SHOWMe_depth``).
    """
    beside = seq_dir / L.DEPTH_DIR
    if beside.is_dir():
        return beside, L.DEPTH_SUFFIX
    candidates = []
    if depth_root is not None:
        candidates.append(Path(depth_root) / seq_dir.name / L.DEPTH_DIR)
    candidates.append(seq_dir.parent.parent / f"{seq_dir.parent.name}_depth" / seq_dir.name / L.DEPTH_DIR)
    for c in candidates:
        if c.is_dir():
            return c, L.RELEASE_DEPTH_SUFFIX
    return None, ""


class Sequence:
    """One sequence folder of the layout.

    Attributes:
        path: the sequence folder; ``seq_id``: its name.
        frame_ids: sorted 10-digit ids of the RGB frames.
        pose_ids: sorted ids that have an ``icp_res/<id>`` folder.
    """

    def __init__(self, path: str | Path, depth_root: str | Path | None = None):
        self.path = Path(path)
        if not self.path.is_dir():
            raise ShowmeError("sequence folder not found", self.path, "check the path")
        self.seq_id = self.path.name
        self._rgb = L.list_frame_files(self.path / L.RGB_DIR, ".png")
        self._pose_files = L.list_pose_dirs(self.path)
        self._depth_dir, self._depth_suffix = find_depth_dir(self.path, None if depth_root is None else Path(depth_root))
        self._pose_cache: dict[str, np.ndarray | None] = {}
        self.problems: list[str] = []  # problems met while reading, one line each

    def __repr__(self) -> str:
        return f"Sequence({self.seq_id!r}, frames={len(self.frame_ids)}, poses={len(self.pose_ids)})"

    # ------------------------------------------------------------------ frames
    @property
    def frame_ids(self) -> list[str]:
        return list(self._rgb)

    @property
    def pose_ids(self) -> list[str]:
        return list(self._pose_files)

    def __len__(self) -> int:
        return len(self._rgb)

    @property
    def frames_without_pose(self) -> list[str]:
        return [f for f in self._rgb if f not in self._pose_files]

    @property
    def poses_without_frame(self) -> list[str]:
        return [f for f in self._pose_files if f not in self._rgb]

    def rgb_path(self, fid: str) -> Path:
        return self._rgb.get(fid, L.rgb_path(self.path, fid))

    def rgb(self, fid: str) -> np.ndarray:
        """``HxWx3`` uint8, the size the frame's intrinsics are for.

        Raises ShowmeError for a frame of another size: its pixels would be used with a camera that
        does not fit them."""
        path = self.rgb_path(fid)
        img = read_rgb(path)
        intr = self._frame_intrinsics(fid)
        if intr is not None and (img.shape[1], img.shape[0]) != (intr.width, intr.height):
            raise self._size_error("frame", (img.shape[1], img.shape[0]), intr, path)
        return img

    # ------------------------------------------------------------------ camera
    @cached_property
    def _intrinsics(self) -> tuple[Intrinsics | None, dict[str, Intrinsics], str]:
        p = self.path / L.INTRINSICS
        if p.is_file():
            shared, per = read_intrinsics(p)
            return shared, per, "intrinsics.json"
        if not self._rgb:
            return SHOWME_INTRINSICS, {}, "SHOWMe default"
        w, h = image_size(next(iter(self._rgb.values())))
        intr = SHOWME_INTRINSICS if (w, h) == (1280, 720) else SHOWME_INTRINSICS.scaled(w, h)
        return intr, {}, "SHOWMe default" + ("" if (w, h) == (1280, 720) else f" scaled to {w}x{h}")

    def _frame_intrinsics(self, fid: str) -> Intrinsics | None:
        """The intrinsics of frame ``fid``, ``None`` when it has none (a per-frame file without it: the
        error comes where the camera is used)."""
        try:
            return self.intrinsics(fid)
        except ShowmeError:
            return None

    def check_sizes(self) -> None:
        """Every frame and mask the size of its intrinsics, read from the file headers (no decoding),
        before any work: ShowmeError naming the first file of another size. A header that does not read
        is left to the reader of the frame (which names it when the frame is used)."""
        for fid in self.frame_ids:
            intr = self._frame_intrinsics(fid)
            if intr is None:
                continue
            want = (intr.width, intr.height)
            for kind, path in (("frame", self.rgb_path(fid)), ("mask", L.mask_path(self.path, fid))):
                if kind == "mask" and not path.is_file():
                    continue
                try:
                    size = image_size(path)
                except ShowmeError:
                    continue
                if tuple(size) != want:
                    raise self._size_error(kind, tuple(size), intr, path)

    def _size_error(self, kind: str, size: tuple[int, int], intr: Intrinsics, path: Path) -> ShowmeError:
        """The error for a ``kind`` (``frame`` or ``mask``) file at ``path`` whose ``size`` (width, height)
        is not that of its intrinsics ``intr``."""
        w, h = intr.width, intr.height
        if kind == "frame":
            return ShowmeError(f"frame is {size[0]}x{size[1]} but the intrinsics ({self.intrinsics_source}) are for "
                               f"{w}x{h}", path,
                               f"resize the frame to {w}x{h}, or give its own size in intrinsics.json \"per_frame\"")
        return ShowmeError(f"mask is {size[0]}x{size[1]} but the frames are {w}x{h}", path,
                           f"regenerate the mask at {w}x{h} (or delete it)")

    @property
    def intrinsics_source(self) -> str:
        return self._intrinsics[2]

    @property
    def has_per_frame_intrinsics(self) -> bool:
        return bool(self._intrinsics[1])

    def intrinsics(self, fid: str | None = None) -> Intrinsics:
        """The camera of frame ``fid`` (the shared one when ``fid`` is None)."""
        shared, per, _ = self._intrinsics
        if per:
            if fid is None:
                fid = next(iter(per))
            if fid not in per:
                raise ShowmeError(f"no intrinsics for frame {fid}", self.path / L.INTRINSICS,
                                  "add the frame to \"per_frame\"")
            return per[fid]
        return shared

    # ------------------------------------------------------------------ poses
    def gt_pose(self, fid: str) -> np.ndarray | None:
        """GT ``cam_from_obj`` of frame ``fid`` (``inv(f_trans)``), ``None`` when it has none.

        Raises ShowmeError for a corrupt pose file.
        """
        if fid not in self._pose_cache:
            p = self._pose_files.get(fid)
            self._pose_cache[fid] = None if p is None else invert(read_pose_matrix(p))
        return self._pose_cache[fid]

    def gt_poses(self, frames_only: bool = True, strict: bool = False) -> dict[str, np.ndarray]:
        """GT ``cam_from_obj`` of every frame that has one.

        ``frames_only`` keeps poses whose RGB frame exists. Corrupt pose files
        raise when ``strict``, else are skipped and logged in ``problems``.
        """
        out = {}
        for fid in self._pose_files:
            if frames_only and fid not in self._rgb:
                continue
            try:
                T = self.gt_pose(fid)
            except ShowmeError as e:
                if strict:
                    raise
                self._note(str(e))
                continue
            if T is not None:
                out[fid] = T
        return out

    def gt_poses_file(self) -> PosesFile:
        poses = self.gt_poses()
        return PosesFile(self.seq_id, "gt", {f: poses.get(f) for f in self.frame_ids}, True,
                         {"source": "icp_res/*/f_trans.txt"})

    # ------------------------------------------------------------------ extras
    @property
    def has_depth(self) -> bool:
        return self._depth_dir is not None

    @property
    def depth_dir(self) -> Path | None:
        return self._depth_dir

    def depth_path(self, fid: str) -> Path | None:
        if self._depth_dir is None:
            return None
        return self._depth_dir / f"{fid}{self._depth_suffix}"

    def depth(self, fid: str) -> np.ndarray | None:
        """``HxW`` float32 metres, or ``None`` when the sequence has no depth for ``fid``."""
        p = self.depth_path(fid)
        if p is None or not p.is_file():
            return None
        return read_depth(p)

    @property
    def has_masks(self) -> bool:
        return (self.path / L.MASKS_DIR).is_dir()

    def mask(self, fid: str) -> np.ndarray | None:
        """``HxW`` uint8 labels (0 bg, 1 hand, 2 object, 3 arm) or ``None`` when absent; the size of the
        frame's intrinsics (ShowmeError naming the mask when it is another)."""
        p = L.mask_path(self.path, fid)
        if not p.is_file():
            return None
        m = read_label_mask(p)
        intr = self._frame_intrinsics(fid)
        if intr is not None and (m.shape[1], m.shape[0]) != (intr.width, intr.height):
            raise self._size_error("mask", (m.shape[1], m.shape[0]), intr, p)
        return m

    def joints(self, fid: str) -> np.ndarray | None:
        """GT ``21x3`` keypoints (camera frame, metres) or ``None``."""
        p = L.joints_path(self.path, fid)
        return read_frame_joints(p) if p.is_file() else None

    def gt_joints(self) -> dict[str, np.ndarray]:
        out = {}
        for fid in L.list_frame_files(self.path / L.JOINTS_DIR, ".json"):
            out[fid] = read_frame_joints(L.joints_path(self.path, fid))
        return out

    @cached_property
    def meta(self) -> dict:
        p = self.path / L.META
        if not p.is_file():
            return {}
        try:
            data = json.loads(p.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise ShowmeError("meta.json is not valid JSON", p, "fix or delete it") from None
        return data if isinstance(data, dict) else {}

    # ------------------------------------------------------------------ meshes
    def mesh_path(self, which: str) -> Path:
        """Path of ``which`` in ``ho`` (hand+object scan), ``obj``, ``hand``.

        For ``ho`` a point-cloud reference ``homesh.ply`` is used when there is
        no ``homesh.obj`` (imported multi-view scenes)."""
        parts = {"ho": L.HO_MESH, "obj": L.OBJ_MESH, "hand": L.HAND_MESH}[which]
        p = self.path.joinpath(*parts)
        if which == "ho" and not p.is_file() and p.with_suffix(".ply").is_file():
            return p.with_suffix(".ply")
        return p

    def has_mesh(self, which: str) -> bool:
        return self.mesh_path(which).is_file()

    def ho_mesh(self) -> Geometry:
        """The hand+object GT scan, metres, in the scan frame (may be a point cloud)."""
        return load_geometry(self.mesh_path("ho"))

    def hand_mesh(self) -> Geometry:
        return load_geometry(self.mesh_path("hand"), allow_cloud=False)

    def registration(self) -> np.ndarray | None:
        """``object_pose`` of ``registration.json`` (4x4, in the mesh files' own units), or None."""
        p = self.path / L.REGISTRATION
        if not p.is_file():
            return None
        try:
            T = np.asarray(json.loads(p.read_text())["object_pose"], dtype=np.float64)
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError):
            raise ShowmeError("registration.json must be {\"object_pose\": 4x4}", p, "fix or delete it") from None
        if not is_finite_transform(T, rigid=True, tol=1e-3):
            raise ShowmeError("object_pose is not a finite rigid 4x4 matrix", p, "fix or delete it")
        return T

    def obj_mesh(self, in_scan_frame: bool = True) -> Geometry:
        """The object scan, metres; placed in the ``homesh`` frame by ``registration.json`` when asked.

        The registration is applied in the file's own units (as the release's
        scripts do), then everything is scaled to metres.
        """
        g = load_geometry(self.mesh_path("obj"), allow_cloud=False)
        T = self.registration() if in_scan_frame else None
        if T is None:
            return g
        if g.units == "mm":
            T = T.copy()
            T[:3, 3] *= 1e-3
        return g.transformed(T)

    def _note(self, line: str) -> None:
        self.problems.append(line)
        logger.warning(line)


def is_sequence_dir(path: Path) -> bool:
    return (path / L.RGB_DIR).is_dir() or (path / L.POSES_DIR).is_dir()


def open_sequence(path: str | Path, depth_root: str | Path | None = None) -> Sequence:
    """Open one sequence folder (lazy)."""
    path = Path(path)
    if not path.is_dir():
        raise ShowmeError("sequence folder not found", path, "check the path")
    if not is_sequence_dir(path):
        raise ShowmeError("not a sequence folder (no rgb/ or icp_res/ inside)", path,
                          "point at <root>/<seq_id>, or use open_dataset for the root")
    return Sequence(path, depth_root)


def open_dataset(root: str | Path, depth_root: str | Path | None = None) -> list[Sequence]:
    """Every sequence folder directly inside ``root`` (sorted by id), or ``root`` itself if it is one."""
    root = Path(root)
    if not root.is_dir():
        raise ShowmeError("dataset folder not found", root, "check the path")
    if is_sequence_dir(root):
        return [Sequence(root, depth_root)]
    seqs = [Sequence(p, depth_root) for p in sorted(root.iterdir()) if p.is_dir() and is_sequence_dir(p)]
    if not seqs:
        raise ShowmeError("no sequence folders (with rgb/ or icp_res/) inside", root,
                          "point at the dataset root that holds <seq_id>/rgb/")
    return seqs
