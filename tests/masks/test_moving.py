"""The static-pixel filter for SfM features: static background inside a mask is dropped, a textured
object that moves is kept, and a pause (nothing moved) leaves the mask as it is."""

from __future__ import annotations

import numpy as np

from showme.masks.moving import moving_mask


def _video(frames=20, h=60, w=120, shift=3, pause=()):
    """A static textured background with a textured square sliding right by ``shift`` px per frame
    (not during the ``pause`` frames); returns the grey frames and the square's masks."""
    rng = np.random.default_rng(0)
    bg = rng.integers(0, 256, (h, w)).astype(np.uint8)
    tex = rng.integers(0, 256, (20, 20)).astype(np.uint8)
    grey, masks, x = [], [], 5
    for t in range(frames):
        if t > 0 and t not in pause:
            x += shift
        img = bg.copy()
        img[20:40, x:x + 20] = tex
        m = np.zeros((h, w), bool)
        m[20:40, x:x + 20] = True
        grey.append(img)
        masks.append(m)
    return np.stack(grey), masks


def test_static_background_in_the_mask_is_dropped_and_the_object_kept():
    grey, masks = _video()
    t = 8
    truth = masks[t]
    # an estimated mask: the object plus a band of static background to its left
    est = truth.copy()
    est[15:45, 5:truth.nonzero()[1].min()] = True
    kept = moving_mask(grey, t, est)
    # the background beyond the 5x5 patch's half-width from the object: its patches see no object
    from scipy.ndimage import binary_dilation

    background = est & ~binary_dilation(truth, iterations=2)
    assert kept[background].mean() < 0.01
    # the square's interior (away from its edges, which the 5x5 patches blur) is kept
    inner = np.zeros_like(truth)
    ys, xs = np.nonzero(truth)
    inner[ys.min() + 3:ys.max() - 2, xs.min() + 3:xs.max() - 2] = True
    assert kept[inner].mean() > 0.95


def test_a_pause_keeps_the_mask():
    # frames 5-15 do not move: compared frames within the pause look the same and are skipped
    grey, masks = _video(frames=20, pause=tuple(range(5, 16)))
    t = 10
    est = masks[t].copy()
    kept = moving_mask(grey, t, est, offsets=(2, 4))
    assert np.array_equal(kept, est)
    # with offsets reaching outside the pause the background test applies again
    est[15:45, 0:4] = True
    kept = moving_mask(grey, t, est, offsets=(2, 4, 8))
    assert kept[15:45, 0:4].mean() < 0.05 and kept[masks[t]].mean() > 0.5


def test_an_empty_mask_stays_empty():
    grey, _ = _video(frames=5)
    assert not moving_mask(grey, 2, np.zeros(grey.shape[1:], bool)).any()
