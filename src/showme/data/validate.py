"""Checking a sequence or a dataset: every problem, with the file it is in.

A problem is something a reader or a method will trip on (a corrupt image, a
pose that is not a rigid matrix, a mask of the wrong size). Frames without a
pose are normal in the release and are reported as notes, not problems.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from showme.data import layout as L
from showme.data.images import image_size, read_depth, read_label_mask, read_rgb
from showme.data.sequence import Sequence, open_dataset, read_pose_matrix
from showme.errors import ShowmeError
from showme.log import progress


@dataclass
class ValidationReport:
    """Problems (file, message) and notes of one sequence."""

    seq_id: str
    path: Path
    problems: list[tuple[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def add(self, path: Path | str, message: str, fix: str = "") -> None:
        self.problems.append((str(path), message + (f"; fix: {fix}" if fix else "")))

    def has(self, path: Path | str) -> bool:
        """Whether a problem of ``path`` is already listed."""
        return any(f == str(path) for f, _ in self.problems)

    def add_error(self, err: ShowmeError) -> None:
        self.problems.append((str(err.path) if err.path else str(self.path), err.problem +
                              (f"; fix: {err.fix}" if err.fix else "")))


def validate_sequence(seq: Sequence, decode_images: bool = True) -> ValidationReport:
    """Check every file of ``seq``. ``decode_images`` fully decodes each frame
    (slower, finds truncated PNGs); otherwise only headers are read."""
    rep = ValidationReport(seq.seq_id, seq.path)
    if not (seq.path / L.RGB_DIR).is_dir():
        rep.add(seq.path / L.RGB_DIR, "missing rgb/ folder", "put the frames in rgb/ as <10 digits>.png")
    elif not seq.frame_ids:
        rep.add(seq.path / L.RGB_DIR, "no frames named <10 digits>.png", "name the frames 0000000000.png, ...")
    if not (seq.path / L.POSES_DIR).is_dir():
        rep.add(seq.path / L.POSES_DIR, "missing icp_res/ folder (no GT poses)",
                "add icp_res/<frame>/f_trans.txt to evaluate poses (or run `showme annotate`)")

    # intrinsics
    try:
        seq.intrinsics()
    except ShowmeError as e:
        rep.add_error(e)

    # frames
    sizes: dict[str, tuple[int, int]] = {}
    for fid in progress(seq.frame_ids, f"checking frames of {seq.seq_id}"):
        p = seq.rgb_path(fid)
        try:
            if decode_images:
                img = read_rgb(p)
                sizes[fid] = (img.shape[1], img.shape[0])
            else:
                sizes[fid] = image_size(p)
        except ShowmeError as e:
            rep.add_error(e)
    common = max(set(sizes.values()), key=list(sizes.values()).count) if sizes else None
    if sizes:
        for fid, s in sizes.items():
            if s != common:
                rep.add(seq.rgb_path(fid), f"frame is {s[0]}x{s[1]}, the others are {common[0]}x{common[1]}",
                        f"resize it to {common[0]}x{common[1]} (or delete it)")
        try:
            if not seq.has_per_frame_intrinsics:
                intr = seq.intrinsics()
                if (intr.width, intr.height) != common and seq.intrinsics_source == "intrinsics.json":
                    rep.add(seq.path / L.INTRINSICS,
                            f"intrinsics are for {intr.width}x{intr.height}, frames are {common[0]}x{common[1]}",
                            f"write the intrinsics of the {common[0]}x{common[1]} frames")
        except ShowmeError:
            pass

    # poses
    for fid, p in seq._pose_files.items():
        try:
            read_pose_matrix(p)
        except ShowmeError as e:
            rep.add_error(e)
    if seq.frames_without_pose:
        rep.notes.append(f"{len(seq.frames_without_pose)} frame(s) without a pose (normal in the release)")
    if seq.poses_without_frame:
        rep.notes.append(f"{len(seq.poses_without_frame)} pose(s) without an RGB frame (ignored)")

    # meshes
    for which, required in (("ho", True), ("obj", False), ("hand", False)):
        p = seq.mesh_path(which)
        if not p.is_file():
            if required:
                rep.add(p, "missing hand-object GT scan (needed to evaluate reconstructions)",
                        "add gt_mesh/ho/homesh.obj, or evaluate poses only")
            continue
        try:
            if which == "obj":
                seq.obj_mesh()
            else:
                from showme.data.meshes import load_geometry

                load_geometry(p, allow_cloud=which == "ho")
        except ShowmeError as e:
            rep.add_error(e)
    try:
        seq.registration()
    except ShowmeError as e:
        rep.add_error(e)

    # extras
    try:
        seq.meta
    except ShowmeError as e:
        rep.add_error(e)
    mask_ids = L.list_frame_files(seq.path / L.MASKS_DIR, ".png")
    labelled = 0
    frame_ids = set(seq.frame_ids)
    for fid in mask_ids:
        p = L.mask_path(seq.path, fid)
        try:
            m = read_label_mask(p)
            labelled += bool(np.isin(m, (L.LABEL_HAND, L.LABEL_OBJECT)).any())
            if common and (m.shape[1], m.shape[0]) != common:
                rep.add(p, f"mask is {m.shape[1]}x{m.shape[0]}, frames are {common[0]}x{common[1]}",
                        f"regenerate it at {common[0]}x{common[1]} (or delete it)")
            if fid not in frame_ids:  # the frame's file is missing, not merely unreadable (listed above)
                rep.add(p, "mask without an RGB frame", "delete the mask or add the frame")
        except ShowmeError as e:
            rep.add_error(e)
    if mask_ids and not labelled:
        rep.add(seq.path / L.MASKS_DIR, f"every mask ({len(mask_ids)}) is empty: no hand (1) or object (2) pixel",
                "regenerate the masks, or delete masks/ to let the methods estimate them")
    if seq.has_depth:
        for fid in seq.frame_ids:
            p = seq.depth_path(fid)
            if p is None or not p.is_file():
                continue
            try:
                d = read_depth(p)
                if common and (d.shape[1], d.shape[0]) != common:
                    rep.add(p, f"depth is {d.shape[1]}x{d.shape[0]}, frames are {common[0]}x{common[1]}",
                            f"write the depth at {common[0]}x{common[1]}")
            except ShowmeError as e:
                rep.add_error(e)
    for fid in L.list_frame_files(seq.path / L.JOINTS_DIR, ".json"):
        try:
            seq.joints(fid)
        except ShowmeError as e:
            rep.add_error(e)
    for p in sorted(seq.path.glob("*.json")):
        if rep.has(p):  # its reader said so already (intrinsics.json, meta.json)
            continue
        try:
            json.loads(p.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            rep.add(p, "not valid JSON", "fix or delete the file")
    return rep


def validate_path(path: str | Path, decode_images: bool = True,
                  depth_root: str | Path | None = None) -> list[ValidationReport]:
    """Validate one sequence folder or every sequence of a dataset root."""
    try:
        seqs = open_dataset(path, depth_root)
    except ShowmeError as e:
        rep = ValidationReport(Path(path).name, Path(path))
        rep.add_error(e)
        return [rep]
    return [validate_sequence(s, decode_images) for s in seqs]


