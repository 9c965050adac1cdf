"""Ray sampling's pixel pools against a plain per-pixel reference."""

import numpy as np

from showme.recon.rays import RaySampler, class_pools
from showme.recon.views import PIX_BACKGROUND, PIX_HAND, PIX_OBJECT


class _View:
    def __init__(self, classes):
        self.classes = classes


def _reference_pools(views, bg_margin=0.3):
    pools = {PIX_BACKGROUND: [], PIX_HAND: [], PIX_OBJECT: []}
    for i, v in enumerate(views):
        vv, uu = np.nonzero(v.classes > 0)
        if len(vv) == 0:
            continue
        h, w = v.classes.shape
        mu, mv = bg_margin * (np.ptp(uu) + 1), bg_margin * (np.ptp(vv) + 1)
        u0, u1 = int(max(uu.min() - mu, 0)), int(min(uu.max() + mu + 1, w))
        v0, v1 = int(max(vv.min() - mv, 0)), int(min(vv.max() + mv + 1, h))
        for y in range(v0, v1):
            for x in range(u0, u1):
                pools[int(v.classes[y, x])].append((i, x, y))
    return {k: np.array(p, np.int64).reshape(-1, 3) for k, p in pools.items()}


def test_class_pools_hold_each_class_pixel_of_the_grown_box_in_view_then_raster_order():
    rng = np.random.default_rng(0)
    views = []
    for k in range(4):
        c = np.zeros((30, 40), np.uint8)
        r0, c0 = rng.integers(0, 20), rng.integers(0, 30)
        c[r0:r0 + 8, c0:c0 + 9] = PIX_OBJECT
        c[r0 + 2:r0 + 4, c0:c0 + 5] = PIX_HAND if k != 2 else PIX_OBJECT  # view 2: no hand pixel
        views.append(_View(c))
    views.insert(1, _View(np.zeros((30, 40), np.uint8)))  # a view without silhouette adds nothing
    got, ref = class_pools(views), _reference_pools(views)
    for cls in ref:
        assert np.array_equal(got[cls].astype(np.int64), ref[cls])
    assert len(got[PIX_HAND]) and not (got[PIX_HAND][:, 0] == 3).any()
    batch = RaySampler(views, views_per_batch=2).sample(64, 0.5)
    assert batch.dtype == np.int64 and batch.shape == (64, 3)
    classes = np.array([views[i].classes[v, u] for i, u, v in batch])
    assert (classes == PIX_OBJECT).any() and (classes == PIX_BACKGROUND).any()
