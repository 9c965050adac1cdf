"""Camera intrinsics of a sequence: ``intrinsics.json`` or the release's fixed camera."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from showme.errors import ShowmeError
from showme.geometry.camera import Intrinsics

#: The RealSense L515 camera of the whole SHOWMe release (1280x720); the
#: release stores no intrinsics file.
SHOWME_INTRINSICS = Intrinsics(fx=899.783, fy=900.019, cx=653.768, cy=362.143, width=1280, height=720)


def showme_intrinsics(width: int = 1280, height: int = 720) -> Intrinsics:
    """The release camera, scaled to ``width x height``."""
    if (width, height) == (SHOWME_INTRINSICS.width, SHOWME_INTRINSICS.height):
        return SHOWME_INTRINSICS
    return SHOWME_INTRINSICS.scaled(width, height)


def _parse_K(obj, path: Path, where: str) -> np.ndarray:
    try:
        K = np.asarray(obj, dtype=np.float64)
    except (TypeError, ValueError):
        K = np.zeros(0)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ShowmeError(f"{where}: 'K' is not a finite 3x3 matrix with positive focal lengths", path,
                          "write K as [[fx,0,cx],[0,fy,cy],[0,0,1]] in pixels")
    return K


def read_intrinsics(path: Path) -> tuple[Intrinsics | None, dict[str, Intrinsics]]:
    """Read ``intrinsics.json``: ``(shared, per_frame)``, one of them empty/None.

    Shared form: ``{"width", "height", "K"}``. Per-frame form:
    ``{"per_frame": {"0000000000": {"K", "width"?, "height"?}, ...}, "width"?, "height"?}``.
    """
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ShowmeError("intrinsics file not found", path, "check the path") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ShowmeError(f"not valid JSON ({e.__class__.__name__})", path,
                          "rewrite it as {\"width\", \"height\", \"K\"}") from None
    if not isinstance(data, dict):
        raise ShowmeError("expected a JSON object", path, "write {\"width\", \"height\", \"K\"}")
    if "per_frame" in data:
        per = {}
        for fid, entry in dict(data["per_frame"]).items():
            K = _parse_K(entry.get("K"), path, f"per_frame[{fid}]")
            w = int(entry.get("width", data.get("width", 0)))
            h = int(entry.get("height", data.get("height", 0)))
            if w <= 0 or h <= 0:
                raise ShowmeError(f"per_frame[{fid}] has no width/height", path, "add \"width\" and \"height\"")
            per[fid] = Intrinsics.from_K(K, w, h)
        return None, per
    K = _parse_K(data.get("K"), path, "intrinsics")
    try:
        w, h = int(data["width"]), int(data["height"])
    except (KeyError, TypeError, ValueError):
        raise ShowmeError("missing 'width' or 'height'", path, "add the image size in pixels") from None
    return Intrinsics.from_K(K, w, h), {}


def write_intrinsics(path: Path, shared: Intrinsics | None = None, per_frame: dict[str, Intrinsics] | None = None):
    """Write ``intrinsics.json`` in the shared or the per-frame form."""
    if (shared is None) == (per_frame is None):
        raise ValueError("give exactly one of shared / per_frame")
    if shared is not None:
        data = shared.to_json()
    else:
        data = {"per_frame": {fid: intr.to_json() for fid, intr in sorted(per_frame.items())}}
    from showme.outputs import write_text

    write_text(path, json.dumps(data, indent=1))  # whole or not at all
