"""Posed views: what every stage-2 method reads (pose, camera, mask, optionally the RGB frame).

A view is a frame with an estimated pose and a non-empty hand-object mask;
frames with a ``null`` pose are skipped, so are frames whose mask is empty
(counted in :class:`ViewSet` so the caller can report them).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from showme.data.layout import LABEL_HAND, LABEL_OBJECT
from showme.data.poses_file import PosesFile
from showme.data.sequence import Sequence
from showme.errors import ShowmeError
from showme.log import logger, progress

# per-pixel classes used by ray sampling
PIX_BACKGROUND, PIX_HAND, PIX_OBJECT = 0, 1, 2


@dataclass
class View:
    """One posed frame.

    Attributes:
        fid: 10-digit frame id.
        K: ``3x3`` intrinsics (pixels).
        cam_from_obj: ``4x4`` pose, in the frame (and scale) of the poses file.
        classes: ``HxW`` uint8, 0 background, 1 hand, 2 object (hand-object pixels
            are all 2 when the mask source does not tell hand from object).
        rgb: ``HxWx3`` uint8 or ``None`` when not loaded.
    """

    fid: str
    K: np.ndarray
    cam_from_obj: np.ndarray
    classes: np.ndarray
    rgb: np.ndarray | None = None

    @property
    def mask(self) -> np.ndarray:
        """``HxW`` bool hand-object silhouette."""
        return self.classes > 0

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self.classes.shape[1], self.classes.shape[0]


@dataclass
class ViewSet:
    """The views of one sequence and what was left out."""

    sequence: str
    views: list[View]
    skipped_no_pose: list[str] = field(default_factory=list)
    skipped_empty_mask: list[str] = field(default_factory=list)
    mask_source: str = ""
    metric_scale: bool = True

    def __len__(self) -> int:
        return len(self.views)

    def poses(self) -> np.ndarray:
        """``Nx4x4`` cam_from_obj of the views."""
        return np.stack([v.cam_from_obj for v in self.views])

    def intrinsics(self) -> np.ndarray:
        """``Nx3x3``."""
        return np.stack([v.K for v in self.views])


def load_views(seq: Sequence, poses: PosesFile, masks: str = "auto", with_rgb: bool = False,
               max_views: int | None = None) -> ViewSet:
    """Gather the posed views of ``seq``.

    Args:
        poses: the stage-1 poses (``cam_from_obj`` per frame, ``None`` skipped).
        masks: mask source (``auto``: the sequence's label masks, else the
            static-background model; ``sequence``, ``background``, ``gt``).
        with_rgb: also load the RGB frames.
        max_views: keep at most this many views, evenly spread over the sequence.
    Raises:
        ShowmeError: no frame has a pose, or every mask is empty.
    """
    from showme.masks import MaskSource

    frames = [f for f in seq.frame_ids if poses.poses.get(f) is not None]
    no_pose = [f for f in seq.frame_ids if poses.poses.get(f) is None]
    if not frames:
        raise ShowmeError("no frame of the sequence has a pose in the poses file", seq.path,
                          "run `showme poses` on this sequence, or pass the poses file that belongs to it")
    if max_views is not None and len(frames) > max_views:
        idx = np.linspace(0, len(frames) - 1, max_views).round().astype(int)
        frames = [frames[i] for i in sorted(set(idx.tolist()))]
    source = MaskSource(seq, masks)
    labelled = source.source == "sequence"
    views, empty = [], []
    for fid in progress(frames, f"{seq.seq_id}: reading masks ({source.source})"):
        if labelled:
            lab = seq.mask(fid)
            m = None if lab is None else np.where(lab == LABEL_HAND, PIX_HAND,
                                                   np.where(lab == LABEL_OBJECT, PIX_OBJECT, PIX_BACKGROUND))
        else:
            mk = source(fid)
            m = None if mk is None else np.where(mk, PIX_OBJECT, PIX_BACKGROUND)
        if m is None or not (m > 0).any():
            empty.append(fid)
            continue
        views.append(View(fid, seq.intrinsics(fid).K, np.asarray(poses.poses[fid], dtype=np.float64),
                          m.astype(np.uint8), seq.rgb(fid) if with_rgb else None))
    if not views:
        raise ShowmeError(f"every hand-object mask of the {len(frames)} posed frames is empty", seq.path,
                          "check the masks/ folder (labels 1 hand, 2 object) or use another mask source")
    if empty:
        logger.warning("%s: %d posed frame(s) with an empty mask skipped", seq.seq_id, len(empty))
    if no_pose:
        logger.info("%s: %d frame(s) without a pose skipped", seq.seq_id, len(no_pose))
    return ViewSet(seq.seq_id, views, no_pose, empty, source.source, poses.metric_scale)
