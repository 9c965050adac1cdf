"""The static background of a fixed-camera video, from a stack of its frames.

The per-pixel median is the background wherever the hand-object covers a pixel in fewer than half
of the frames. Where it covers it more often (the middle of the image, where the object is held),
the median is the object's own colour, and every frame in which the background shows there is
taken for foreground: the masks grow a blob where the object usually is.

:func:`static_background` repairs those pixels. A pixel is *reliable* when it is far from the
median in under ``reliable_occupancy`` of the frames. Elsewhere it takes the two densest colour
clusters of its samples (:func:`colour_modes`) and keeps the one that looks more like background:

- closer to the reliable background filled in from around the hole (``cv2.inpaint``), since a
  background is spatially coherent and the object's colours need not match it; and
- likelier under the colours the reliable pixels show when they are background than under the
  colours they show when they are foreground (a colour histogram each, ``16^3`` bins).

The second cluster is a candidate only when at least ``min_support`` of the samples fall in it.
When the chosen cluster is both unlike the filled-in background and a foreground colour, the sample
nearest the fill is taken if it is within ``threshold`` of it (the background showed in a few frames);
otherwise the pixel's background is *unknown* and the pixel counts as foreground in every frame (the
hand-object covers it nearly always; calling it background would cut a hole in every mask there).
The repair runs twice, the second time from the occupancy against the repaired background.
"""

from __future__ import annotations

import numpy as np

BINS = 16  # histogram bins per colour channel


def colour_modes(samples: np.ndarray, radius: float = 20.0, chunk: int = 2048):
    """The two densest colour clusters of each pixel's samples.

    ``samples``: ``P x N x 3`` float32 (``N`` colours of ``P`` pixels, 0-255). The first cluster is
    the samples within ``radius`` of the sample with the most neighbours within ``radius``; the second
    the same among the samples outside the first. Returns ``(c1, s1, c2, s2)``: the clusters' mean
    colours (``P x 3``) and their supports (``P``, fraction of the ``N`` samples); ``c2`` is ``c1``
    where the second cluster is empty.
    """
    P, N, _ = samples.shape
    c1 = np.zeros((P, 3), np.float32)
    c2 = np.zeros((P, 3), np.float32)
    s1 = np.zeros(P, np.float32)
    s2 = np.zeros(P, np.float32)
    for a in range(0, P, chunk):
        x = samples[a:a + chunk]
        rows = np.arange(len(x))
        sq = np.einsum("pnc,pnc->pn", x, x)
        # pairwise squared distances by one batched product (no p x N x N x 3 differences)
        near = (sq[:, :, None] + sq[:, None, :] - 2.0 * np.matmul(x, x.transpose(0, 2, 1))) < radius * radius
        support = near.sum(2)
        first = near[rows, support.argmax(1)]  # p x N: members of the first cluster
        rest = np.where(first, -1, support)
        second = near[rows, rest.argmax(1)] & ~first
        n1, n2 = first.sum(1), second.sum(1)
        c1[a:a + chunk] = (x * first[..., None]).sum(1) / n1[:, None]
        c2[a:a + chunk] = np.where(n2[:, None] > 0, (x * second[..., None]).sum(1) / np.maximum(n2, 1)[:, None],
                                   c1[a:a + chunk])
        s1[a:a + chunk], s2[a:a + chunk] = n1 / N, n2 / N
    return c1, s1, c2, s2


def _bin(colours: np.ndarray) -> np.ndarray:
    q = (np.clip(colours, 0, 255) * (BINS / 256.0)).astype(np.int64)
    return (q[..., 0] * BINS + q[..., 1]) * BINS + q[..., 2]


