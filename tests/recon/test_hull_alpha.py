"""The hull tolerance chosen from the silhouettes: strict for consistent masks, looser for a few bad ones."""

import numpy as np

from showme.recon.hull_alpha import select_alpha
from showme.recon.silhouettes import SilhouetteStack
from showme.recon.vh import VisualHull, find_box
from showme.recon.views import View, ViewSet


def _select(views):
    stack = SilhouetteStack(views.views, "cpu")
    alpha, beta = VisualHull().thresholds(len(views))
    lo, hi = find_box(stack, views, alpha, beta)
    return select_alpha(stack, views, lo, hi, beta, fractions=(0.0, 0.1, 0.2), resolution=48)


def test_consistent_masks_pick_the_strict_hull(sphere_views):
    alpha, scores = _select(sphere_views)
    assert alpha == 0
    assert scores[0.0] > 0.85 and scores[0.0] >= scores[0.1] >= scores[0.2]


def test_two_bad_masks_pick_a_tolerance_of_two_views(sphere_views):
    views = []
    for i, v in enumerate(sphere_views.views):
        classes = v.classes.copy()
        if i in (3, 15):  # these two masks lose their left half: the strict hull loses it too
            cols = np.flatnonzero(classes.any(0))
            classes[:, : (cols.min() + cols.max()) // 2] = 0
        views.append(View(v.fid, v.K, v.cam_from_obj, classes, v.rgb))
    alpha, scores = _select(ViewSet("sphere", views))
    assert alpha == 2  # 10% of 24 views
    assert scores[0.1] > scores[0.0]
