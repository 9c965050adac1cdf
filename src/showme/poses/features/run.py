"""Extracting and matching the features of a sequence's frames, cached on disk.

Features are cached one file per frame (``<cache>/<extractor>-<digest>/<frame>.npz``) and the matches
of a matcher one file per matcher and pair set (``.../matches-<matcher>-<digest>.npz``), the digest
over every setting that changes them (the extractor's, the image preparation's, the mask's, and for
a frame the size and time of its prepared image and mask), so a rerun, or another matcher on the same
features, extracts nothing again. A cache file that does not read is computed again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from showme.log import logger, progress
from showme.poses.features.base import Extractor, Features, Matcher, inside_mask
from showme.reuse import cache_path, cached


def _read_rgb(path: Path) -> np.ndarray:
    import cv2

    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        from showme.errors import ShowmeError

        raise ShowmeError("the prepared frame does not read", path, "rerun with --force")
    return np.ascontiguousarray(bgr[..., ::-1])


def _read_mask(path: Path) -> np.ndarray | None:
    import cv2

    if not path.is_file():
        return None
    m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    return None if m is None else m > 0


def _stamp(path: Path) -> list:
    st = path.stat() if path.is_file() else None
    return [None, None] if st is None else [st.st_size, st.st_mtime_ns]


def crop_box(mask: np.ndarray | None, shape: tuple[int, int], margin: int = 16) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)``: the bounding box of ``mask`` grown by ``margin`` pixels, within the image
    (the whole image when there is no mask or it is empty)."""
    h, w = shape
    if mask is None or not mask.any():
        return 0, 0, w, h
    ys, xs = np.nonzero(mask)
    return (max(0, int(xs.min()) - margin), max(0, int(ys.min()) - margin),
            min(w, int(xs.max()) + 1 + margin), min(h, int(ys.max()) + 1 + margin))


#: a hand-object crop whose longer side is under this many pixels is enlarged to it, at most twice
#: (the networks detect on a 1/8 grid; COLMAP's SIFT likewise starts an octave above the image)
MIN_CROP_PX = 640


def extract_in_mask(extractor: Extractor, rgb: np.ndarray, mask: np.ndarray | None, max_num: int,
                    min_crop_px: int = MIN_CROP_PX) -> Features:
    """The extractor's features of ``rgb`` (``HxWx3`` uint8) on the pixels of ``mask`` (``HxW`` bool or
    ``None``), at most ``max_num``: extracted on the mask's bounding box only (faster, and the
    networks' top-k is spent on the hand-object), enlarged up to twice when it is small, in the frame's
    pixel coordinates."""
    import cv2

    x0, y0, x1, y1 = crop_box(mask, rgb.shape[:2])
    if x1 - x0 < 32 or y1 - y0 < 32:  # too small for the networks: nothing to describe
        d = extractor.extract(np.zeros((32, 32, 3), np.uint8)).descriptors.shape[1]
        return Features(np.zeros((0, 2), np.float32), np.zeros(0, np.float32), np.zeros((0, d), np.float32),
                        (rgb.shape[1], rgb.shape[0]))
    crop = np.ascontiguousarray(rgb[y0:y1, x0:x1])
    scale = float(np.clip(min_crop_px / max(crop.shape[:2]), 1.0, 2.0)) if mask is not None else 1.0
    if scale > 1.0:
        crop = cv2.resize(crop, (round(crop.shape[1] * scale), round(crop.shape[0] * scale)),
                          interpolation=cv2.INTER_CUBIC)
    f = extractor.extract(crop)
    kp = (f.keypoints + 0.5) / np.float32(scale) - 0.5 + np.float32([x0, y0])
    f = Features(kp.astype(np.float32), f.scores, f.descriptors, (rgb.shape[1], rgb.shape[0]))
    return inside_mask(f, mask, max_num)


def extract_features(extractor: Extractor, img_dir: Path, mask_dir: Path | None, names: list[str], cache: Path,
                     key: dict, max_num: int) -> list[Features]:
    """The features of each image ``img_dir/<name>`` inside its mask ``mask_dir/<name>.png`` (when there
    is one), cached under ``cache``."""
    folder = cache_path(cache, extractor.name, [extractor.settings_dict(), key, max_num, MIN_CROP_PX], "", sep="-")
    folder.mkdir(parents=True, exist_ok=True)
    out, computed = [], 0
    for name in progress(names, f"{extractor.name} features"):
        img, mask_path = Path(img_dir) / name, (Path(mask_dir) / f"{name}.png" if mask_dir is not None else None)
        path = cache_path(folder, Path(name).stem, [_stamp(img), _stamp(mask_path) if mask_path else None], ".npz",
                          sep="-")

        def compute(img=img, mask_path=mask_path) -> Features:
            nonlocal computed
            computed += 1
            return extract_in_mask(extractor, _read_rgb(img), _read_mask(mask_path) if mask_path else None, max_num)

        out.append(cached(path, compute, Features.load, lambda f, tmp: f.save(tmp), f"{extractor.name} features"))
    logger.info("%s features: %d frames extracted, %d from the cache", extractor.name, computed, len(names) - computed)
    return out


def match_features(matcher: Matcher, features: list[Features], names: list[str], pairs: list[tuple[int, int]],
                   cache: Path, extractor: Extractor) -> dict[tuple[int, int], np.ndarray]:
    """``{(k, l): Mx2 indices}`` for each pair of frame indices, cached under ``cache``."""
    if matcher.accepts and extractor.name not in matcher.accepts:
        from showme.errors import ShowmeError

        raise ShowmeError(f"the matcher '{matcher.name}' is trained for {', '.join(matcher.accepts)} features, "
                          f"not {extractor.name}", None, "pick a backend that pairs them (showme poses --help)")
    key = [matcher.name, matcher.settings_dict(), [(names[k], names[l]) for k, l in pairs],
           [len(f) for f in features], [float(f.scores.sum()) for f in features]]
    path = cache_path(cache, f"matches-{extractor.name}-{matcher.name}", key, ".npz", sep="-")

    def compute() -> dict[tuple[int, int], np.ndarray]:
        return {(k, l): matcher.match(features[k], features[l])
                for k, l in progress(pairs, f"{matcher.name} matching, {len(pairs)} pairs")}

    def load(p: Path) -> dict[tuple[int, int], np.ndarray]:
        with np.load(p) as z:
            return {(k, l): z[f"{k}_{l}"] for k, l in pairs}

    def save(matches: dict, tmp: Path) -> None:
        np.savez(tmp, **{f"{k}_{l}": m for (k, l), m in matches.items()})

    return cached(path, compute, load, save, f"{matcher.name} matches")