def static_background(stack: np.ndarray, threshold: float = 30.0, reliable_occupancy: float = 0.2,
                      min_support: float = 0.08, iterations: int = 2) -> tuple[np.ndarray, np.ndarray, dict]:
    """The background (``HxWx3`` float32) of ``stack`` (``N x H x W x 3`` float32 frames of a fixed camera).

    ``threshold``: colour distance (0-255 RGB) beyond which a sample is not the background. Returns the
    background, the ``HxW`` bool pixels whose background is unknown (repaired, but the chosen cluster is
    both unlike the filled-in background and likelier a foreground colour: the hand-object covers them
    nearly always, so they are taken for foreground) and a summary: the fractions of pixels repaired
    (``repaired``), given the second cluster (``second_cluster``) and unknown (``unknown``).
    """
    import cv2

    n, h, w, _ = stack.shape
    bg = np.median(stack, axis=0)
    flat = bg.reshape(-1, 3)  # a view: writing into it writes into bg
    pixels = stack.reshape(n, -1, 3)
    unknown = np.zeros((h, w), bool)
    info = {"repaired": 0.0, "second_cluster": 0.0, "unknown": 0.0}
    if n < 5:
        return bg, unknown, info
    # the two clusters of each pixel, computed when it first enters the hole
    c1, c2 = np.zeros((h * w, 3), np.float32), np.zeros((h * w, 3), np.float32)
    s2 = np.zeros(h * w, np.float32)
    clustered = np.zeros(h * w, bool)
    for _ in range(iterations):
        far = np.linalg.norm(stack - bg, axis=3) > threshold  # N x H x W
        hole = (far.mean(0) >= reliable_occupancy) | unknown  # an unknown pixel stays in doubt
        if not hole.any():
            break
        hid = np.flatnonzero(hole)
        new = hid[~clustered[hid]]
        if len(new):
            m1, _, m2, t2 = colour_modes(np.ascontiguousarray(pixels[:, new].transpose(1, 0, 2)))
            c1[new], c2[new], s2[new], clustered[new] = m1, m2, t2, True
        fill = cv2.inpaint(np.clip(bg, 0, 255).astype(np.uint8), hole.astype(np.uint8), 5, cv2.INPAINT_TELEA)
        fill = fill.reshape(-1, 3)[hid].astype(np.float32)
        # background and foreground colour histograms of the reliable pixels
        rel = np.broadcast_to(~hole, far.shape)
        hist_bg = np.bincount(_bin(stack[rel & ~far]), minlength=BINS ** 3) + 1.0
        hist_fg = np.bincount(_bin(stack[rel & far]), minlength=BINS ** 3) + 1.0
        log_ratio = np.log(hist_bg / hist_bg.sum()) - np.log(hist_fg / hist_fg.sum())

        def score(c):
            return log_ratio[_bin(c)] - np.linalg.norm(c - fill, axis=1) / threshold

        second = (s2[hid] >= min_support) & (score(c2[hid]) > score(c1[hid]))
        chosen = np.where(second[:, None], c2[hid], c1[hid])
        flat[hid] = chosen
        # neither cluster looks like background: the pixel is covered nearly always and its background unknown
        doubt = (log_ratio[_bin(chosen)] < 0) & (np.linalg.norm(chosen - fill, axis=1) > threshold)
        if doubt.any():
            # a cluster too small to be a candidate can still be the background: the sample nearest the
            # filled-in background, when one is near it
            dh = hid[doubt]
            smp = pixels[:, dh].transpose(1, 0, 2)
            dist = np.linalg.norm(smp - fill[doubt][:, None], axis=2)
            best = dist.argmin(1)
            ok = dist[np.arange(len(dh)), best] < threshold
            flat[dh[ok]] = smp[np.arange(len(dh)), best][ok]
            doubt[np.flatnonzero(doubt)[ok]] = False
        unknown = np.zeros(h * w, bool)
        unknown[hid[doubt]] = True
        unknown = unknown.reshape(h, w)
        info = {"repaired": round(float(hole.mean()), 4), "second_cluster": round(float(second.sum() / (h * w)), 4),
                "unknown": round(float(unknown.mean()), 4)}
    return bg.astype(np.float32), unknown, info
