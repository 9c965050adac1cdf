"""Optical-flow tracks through a video: correspondences where descriptors find few.

Corners (Shi-Tomasi, a low quality floor, so that weak shading edges and the hand's skin count) are
detected inside each frame's hand-object mask and followed from frame to frame with pyramidal
Lucas-Kanade (:func:`cv2.calcOpticalFlowPyrLK`); a point survives a step when the backward flow
brings it back within ``max_fb_px`` of where it started (forward-backward check) and it lands inside
the next frame's mask. Where the mask has no live point within ``min_distance_px``, new corners start
tracks. A track is one rigid surface point seen in consecutive frames, so any two frames it spans
are a match (:meth:`Tracks.matches`); ``sfm`` writes them into COLMAP's database beside the
descriptor matches and lets COLMAP's verification and mapper judge them like any other.

The masks are eroded by ``erode_px`` first: a corner on the silhouette is where the object meets
the background, not a point of the object, and it slides along the outline as the object turns.

Coordinates: pixels, ``x`` right, ``y`` down, the centre of the top-left pixel at ``(0, 0)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from showme.settings import Settings, setting


@dataclass(frozen=True)
class TrackSettings(Settings):
    """How :func:`track_frames` detects and follows points (``sfm``'s ``--set tracker.KEY=VALUE``)."""

    owner: ClassVar[str] = "sfm"
    key_prefix: ClassVar[str] = "tracker."
    max_corners: int = setting(2000, "new corners a frame at most")
    quality: float = setting(0.001, "Shi-Tomasi quality floor, relative to the frame's strongest corner")
    min_distance_px: int = setting(4, "spacing of the points, pixels")
    block_px: int = setting(5, "corner detection window, pixels")
    window_px: int = setting(15, "Lucas-Kanade window, pixels")
    levels: int = setting(3, "pyramid levels above the image")
    max_fb_px: float = setting(0.2, "forward-backward error of a surviving point, pixels")
    check_gaps: list[int] = setting([2, 4, 8], "frames back from which a point is tracked again directly "
                                               "(the drift check; [] turns it off)")
    max_gap_px: float = setting(1.0, "largest distance of the direct and the chained positions, pixels")
    erode_px: int = setting(2, "erosion of the masks, pixels")
    min_length: int = setting(2, "frames of the shortest track kept")

    def check(self) -> None:
        if any(g < 2 for g in self.check_gaps):
            self.fail("check_gaps", "a list of frame gaps of 2 or more", "e.g. --set tracker.check_gaps=[2,4,8]")


@dataclass
class Tracks:
    """Point tracks through ``F`` frames.

    ``keypoints[t]``: ``Nt x 2`` float32 pixels of the points seen in frame ``t``; ``track_ids[t]``:
    ``Nt`` int64, the track of each (sorted ascending, each at most once a frame).
    """

    keypoints: list[np.ndarray]
    track_ids: list[np.ndarray]

    def __len__(self) -> int:
        return len(self.keypoints)

    @property
    def num_tracks(self) -> int:
        return len(np.unique(np.concatenate(self.track_ids))) if self.track_ids else 0

    def matches(self, k: int, l: int) -> np.ndarray:
        """``Mx2`` int64: the indices into ``keypoints[k]`` and ``keypoints[l]`` of the tracks both frames see."""
        _, ik, il = np.intersect1d(self.track_ids[k], self.track_ids[l], assume_unique=True, return_indices=True)
        return np.stack([ik, il], 1).astype(np.int64)

    def lengths(self) -> np.ndarray:
        """The number of frames of each track (over the tracks present)."""
        _, counts = np.unique(np.concatenate(self.track_ids), return_counts=True)
        return counts

    def save(self, path: Path) -> None:
        np.savez_compressed(path, num_frames=len(self), **{f"kp{t}": k for t, k in enumerate(self.keypoints)},
                            **{f"id{t}": i for t, i in enumerate(self.track_ids)})

    @classmethod
    def load(cls, path: Path) -> Tracks:
        with np.load(path) as z:
            n = int(z["num_frames"])
            return cls([z[f"kp{t}"] for t in range(n)], [z[f"id{t}"] for t in range(n)])


def _inside(points: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """Which of ``points`` (``Nx2`` pixels) fall on a true pixel of ``mask`` (inside the image when ``None``)."""
    if mask is None:
        return np.ones(len(points), bool)
    h, w = mask.shape
    x, y = np.round(points[:, 0]).astype(int), np.round(points[:, 1]).astype(int)
    ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    ok[ok] = mask[y[ok], x[ok]]
    return ok


def track_frames(grey: list[np.ndarray], masks: list[np.ndarray | None],
                 settings: TrackSettings | None = None) -> Tracks:
    """The point tracks of a video.

    ``grey[t]``: frame ``t``, ``HxW`` uint8; ``masks[t]``: ``HxW`` bool, where points may be (``None``:
    the whole frame). Tracks shorter than ``settings.min_length`` frames are dropped.
    """
    import cv2

    s = settings or TrackSettings()
    lk = {"winSize": (s.window_px, s.window_px), "maxLevel": s.levels,
          "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)}
    kernel = np.ones((2 * s.erode_px + 1,) * 2, np.uint8) if s.erode_px > 0 else None
    depth = max(s.check_gaps, default=0)
    live, ids, next_id = np.zeros((0, 2), np.float32), np.zeros(0, np.int64), 0
    hist = np.zeros((0, depth, 2), np.float32)  # a live point's positions 1..depth frames back (nan: not seen)
    grey_hist: list[np.ndarray] = []  # the frames 1..depth back, the latest last
    per_frame_kp, per_frame_id = [], []
    for t, g in enumerate(grey):
        m = masks[t]
        if m is not None and kernel is not None:
            m = cv2.erode(m.astype(np.uint8), kernel) > 0
        if t > 0 and len(live):
            fwd, st, _ = cv2.calcOpticalFlowPyrLK(grey[t - 1], g, live.reshape(-1, 1, 2), None, **lk)
            back, st2, _ = cv2.calcOpticalFlowPyrLK(g, grey[t - 1], fwd, None, **lk)
            fwd = fwd.reshape(-1, 2)
            ok = (st.ravel() == 1) & (st2.ravel() == 1)
            ok &= np.linalg.norm(back.reshape(-1, 2) - live, axis=1) < s.max_fb_px
            ok &= _inside(fwd, m)
            live, ids, hist = fwd[ok], ids[ok], hist[ok]
            # drift: the chained position must agree with the point tracked directly from 2, 4, 8 frames back
            # (started at the chained position); a point that slid (along an edge, or with an occluding
            # contour) ends its track there
            ok = np.ones(len(live), bool)
            for d in s.check_gaps:
                if d > len(grey_hist):
                    continue
                sel = np.nonzero(~np.isnan(hist[:, d - 1, 0]))[0]
                if not len(sel):
                    continue
                guess = live[sel].reshape(-1, 1, 2).copy()
                direct, st3, _ = cv2.calcOpticalFlowPyrLK(grey_hist[-d], g, hist[sel, d - 1].reshape(-1, 1, 2),
                                                          guess, flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **lk)
                dev = np.linalg.norm(direct.reshape(-1, 2) - live[sel], axis=1)
                # a direct track that fails (the view changed too much over d frames) says nothing of drift
                ok[sel[(st3.ravel() == 1) & (dev > s.max_gap_px)]] = False
            live, ids, hist = live[ok], ids[ok], hist[ok]
        free = (np.ones(g.shape, np.uint8) if m is None else m.astype(np.uint8)) * 255
        for x, y in np.round(live).astype(int):
            cv2.circle(free, (int(x), int(y)), s.min_distance_px, 0, -1)
        new = None
        if free.any():
            new = cv2.goodFeaturesToTrack(g, maxCorners=s.max_corners, qualityLevel=s.quality,
                                          minDistance=s.min_distance_px, mask=free, blockSize=s.block_px)
        if new is not None and len(new):
            new = new.reshape(-1, 2).astype(np.float32)
            live = np.vstack([live, new])
            ids = np.concatenate([ids, np.arange(next_id, next_id + len(new), dtype=np.int64)])
            hist = np.concatenate([hist, np.full((len(new), depth, 2), np.nan, np.float32)])
            next_id += len(new)
        per_frame_kp.append(live.copy())
        per_frame_id.append(ids.copy())
        # each point's positions in the frames before the next one: hist[:, d - 1] is d frames back
        hist = np.concatenate([live[:, None], hist[:, :-1]], 1) if depth else hist
        grey_hist = (grey_hist + [g])[-depth:] if depth else grey_hist
    # drop the short tracks
    counts = np.bincount(np.concatenate(per_frame_id), minlength=next_id) if next_id else np.zeros(0, int)
    keep = counts >= s.min_length
    out_kp, out_id = [], []
    for kp, tid in zip(per_frame_kp, per_frame_id):
        sel = keep[tid] if len(tid) else np.zeros(0, bool)
        order = np.argsort(tid[sel], kind="stable")
        out_kp.append(np.ascontiguousarray(kp[sel][order], np.float32))
        out_id.append(tid[sel][order])
    return Tracks(out_kp, out_id)
