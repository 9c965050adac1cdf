"""The static-background model of a fixed-camera video: the per-pixel background (the median, repaired
where the hand-object covers a pixel in many frames: :mod:`showme.masks.static_background`), the
sleeve colour, and per frame the difference mask refined by GrabCut.

A pixel is foreground when its colour is far from the background, minus the sleeve (pixels near the
sleeve colour, given or estimated as the dominant colour of the foreground where it meets the image
border; with ``sleeve_chroma_tol`` over 0, also pixels of a coloured sleeve's chromaticity in its shades:
:func:`sleeve_like`, off by default: the methods' ``sleeve_shades`` setting; see :class:`BackgroundModel`),
cleaned by a morphological opening, keeping the largest connected component; then refined per frame by
GrabCut around it (the difference mask as probable foreground, its eroded core as sure foreground, a band
around it as probable background, the rest as sure background).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from showme.data.sequence import Sequence
from showme.errors import ShowmeError
from showme.masks.components import largest_component


#: :func:`sleeve_like`'s chromaticity tolerance as measured (``benchmarks/bench_masks.py --sleeve``) and the
#: shades of the sleeve's brightness it accepts
SLEEVE_CHROMA_TOL = 0.05
SLEEVE_SHADES = (0.3, 1.6)


@dataclass
class BackgroundModel:
    """The static background (``HxWx3`` float32 RGB) and the sleeve colour (RGB) removed from the foreground;
    ``unknown``: the pixels whose background was never seen, foreground in every frame."""

    background: np.ndarray
    sleeve_rgb: np.ndarray | None
    threshold: float = 30.0
    sleeve_threshold: float = 45.0
    refine: bool = True
    info: dict = field(default_factory=dict)
    unknown: np.ndarray | None = None  # HxW bool: background never seen there; always foreground
    # the sleeve's shades (sleeve_like) left out too when over 0 (SLEEVE_CHROMA_TOL measured; the methods'
    # `sleeve_shades` setting): the masks' mean IoU on the bench 0.885 -> 0.978; with sfm's moving-pixel filter
    # off too, the bench's background-mask route 74.7 -> 80.6% with the depth's scale (39.6 -> 50.0% RGB only),
    # but bench_run.py's video 2.14 -> 2.67 degrees and 437 -> 677 s (its SfM needs every pair); off by default
    # (docs/benchmarks.md, 2026-12-24)
    sleeve_chroma_tol: float = 0.0
    sleeve_brightness_range: tuple[float, float] = SLEEVE_SHADES

    def mask(self, rgb: np.ndarray) -> np.ndarray:
        img = rgb.astype(np.float32)
        not_sleeve = None
        if self.sleeve_rgb is not None:
            not_sleeve = ~sleeve_like(img, self.sleeve_rgb, self.sleeve_threshold, self.sleeve_chroma_tol,
                                      self.sleeve_brightness_range)
        m = self.difference_mask(img, not_sleeve)
        if self.refine:
            m = grabcut_refine(rgb, m)
            if not_sleeve is not None:
                m = largest_component(m & not_sleeve)
        return m

    def difference_mask(self, img: np.ndarray, not_sleeve: np.ndarray | None = None) -> np.ndarray:
        """``HxW`` bool: far from the background (and, given ``not_sleeve``, from the sleeve colour), opened,
        largest component; ``img`` ``HxWx3`` float32."""
        import cv2

        fg = np.linalg.norm(img - self.background, axis=2) > self.threshold
        if self.unknown is not None:
            fg |= self.unknown
        if not_sleeve is not None:
            fg &= not_sleeve
        fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        return largest_component(fg > 0)


#: a sleeve colour this far (in chromaticity, r + g + b = 1) from grey is coloured: its shades keep its
#: chromaticity, which a grey, black or white one's do not show reliably
COLOURED_SLEEVE = 0.12


def sleeve_like(img: np.ndarray, sleeve_rgb: np.ndarray, threshold: float, chroma_tol: float = SLEEVE_CHROMA_TOL,
                shades: tuple[float, float] = SLEEVE_SHADES) -> np.ndarray:
    """``HxW`` bool: the pixels of ``img`` (``HxWx3`` float32 RGB, 0-255) that look like the sleeve.

    A pixel within ``threshold`` (RGB distance) of ``sleeve_rgb``; and, for a coloured sleeve
    (:data:`COLOURED_SLEEVE`), one whose chromaticity is within ``chroma_tol`` of the sleeve's and whose
    brightness (R + G + B) is ``shades`` times the sleeve's: a forearm is a cylinder under the light, its
    side away from the light darker than the colour estimated where it enters the image by more than
    ``threshold`` (measured on the bench: 3-40% of the hand-object's area was sleeve in the masks with
    the RGB distance alone, none with the chromaticity: ``benchmarks/bench_masks.py``). ``chroma_tol`` 0:
    the RGB distance alone.
    """
    sleeve = np.asarray(sleeve_rgb, np.float32)
    near = np.linalg.norm(img - sleeve, axis=2) <= threshold
    total = float(sleeve.sum())
    if chroma_tol <= 0 or total <= 0 or np.linalg.norm(sleeve / total - 1.0 / 3.0) < COLOURED_SLEEVE:
        return near
    brightness = img.sum(axis=2)
    chroma = img / np.maximum(brightness, 1.0)[..., None]
    same_colour = np.linalg.norm(chroma - sleeve / total, axis=2) <= chroma_tol
    in_shade = (brightness >= shades[0] * total) & (brightness <= shades[1] * total)
    return near | (same_colour & in_shade)


def grabcut_refine(rgb: np.ndarray, mask: np.ndarray, band: int = 25, iterations: int = 3) -> np.ndarray:
    """Refine a rough foreground ``mask`` (``HxW`` bool) of ``rgb`` by GrabCut in a box around it.

    The mask is probable foreground and its core (eroded 4 px) sure foreground; a ``band``-pixel ring
    around it probable background; the rest of the box (3 ``band`` around the mask) sure background.
    Returns the largest component of GrabCut's foreground (the mask itself when it is tiny).
    """
    import cv2

    h, w = mask.shape
    ys, xs = np.nonzero(mask)
    if len(ys) < 50:
        return mask
    y0, y1 = max(0, ys.min() - 3 * band), min(h, ys.max() + 3 * band + 1)
    x0, x1 = max(0, xs.min() - 3 * band), min(w, xs.max() + 3 * band + 1)
    crop = np.ascontiguousarray(rgb[y0:y1, x0:x1, ::-1])
    mc = mask[y0:y1, x0:x1].astype(np.uint8)

    def disc(r):
        return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))

    labels = np.full(mc.shape, cv2.GC_BGD, np.uint8)
    labels[cv2.dilate(mc, disc(band)) > 0] = cv2.GC_PR_BGD
    labels[mc > 0] = cv2.GC_PR_FGD
    labels[cv2.erode(mc, disc(4)) > 0] = cv2.GC_FGD
    bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
    # GrabCut's colour models start from OpenCV's global random generator: seeded here, a frame's mask is the
    # same whatever ran before it in the process (unseeded, a second run in one process got other masks)
    cv2.setRNGSeed(0)
    try:
        cv2.grabCut(crop, labels, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
    except cv2.error:  # degenerate colour models (a flat crop): keep the difference mask
        return mask
    out = np.zeros_like(mask)
    out[y0:y1, x0:x1] = (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)
    return largest_component(out)


BACKGROUND_ESTIMATORS = ("modes", "median")


def fit_background(seq: Sequence, samples: int = 60, sleeve_rgb=None, estimator: str = "modes",
                   sleeve_shades: bool = False) -> BackgroundModel:
    """The background model of ``seq`` from ``samples`` evenly spaced frames; ``sleeve_shades``: its masks
    drop the sleeve's shades too (``sleeve_chroma_tol`` :data:`SLEEVE_CHROMA_TOL`, see :class:`BackgroundModel`).

    ``estimator``: ``modes`` (the median, repaired where the hand-object covers a pixel in many frames:
    :func:`showme.masks.static_background.static_background`) or ``median`` (the per-pixel median alone).
    """
    if estimator not in BACKGROUND_ESTIMATORS:
        raise ShowmeError(f"unknown background estimator '{estimator}'", None,
                          f"use one of {', '.join(BACKGROUND_ESTIMATORS)}")
    ids = seq.frame_ids
    if len(ids) < 5:
        raise ShowmeError(f"only {len(ids)} frames: too few for a background model", seq.path / "rgb",
                          "give masks (masks/*.png) or use --masks gt")
    pick = [ids[int(i)] for i in np.linspace(0, len(ids) - 1, min(samples, len(ids)))]
    stack = np.stack([seq.rgb(f) for f in pick]).astype(np.float32)
    threshold = BackgroundModel.threshold
    if estimator == "modes":  # the median, repaired (static_background takes the median itself)
        from showme.masks.static_background import static_background

        bg, unknown, info = static_background(stack, threshold)
    else:
        bg, unknown, info = np.median(stack, axis=0), None, {}
    model = BackgroundModel(bg, None if sleeve_rgb is None else np.asarray(sleeve_rgb, np.float32),
                            threshold=threshold, info=info, unknown=unknown,
                            sleeve_chroma_tol=SLEEVE_CHROMA_TOL if sleeve_shades else 0.0)
    if sleeve_rgb is None:
        model.sleeve_rgb = estimate_sleeve_color(stack, bg, model.threshold)
    moving = np.mean([np.mean(np.linalg.norm(f - bg, axis=2) > model.threshold) for f in stack])
    if moving < 0.002:
        raise ShowmeError("the frames hardly change: nothing moves in front of the camera", seq.path / "rgb",
                          "film the hand turning the object, or give masks")
    return model


def estimate_sleeve_color(frames: np.ndarray, bg: np.ndarray, threshold: float) -> np.ndarray | None:
    """The median colour of foreground pixels on the image border (where the forearm enters)."""
    border = np.zeros(bg.shape[:2], bool)
    border[:4], border[-4:], border[:, :4], border[:, -4:] = True, True, True, True
    cols = []
    for f in frames:
        fg = (np.linalg.norm(f - bg, axis=2) > threshold) & border
        if fg.sum() > 10:
            cols.append(f[fg])
    if not cols:
        return None
    return np.median(np.concatenate(cols), axis=0).astype(np.float32)
