"""Which pixels of a hand-object mask move: a static-camera test that keeps SfM off the background.

An estimated mask (the static-background model, :mod:`showme.masks`) also covers background
where the hand-object hides it in most frames. SIFT features there are static: they agree with an
identity motion of the camera, not with the object's, and pull SfM's poses towards it (measured on
``benchmarks/bench_run.py``'s video: docs/benchmarks.md). The camera does
not move, so a background pixel looks the same in the other frames where it is visible, while a
textured pixel of the turning object does not. A mask pixel of frame ``t`` is kept when its patch
differs from the same patch of every compared frame ``s = t +- k`` (``offsets``); only frames in which
the object moved are compared (over ``moved_fraction`` of the mask's patches changed), so that frames
of a pause do not erase each other. Uniform regions of the object look static too and
are dropped with the background: SIFT finds nothing there anyway. The result is for feature
extraction only, never a silhouette.
"""

from __future__ import annotations

import numpy as np


def patch_difference(a: np.ndarray, b: np.ndarray, patch: int = 5) -> np.ndarray:
    """``HxW`` float32 mean absolute grey-level difference of the ``patch x patch`` patches of two
    ``HxW`` uint8 images."""
    import cv2

    return cv2.blur(cv2.absdiff(a, b).astype(np.float32), (patch, patch))


def moving_mask(grey: np.ndarray, t: int, mask: np.ndarray, offsets=(2, 4, 8, 16), patch: int = 5,
                static_threshold: float = 4.0, moved_fraction: float = 0.2) -> np.ndarray:
    """``HxW`` bool: the pixels of ``mask`` (frame ``t``'s hand-object mask) that look like no compared frame.

    Args:
        grey: ``T x H x W`` uint8 grey frames of the video, in order, from a static camera.
        t: the frame's index in ``grey``.
        offsets: frame offsets ``k`` compared both ways (``t - k`` and ``t + k``, where they exist).
        static_threshold: grey levels (0-255); a patch closer than this to the same patch of a compared
            frame is static.
        moved_fraction: a frame is compared only when more than this fraction of ``mask``'s patches differ
            from it by over ``static_threshold`` (the object moved between the two).
    Returns ``mask`` unchanged when no frame qualifies (a pause, or an object without texture).
    """
    mask = np.asarray(mask, bool)
    if not mask.any():
        return mask
    n = len(grey)
    closest = None
    for k in offsets:
        for s in (t - k, t + k):
            if not 0 <= s < n:
                continue
            d = patch_difference(grey[t], grey[s], patch)
            if np.mean(d[mask] > static_threshold) <= moved_fraction:
                continue
            closest = d if closest is None else np.minimum(closest, d)
    if closest is None:
        return mask
    return mask & (closest > static_threshold)
