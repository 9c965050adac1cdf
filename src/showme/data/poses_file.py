"""The poses file: one JSON file per (sequence, method) with a pose per frame.

Format (``showme.poses``, version 1)::

    {
      "format": "showme.poses", "version": 1,
      "sequence": "20220705173214",          # the sequence id it belongs to
      "method": "sfm",                       # registry name of the estimator
      "convention": "cam_from_obj",          # 4x4 maps object(scan) -> camera
      "metric_scale": false,                 # true: metres; false: unknown scale
      "settings": {...},                     # everything that produced it
      "poses": {"0000000000": [[4x4]], "0000000001": null, ...},
      "info": {...}                          # optional per-method extras
    }

Frames are keyed by the 10-digit frame index; ``null`` is a frame without
an estimate. The GT poses of a sequence (``icp_res/*/f_trans.txt``, which
store ``obj_from_cam``) are written in the same format by
:func:`showme.data.sequence.Sequence.gt_poses_file`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from showme.data.layout import is_frame_id
from showme.errors import ShowmeError
from showme.geometry.transforms import is_finite_transform

FORMAT = "showme.poses"
VERSION = 1


@dataclass
class PosesFile:
    """Per-frame ``cam_from_obj`` poses (``4x4`` or ``None``) of one sequence by one method."""

    sequence: str
    method: str
    poses: dict[str, np.ndarray | None]
    metric_scale: bool
    settings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def num_estimated(self) -> int:
        return sum(T is not None for T in self.poses.values())

    def to_json(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "sequence": self.sequence,
            "method": self.method,
            "convention": "cam_from_obj",
            "metric_scale": bool(self.metric_scale),
            "settings": self.settings,
            "poses": {
                fid: (None if T is None else np.asarray(T, dtype=float).round(12).tolist())
                for fid, T in sorted(self.poses.items())
            },
            "info": self.info,
        }


def write_poses(path: str | Path, poses: PosesFile) -> Path:
    """Write a poses file (atomically: a temporary file renamed into place)."""
    from showme.outputs import write_json

    return write_json(path, poses.to_json())


def read_poses(path: str | Path, expected_sequence: str | None = None) -> PosesFile:
    """Read and check a poses file.

    Raises:
        ShowmeError: missing or corrupt file, wrong format, a frame key that is
            not a 10-digit index, a matrix that is not a finite rigid 4x4, or
            (when ``expected_sequence`` is given) a file of another sequence.
    """
    path = Path(path)
    if not path.is_file():
        raise ShowmeError("poses file not found", path, "run `showme poses` first or check the path")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ShowmeError("poses file is not valid JSON", path, "regenerate it with `showme poses`") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("poses"), dict):
        raise ShowmeError("not a showme poses file (needs \"format\": \"showme.poses\" and a \"poses\" object)", path,
                          "write it with showme.data.poses_file.write_poses")
    seq = str(data.get("sequence", ""))
    if expected_sequence is not None and seq != expected_sequence:
        raise ShowmeError(f"poses file is for sequence '{seq}', not '{expected_sequence}'", path,
                          "pass the poses file of this sequence")
    poses: dict[str, np.ndarray | None] = {}
    for fid, M in data["poses"].items():
        if not is_frame_id(fid):
            raise ShowmeError(f"frame key '{fid}' is not a 10-digit frame index", path, "key frames like 0000000042")
        if M is None:
            poses[fid] = None
            continue
        try:
            T = np.asarray(M, dtype=np.float64)
        except (TypeError, ValueError):
            T = np.zeros(0)
        if not is_finite_transform(T, rigid=True, tol=1e-3):
            raise ShowmeError(f"frame {fid}: pose is not a finite rigid 4x4 matrix", path,
                              "write null for a frame without an estimate")
        poses[fid] = T
    return PosesFile(seq, str(data.get("method", "")), poses, bool(data.get("metric_scale", False)),
                     dict(data.get("settings") or {}), dict(data.get("info") or {}))
