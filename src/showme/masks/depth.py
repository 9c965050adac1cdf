"""Hand-object masks from depth (the SHOWMe recipe), one frame at a time.

The foreground is the nearest depth cluster (a near/far band, found automatically from the depth
histogram, or given); the arm is removed by colour distance to the sleeve colour (given, or estimated
as the median colour of the foreground where it meets the image border, where the forearm enters);
small specks are opened away, small holes (depth drop-outs) filled, and the largest connected
component kept. Sleeve colour is judged on chromaticity, which shading does not change. The mask is
in RGB pixels, which are aligned with the depth, so it applies to both.

``showme annotate segment`` (:mod:`showme.annotate.segment`) writes these masks as
``seg/<fid>.png`` (0 background, 1 hand-object, 3 arm/sleeve); :func:`read_segmentation` reads them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from showme.data.sequence import Sequence
from showme.masks.components import largest_component

SEG_DIR = "seg"
SEG_HAND_OBJECT, SEG_ARM = 1, 3


@dataclass
class SegmentConfig:
    """Settings of the depth segmentation.

    Attributes:
        near_m, far_m: the depth band (metres); ``None`` = automatic per frame: the first depth cluster
            from the camera, cut at the first gap of ``gap_m`` or at ``max_extent_m`` behind its start.
        bin_m: histogram bin of the automatic band (metres).
        min_cluster_fraction: a bin belongs to a cluster when it holds this fraction of the valid pixels.
        sleeve_rgb: the sleeve colour (RGB 0-255); ``None`` = estimated from the frames.
        sleeve_threshold: a pixel is sleeve when the Mahalanobis distance of its chromaticity to the
            sleeve colour model is below this (3: an object a little off the sleeve's hue, the bench's
            orange bottle beside an orange sleeve, is not cut away; docs/benchmarks.md, 2026-12-22).
        fill_holes_px: interior holes up to this area (pixels) are filled (depth drop-outs).
        min_pixels: a frame whose mask is smaller is reported empty.
        max_depth_m: nothing farther is foreground (a hand holds the object within arm's reach).
        max_fraction: a mask covering more of the image is reported empty (the band found the background).
        save_points: also write the back-projected cloud of every frame.
    """

    near_m: float | None = None
    far_m: float | None = None
    bin_m: float = 0.01
    gap_m: float = 0.05
    max_extent_m: float = 0.45
    min_cluster_fraction: float = 0.0005
    sleeve_rgb: tuple[float, float, float] | None = None
    sleeve_threshold: float = 3.0
    fill_holes_px: int = 400
    min_pixels: int = 200
    max_depth_m: float = 1.0
    max_fraction: float = 0.5
    save_points: bool = False


def depth_band(depth: np.ndarray, cfg: SegmentConfig) -> tuple[float, float] | None:
    """``(near, far)`` metres of the nearest depth cluster of an ``HxW`` map (``None``: no valid depth)."""
    z = depth[np.isfinite(depth) & (depth > 0) & (depth <= cfg.max_depth_m)]
    if len(z) < cfg.min_pixels:
        return None
    if cfg.near_m is not None and cfg.far_m is not None:
        return float(cfg.near_m), float(cfg.far_m)
    lo = float(z.min()) if cfg.near_m is None else float(cfg.near_m)
    z = z[z >= lo]
    counts, edges = np.histogram(z, bins=np.arange(lo, float(z.max()) + 2 * cfg.bin_m, cfg.bin_m))
    full = counts >= max(20, cfg.min_cluster_fraction * len(z))
    if not full.any():
        return None
    start = int(np.argmax(full))
    gap_bins = max(1, int(round(cfg.gap_m / cfg.bin_m)))
    last, k = start, start
    limit = start + int(np.ceil(cfg.max_extent_m / cfg.bin_m))
    while k < min(len(full), limit):
        if full[k]:
            last = k
        elif k - last >= gap_bins:
            break
        k += 1
    near = float(edges[start]) if cfg.near_m is None else float(cfg.near_m)
    far = float(edges[last + 1]) if cfg.far_m is None else float(cfg.far_m)
    return near, far


def fill_small_holes(mask: np.ndarray, max_area: int) -> np.ndarray:
    """``mask`` with its enclosed background regions of at most ``max_area`` pixels filled (the regions
    that touch the image border are never enclosed)."""
    import cv2

    inv = (~mask).astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    h, w = mask.shape
    x, y, bw, bh, area = (stats[:, k] for k in range(5))
    fill = ~((x == 0) | (y == 0) | (x + bw == w) | (y + bh == h)) & (area <= max_area)
    fill[0] = False  # label 0: the mask's own pixels
    if not fill.any():
        return mask.copy()
    return mask | fill[lab]


@dataclass
class SleeveModel:
    """The sleeve colour as a Gaussian over chromaticity ``(r, g) / (r + g + b)`` (shading-invariant),
    with the mean RGB for reports. ``mahalanobis`` ``HxW`` of an RGB image; dark pixels (sum under
    ``min_sum``) have no reliable chromaticity and are never sleeve."""

    rgb: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    min_sum: float = 60.0

    @staticmethod
    def chroma(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        img = rgb.astype(np.float32)
        s = img.sum(-1)
        return img[..., :2] / np.maximum(s, 1.0)[..., None], s

    @classmethod
    def from_pixels(cls, pixels: np.ndarray, floor: float = 0.02) -> "SleeveModel":
        c, s = cls.chroma(pixels)
        c = c[s > 60] if (s > 60).sum() > 10 else c
        mean = np.median(c, axis=0)
        dev = c - mean
        keep = np.linalg.norm(dev, axis=1) < np.quantile(np.linalg.norm(dev, axis=1), 0.8)
        cov = np.cov(dev[keep].T) if keep.sum() > 5 else np.zeros((2, 2))
        return cls(np.median(pixels, axis=0).astype(np.float32), mean, cov + floor**2 * np.eye(2))

    @classmethod
    def from_rgb(cls, rgb, std: float = 0.03) -> "SleeveModel":
        rgb = np.asarray(rgb, np.float32).reshape(1, 3)
        return cls(rgb[0], cls.chroma(rgb)[0][0], std**2 * np.eye(2))

    def mahalanobis(self, rgb: np.ndarray) -> np.ndarray:
        """``...`` distances of the ``...x3`` RGB values ``rgb`` to the sleeve colour (``inf`` where dark)."""
        c, s = self.chroma(rgb)
        d0, d1 = c[..., 0] - np.float64(self.mean[0]), c[..., 1] - np.float64(self.mean[1])
        a, b, e = np.linalg.inv(self.cov)[[0, 0, 1], [0, 1, 1]]
        m = np.sqrt(np.maximum(a * d0 * d0 + 2 * b * d0 * d1 + e * d1 * d1, 0))
        return np.where(s >= self.min_sum, m, np.inf)


def arm_mask(rgb: np.ndarray, fg: np.ndarray, sleeve: SleeveModel, threshold: float,
             min_area: int = 60) -> np.ndarray:
    """Sleeve-coloured foreground pixels (``HxW`` bool), gaps closed, pieces under ``min_area`` pixels
    dropped (a few sleeve-coloured pixels on the object are not the arm)."""
    import cv2

    cand = np.zeros_like(fg)
    cand[fg] = sleeve.mahalanobis(rgb[fg]) < threshold  # the foreground's pixels alone
    cand = cv2.morphologyEx(cand.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)) > 0
    cand &= fg
    n, lab, stats, _ = cv2.connectedComponentsWithStats(cand.astype(np.uint8), connectivity=8)
    big = np.nonzero(stats[:, cv2.CC_STAT_AREA] >= min_area)[0]
    return np.isin(lab, big[big > 0])


def segment_frame(rgb: np.ndarray, depth: np.ndarray, cfg: SegmentConfig,
                  sleeve: SleeveModel | None) -> tuple[np.ndarray, np.ndarray, tuple | None]:
    """Labels ``HxW`` uint8 (0 bg, 1 hand-object, 3 arm), the band foreground ``HxW`` bool, the band."""
    import cv2

    labels = np.zeros(depth.shape, np.uint8)
    band = depth_band(depth, cfg)
    if band is None:
        return labels, np.zeros(depth.shape, bool), None
    fg = np.isfinite(depth) & (depth >= band[0]) & (depth <= band[1])
    arm = np.zeros_like(fg) if sleeve is None else arm_mask(rgb, fg, sleeve, cfg.sleeve_threshold)
    ho = fg & ~arm
    ho = cv2.morphologyEx(ho.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0
    ho = largest_component(ho)
    ho = fill_small_holes(ho, cfg.fill_holes_px) & ~arm
    labels[arm] = SEG_ARM
    labels[ho] = SEG_HAND_OBJECT
    return labels, fg, band


def estimate_sleeve_from_depth(seq: Sequence, frames: list[str], cfg: SegmentConfig,
                               samples: int = 12) -> SleeveModel | None:
    """The sleeve colour model from the depth-foreground pixels on the image border over ``samples``
    frames (where the forearm enters the picture); ``None`` when the foreground never touches it."""
    cols = []
    for fid in [frames[int(i)] for i in np.linspace(0, len(frames) - 1, min(samples, len(frames)))]:
        depth = seq.depth(fid)
        if depth is None:
            continue
        band = depth_band(depth, cfg)
        if band is None:
            continue
        fg = np.isfinite(depth) & (depth >= band[0]) & (depth <= band[1])
        border = np.zeros_like(fg)
        border[:3], border[-3:], border[:, :3], border[:, -3:] = True, True, True, True
        if (fg & border).sum() > 20:
            cols.append(seq.rgb(fid)[fg & border].astype(np.float32))
    if not cols:
        return None
    return SleeveModel.from_pixels(np.concatenate(cols))


def read_segmentation(root: Path, fid: str) -> np.ndarray | None:
    """``HxW`` bool hand-object mask of frame ``fid`` from ``root/seg/``, ``None`` when absent."""
    from showme.data.images import read_label_mask

    p = Path(root) / SEG_DIR / f"{fid}.png"
    if not p.is_file():
        return None
    return read_label_mask(p) == SEG_HAND_OBJECT
