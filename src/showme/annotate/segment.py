"""Step 1 of the annotation: hand-object segmentation from depth of every frame (:mod:`showme.masks.depth`).

Outputs (``SEG_DIR`` of the annotation root): ``seg/<fid>.png`` (0 background, 1 hand-object,
3 arm/sleeve) and, when asked, ``seg/points/<fid>.npz`` (``points``: ``Nx3`` float32 metres, camera
frame): the back-projected camera-frame point cloud that the ICP tracker fits.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from showme.data.sequence import Sequence
from showme.errors import ShowmeError
from showme.geometry.camera import depth_to_points
from showme.log import logger
from showme.masks.depth import (SEG_DIR, SEG_HAND_OBJECT, SegmentConfig, SleeveModel, estimate_sleeve_from_depth,
                                read_segmentation, segment_frame)


@dataclass
class SegmentResult:
    """Per frame: ``pixels`` (hand-object mask area) or the reason it is empty; the sleeve colour used."""

    frames: dict
    sleeve_rgb: list | None
    empty: list


def segment_sequence(seq: Sequence, out_root: Path, cfg: SegmentConfig | None = None,
                     frames: list[str] | None = None) -> SegmentResult:
    """Segment every frame of ``seq`` with depth; write ``out_root/seg/`` (see the module docstring).

    Frames without depth or with an empty mask are reported and written as empty masks; the rest are
    segmented. Raises ShowmeError when the sequence has no depth at all.
    """
    import cv2

    cfg = cfg or SegmentConfig()
    if not seq.has_depth:
        raise ShowmeError("the sequence has no depth (depth/*.npz or the SHOWMe_depth tree)", seq.path,
                          "give --depth-root, or use the background masks of showme poses")
    frames = frames or seq.frame_ids
    sleeve = None if cfg.sleeve_rgb is None else SleeveModel.from_rgb(cfg.sleeve_rgb)
    if sleeve is None:
        sleeve = estimate_sleeve_from_depth(seq, frames, cfg)
        logger.info("%s: sleeve colour %s", seq.seq_id,
                    "not found (no foreground on the image border)" if sleeve is None
                    else "estimated as RGB " + ",".join(f"{c:.0f}" for c in sleeve.rgb))
    seg_dir = Path(out_root) / SEG_DIR
    seg_dir.mkdir(parents=True, exist_ok=True)
    if cfg.save_points:
        (seg_dir / "points").mkdir(exist_ok=True)
    result = SegmentResult({}, None if sleeve is None else [round(float(c), 1) for c in sleeve.rgb], [])
    from showme.log import progress

    for fid in progress(frames, f"segmenting {seq.seq_id}", total=len(frames)):
        depth = seq.depth(fid)
        if depth is None:
            labels, band, why = np.zeros(seq.rgb(fid).shape[:2], np.uint8), None, "no depth file"
        else:
            labels, _, band = segment_frame(seq.rgb(fid), depth, cfg, sleeve)
            n = int((labels == SEG_HAND_OBJECT).sum())
            why = None if n >= cfg.min_pixels else ("no valid depth" if band is None else f"only {n} pixels")
            if n > cfg.max_fraction * labels.size:
                why = f"the depth band covers {n / labels.size:.0%} of the image (no hand-object in front)"
            if why is not None:
                labels[labels == SEG_HAND_OBJECT] = 0
        cv2.imwrite(str(seg_dir / f"{fid}.png"), labels)
        if why is not None:
            result.empty.append(fid)
            result.frames[fid] = {"empty": why}
            continue
        result.frames[fid] = {"pixels": int((labels == SEG_HAND_OBJECT).sum()),
                              "band_m": [round(band[0], 4), round(band[1], 4)]}
        if cfg.save_points:
            pts = depth_to_points(depth, seq.intrinsics(fid).K, labels == SEG_HAND_OBJECT)
            np.savez_compressed(seg_dir / "points" / f"{fid}.npz", points=pts.astype(np.float32))
    if result.empty:
        logger.warning("%s: %d frame(s) with an empty hand-object mask (skipped by the next steps): %s",
                       seq.seq_id, len(result.empty), ", ".join(result.empty[:8]) + (" ..." if len(result.empty) > 8 else ""))
    if len(result.empty) == len(frames):
        raise ShowmeError("no frame has a hand-object mask from depth", seg_dir,
                          "check the depth files, or give the band with --near/--far")
    return result


def frame_points(seq: Sequence, root: Path, fid: str) -> np.ndarray | None:
    """The hand-object camera-frame cloud ``Nx3`` (metres) of frame ``fid``: the saved one, else
    back-projected from the depth and the mask; ``None`` when the frame has no mask or no depth."""
    p = Path(root) / SEG_DIR / "points" / f"{fid}.npz"
    if p.is_file():
        with np.load(p) as z:
            return z["points"].astype(np.float64)
    mask = read_segmentation(root, fid)
    depth = seq.depth(fid)
    if mask is None or depth is None or not mask.any():
        return None
    return depth_to_points(depth, seq.intrinsics(fid).K, mask)

