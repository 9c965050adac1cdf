"""Hand-object masks for stage 1 and 2, by the first source that applies.

1. ``sequence``: the sequence's own label masks (hand 1 + object 2; the arm is left out);
2. ``background``: a static-background model: the camera does not move, so the per-pixel median
   of a subset of frames is the background, repaired where the hand-object covers a pixel in many
   of them (:mod:`showme.poses.background`); a pixel is foreground when its colour is far from it,
   minus the sleeve (pixels near the sleeve colour, given or estimated as the dominant colour of
   the foreground where it meets the image border), cleaned by a morphological opening, keeping
   the largest connected component; then refined per frame by GrabCut around it (the difference
   mask as probable foreground, its eroded core as sure foreground, a band around it as probable
   background, the rest as sure background). Mean IoU against the GT masks of the 12 bench sequences
   (``benchmarks/bench_masks.py``): 0.737 with the plain median, 0.880 with the repaired one;
3. ``gt`` (only when asked): rendered from the GT scan with the GT poses (a real user has no scan);
``none`` (only when asked) uses every pixel (a static multi-camera scene, where nothing moves).

Between 1 and 2, ``depth``: the annotation pipeline's segmentation (:mod:`showme.annotate.segment`),
read from the sequence's ``seg/`` folder when ``showme annotate segment`` wrote one, else computed per
frame from the depth (the release's ``SHOWMe_depth`` tree included).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np

from showme.data.layout import LABEL_HAND, LABEL_OBJECT
from showme.data.sequence import Sequence
from showme.errors import ShowmeError
from showme.log import logger

#: a mask setting: ``auto`` (the sequence's own masks, else its depth segmentation, else the
#: static-background model) or one source by name
MaskName = Literal["auto", "sequence", "depth", "background", "gt", "none"]
MASK_SOURCES = get_args(MaskName)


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

    def mask(self, rgb: np.ndarray) -> np.ndarray:
        img = rgb.astype(np.float32)
        not_sleeve = None
        if self.sleeve_rgb is not None:
            not_sleeve = np.linalg.norm(img - self.sleeve_rgb, axis=2) > self.sleeve_threshold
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


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of a boolean ``HxW`` mask (all False when empty)."""
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros(mask.shape, bool)
    return lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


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
    try:
        cv2.grabCut(crop, labels, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
    except cv2.error:  # degenerate colour models (a flat crop): keep the difference mask
        return mask
    out = np.zeros_like(mask)
    out[y0:y1, x0:x1] = (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)
    return largest_component(out)


BACKGROUND_ESTIMATORS = ("modes", "median")


def fit_background(seq: Sequence, samples: int = 60, sleeve_rgb=None, estimator: str = "modes") -> BackgroundModel:
    """The background model of ``seq`` from ``samples`` evenly spaced frames.

    ``estimator``: ``modes`` (the median, repaired where the hand-object covers a pixel in many frames:
    :func:`showme.poses.background.static_background`) or ``median`` (the per-pixel median alone).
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
        from showme.poses.background import static_background

        bg, unknown, info = static_background(stack, threshold)
    else:
        bg, unknown, info = np.median(stack, axis=0), None, {}
    model = BackgroundModel(bg, None if sleeve_rgb is None else np.asarray(sleeve_rgb, np.float32),
                            threshold=threshold, info=info, unknown=unknown)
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


class MaskSource:
    """Hand-object masks of one sequence from the chosen source (``auto``: the first that applies)."""

    def __init__(self, seq: Sequence, source: str = "auto", sleeve_rgb=None):
        if source not in MASK_SOURCES:
            raise ShowmeError(f"unknown mask source '{source}'", None, f"use one of {', '.join(MASK_SOURCES)}")
        self.seq = seq
        if source == "auto":
            source = "sequence" if seq.has_masks else "depth" if (seq.has_depth or (seq.path / "seg").is_dir()) \
                else "background"
        if source == "depth" and not (seq.has_depth or (seq.path / "seg").is_dir()):
            raise ShowmeError("the sequence has no depth and no seg/ folder", seq.path,
                              "give the depth (or --depth-root), or use --masks background")
        if source == "sequence" and not seq.has_masks:
            raise ShowmeError("the sequence has no masks/ folder", seq.path, "use --masks background or gt")
        self.source = source
        self._bg = fit_background(seq, sleeve_rgb=sleeve_rgb) if source == "background" else None
        self._gt = None
        self._depth = None
        if source == "depth":
            from showme.annotate.segment import SegmentConfig, SleeveModel, estimate_sleeve_from_depth

            cfg = SegmentConfig()
            sleeve = None
            if not (seq.path / "seg").is_dir():
                sleeve = SleeveModel.from_rgb(sleeve_rgb) if sleeve_rgb is not None else \
                    estimate_sleeve_from_depth(seq, seq.frame_ids, cfg)
            self._depth = (cfg, sleeve)
        if source == "gt":
            self._gt = (seq.ho_mesh().mesh, seq.obj_mesh().mesh if seq.has_mesh("obj") else None)
        logger.info("%s: hand-object masks from %s", seq.seq_id, source)

    def __call__(self, fid: str) -> np.ndarray | None:
        """``HxW`` bool hand-object mask of frame ``fid`` (``None`` when the source has none for it)."""
        if self.source == "sequence":
            m = self.seq.mask(fid)
            return None if m is None else np.isin(m, (LABEL_HAND, LABEL_OBJECT))
        if self.source == "background":
            return self._bg.mask(self.seq.rgb(fid))
        if self.source == "depth":
            from showme.annotate.segment import SEG_HAND_OBJECT, read_segmentation, segment_frame

            if (self.seq.path / "seg").is_dir():
                return read_segmentation(self.seq.path, fid)
            depth = self.seq.depth(fid)
            if depth is None:
                return None
            labels, _, _ = segment_frame(self.seq.rgb(fid), depth, *self._depth)
            return labels == SEG_HAND_OBJECT
        if self.source == "none":
            return None
        from showme.data.masks import render_frame_labels

        if self.seq.gt_pose(fid) is None:
            return None
        return render_frame_labels(self.seq, fid, *self._gt) > 0
