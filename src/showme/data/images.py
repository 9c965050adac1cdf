"""Reading frame images (RGB, label masks, depth) with errors that name the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from showme.errors import ShowmeError
from showme.outputs import atomic_output


def image_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` from the file header only (no pixel decoding)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            return im.size
    except FileNotFoundError:
        raise ShowmeError("image not found", path, "check the sequence folder") from None
    except (UnidentifiedImageError, OSError):
        raise ShowmeError("not a readable image", path, "re-export the frame as PNG or delete it") from None


def read_rgb(path: Path) -> np.ndarray:
    """``HxWx3`` uint8 RGB (grey and alpha images converted)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            return np.asarray(im.convert("RGB"))
    except FileNotFoundError:
        raise ShowmeError("frame not found", path, "check the sequence folder") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError):
        raise ShowmeError("corrupt or unreadable image", path, "re-export the frame as PNG or delete it") from None


def read_label_mask(path: Path) -> np.ndarray:
    """``HxW`` uint8 labels: 0 background, 1 hand, 2 object, 3 arm."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            arr = np.asarray(im)
    except FileNotFoundError:
        raise ShowmeError("mask not found", path, "render the masks first") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError):
        raise ShowmeError("corrupt or unreadable mask", path, "regenerate the mask") from None
    if arr.ndim == 3:
        arr = arr[..., 0]
    if arr.max(initial=0) > 3:
        raise ShowmeError(f"mask has label {int(arr.max())}, only 0-3 are allowed", path,
                          "write labels 0 background, 1 hand, 2 object, 3 arm")
    return arr.astype(np.uint8)


def write_png(path: Path, arr: np.ndarray, compress_level: int = 6) -> Path:
    """Write a uint8 ``HxW`` or ``HxWx3`` array as PNG (deterministic bytes; level 1 is fast, 9 small), whole
    or not at all (written under a temporary name and renamed)."""
    from PIL import Image

    path = Path(path)
    with atomic_output(path) as tmp:
        Image.fromarray(np.ascontiguousarray(arr)).save(tmp, format="PNG", optimize=False, compress_level=compress_level)
    return path


def read_depth(path: Path) -> np.ndarray:
    """``HxW`` float32 depth in metres (0 = no measurement).

    Accepts the release's ``*.xyz.npz`` (key ``arr_0``: ``HxWx3`` point map,
    z = depth) and this project's ``*.npz`` (key ``depth``: ``HxW``). A map
    whose median valid value exceeds 10 is taken to be in millimetres.
    """
    try:
        with np.load(path) as z:
            if "depth" in z.files:
                d = np.asarray(z["depth"], dtype=np.float32)
            elif "arr_0" in z.files:
                a = np.asarray(z["arr_0"])
                d = (a[..., 2] if a.ndim == 3 else a).astype(np.float32)
            else:
                raise ShowmeError(f"depth file has keys {z.files}, expected 'arr_0' or 'depth'", path,
                                  "save the depth under key 'depth' (HxW metres)")
    except FileNotFoundError:
        raise ShowmeError("depth file not found", path, "check the depth folder") from None
    except (OSError, ValueError, EOFError) as e:
        raise ShowmeError(f"corrupt depth file ({e.__class__.__name__})", path, "regenerate or delete it") from None
    if d.ndim != 2:
        raise ShowmeError(f"depth has shape {d.shape}, expected HxW or HxWx3", path, "save an HxW map in metres")
    d = np.where(np.isfinite(d), d, 0.0).astype(np.float32)
    valid = d[d > 0]
    if valid.size and float(np.median(valid)) > 10.0:
        d = d * 1e-3
    return d
