"""The static background of a fixed camera where the hand-object covers some pixels in most frames:
the two colour clusters of a pixel, the median's failure there, and its repair."""

from __future__ import annotations

import numpy as np

from showme.masks.static_background import colour_modes, static_background


def test_colour_modes_finds_both_clusters_and_their_supports():
    rng = np.random.default_rng(0)
    a, b = np.array([200.0, 40, 40]), np.array([30.0, 30, 220])
    samples = np.concatenate([a + rng.normal(0, 3, (12, 3)), b + rng.normal(0, 3, (8, 3))])[None]
    c1, s1, c2, s2 = colour_modes(samples.astype(np.float32))
    assert np.allclose(c1[0], a, atol=3) and s1[0] == 0.6
    assert np.allclose(c2[0], b, atol=3) and s2[0] == 0.4
    # one cluster only: the second is the first, with no support
    c1, s1, c2, s2 = colour_modes((a + rng.normal(0, 2, (1, 10, 3))).astype(np.float32))
    assert s1[0] == 1.0 and s2[0] == 0.0 and np.allclose(c2, c1)


def _stack(frames=40, h=48, w=64, covered=0.7, always=False):
    """A smooth background and an object that shows one of three faces per frame (it turns): on a patch
    in ``covered`` of the frames, elsewhere in the rest (``always``: one corner of the patch is never
    uncovered). Returns the ``N x H x W x 3`` frames and the background."""
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[:h, :w]
    bg = np.stack([80 + xx, 60 + yy, 40 + 0.5 * xx], axis=2).astype(np.float32)
    faces = np.array([[90.0, 160, 200], [200, 200, 90], [40, 200, 120]])
    stack = []
    for t in range(frames):
        img = bg + rng.normal(0, 2, bg.shape)
        face = faces[t % 3]
        if t < covered * frames:
            img[16:32, 24:40] = face
        else:
            y0, x0 = (2, 2) if t % 2 else (34, 48)
            img[y0:y0 + 12, x0:x0 + 12] = face
            if always:
                img[16:22, 24:30] = face
        stack.append(img)
    return np.stack(stack).astype(np.float32), bg


def test_median_is_the_object_where_it_stays_and_the_repair_is_the_background():
    stack, bg = _stack(covered=0.8)  # each face on the patch in 27% of the frames, the background in 20%
    patch = (slice(16, 32), slice(24, 40))
    median = np.median(stack, axis=0)
    assert np.linalg.norm(median[patch] - bg[patch], axis=2).mean() > 60  # the median took the object's colours
    est, unknown, info = static_background(stack)
    err = np.linalg.norm(est - bg, axis=2)
    assert err[patch].max() < 10 and err.mean() < 3
    assert not unknown.any() and info["repaired"] > 0.05 and info["second_cluster"] > 0.05


def test_a_pixel_never_uncovered_is_unknown_not_the_object_colour():
    stack, bg = _stack(always=True)
    est, unknown, _ = static_background(stack)
    assert unknown[16:22, 24:30].all()  # its background was never seen: always foreground
    assert unknown.sum() < 2 * 36  # and little else
    err = np.linalg.norm(est - bg, axis=2)
    assert err[22:32, 30:40].max() < 10  # the rest of the patch is repaired


def test_grabcut_refinement_does_not_depend_on_what_ran_before_it():
    """GrabCut starts its colour models from OpenCV's global random generator: the refinement seeds it, so a
    frame's mask is the same after other random draws in the process (unseeded, 6 pixels of this crop's
    mask differed, and a second SfM run in one process got other models)."""
    import cv2

    from showme.masks.background import grabcut_refine

    rng = np.random.default_rng(17)
    rgb = cv2.GaussianBlur((rng.random((120, 160, 3)) * 255).astype(np.uint8), (0, 0), 2)
    rgb[30:90, 40:120] = (rgb[30:90, 40:120] * 0.6 + 40).astype(np.uint8)
    mask = np.zeros((120, 160), bool)
    mask[34:86, 44:116] = True
    first = grabcut_refine(rgb, mask, band=10)
    for _ in range(50):
        cv2.randu(np.zeros((3, 3)), 0, 1)
    again = grabcut_refine(rgb, mask, band=10)
    assert first.any() and np.array_equal(first, again)
