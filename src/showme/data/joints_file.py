"""Hand keypoints: the per-frame GT files of a sequence and the per-method joints file.

GT per frame (``joints/<id>.json`` in a sequence)::

    {"joints": [[x, y, z] x 21], "frame": "camera", "units": "m"}

Joints file of a method (``showme.joints``, version 1), one per sequence::

    {"format": "showme.joints", "version": 1, "sequence": "...", "method": "...",
     "frame": "camera", "units": "m", "settings": {...},
     "joints": {"0000000000": [[x, y, z] x 21] | null, ...},
     "joints_2d": {"0000000000": [[u, v] x 21] | null, ...}}     # optional, pixels

Keypoint order: wrist, then thumb, index, middle, ring, little finger, each
from base to tip (the usual 21-point order of MediaPipe / MANO-21).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from showme.data.layout import is_frame_id
from showme.errors import ShowmeError

FORMAT = "showme.joints"
VERSION = 1
NUM_JOINTS = 21
JOINT_NAMES = ["wrist"] + [
    f"{finger}_{k}" for finger in ("thumb", "index", "middle", "ring", "little") for k in (1, 2, 3, 4)
]


@dataclass
class JointsFile:
    """Per-frame 21x3 camera-frame keypoints (metres) or ``None`` (no detection)."""

    sequence: str
    method: str
    joints: dict[str, np.ndarray | None]
    joints_2d: dict[str, np.ndarray | None] = field(default_factory=dict)
    settings: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        def enc(d):
            return {k: (None if v is None else np.asarray(v, float).round(9).tolist()) for k, v in sorted(d.items())}

        out = {"format": FORMAT, "version": VERSION, "sequence": self.sequence, "method": self.method,
               "frame": "camera", "units": "m", "settings": self.settings, "joints": enc(self.joints)}
        if self.joints_2d:
            out["joints_2d"] = enc(self.joints_2d)
        return out


def check_joints(arr, path: Path, where: str) -> np.ndarray:
    """A finite ``21x3`` float array, or a ShowmeError naming ``path``."""
    try:
        J = np.asarray(arr, dtype=np.float64)
    except (TypeError, ValueError):
        J = np.zeros(0)
    if J.shape != (NUM_JOINTS, 3) or not np.all(np.isfinite(J)):
        raise ShowmeError(f"{where}: expected 21 finite [x, y, z] keypoints, got shape {J.shape}", path,
                          "write 21 keypoints in metres, camera frame")
    if np.abs(J).max() > 20.0:
        raise ShowmeError(f"{where}: keypoints more than 20 m away: probably millimetres", path,
                          "store keypoints in metres")
    return J


def write_joints(path: str | Path, jf: JointsFile) -> Path:
    """Write a joints file (atomically: a temporary file renamed into place)."""
    from showme.outputs import write_json

    return write_json(path, jf.to_json())


def read_joints(path: str | Path, expected_sequence: str | None = None) -> JointsFile:
    """Read and check a method's joints file (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise ShowmeError("joints file not found", path, "check the path")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ShowmeError("joints file is not valid JSON", path, "regenerate it") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("joints"), dict):
        raise ShowmeError("not a showme joints file (needs \"format\": \"showme.joints\" and a \"joints\" object)",
                          path, "write it with showme.data.joints_file.write_joints")
    seq = str(data.get("sequence", ""))
    if expected_sequence is not None and seq != expected_sequence:
        raise ShowmeError(f"joints file is for sequence '{seq}', not '{expected_sequence}'", path,
                          "pass the joints file of this sequence")
    joints: dict[str, np.ndarray | None] = {}
    for fid, J in data["joints"].items():
        if not is_frame_id(fid):
            raise ShowmeError(f"frame key '{fid}' is not a 10-digit frame index", path, "key frames like 0000000042")
        joints[fid] = None if J is None else check_joints(J, path, f"frame {fid}")
    j2d = {}
    for fid, J in (data.get("joints_2d") or {}).items():
        j2d[fid] = None if J is None else np.asarray(J, dtype=np.float64)
    return JointsFile(seq, str(data.get("method", "")), joints, j2d, dict(data.get("settings") or {}))


def read_frame_joints(path: Path) -> np.ndarray:
    """Read a sequence's GT ``joints/<id>.json`` (an object with "joints", or a bare list)."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ShowmeError("joints file not found", path, "check the path") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ShowmeError("joints file is not valid JSON", path, "rewrite it as {\"joints\": 21x3}") from None
    arr = data.get("joints") if isinstance(data, dict) else data
    return check_joints(arr, Path(path), "joints")
