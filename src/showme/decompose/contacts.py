"""Where the fitted hand touches the object: per finger (its two last segments) and the palm.

A region is in contact when some of its vertices lie within ``touch_m`` of the object's surface (the
synthetic grasps' own definition, 4 mm); its contact points are the object surface points nearest to
those vertices.
"""

from __future__ import annotations

import numpy as np

#: a hand region within this distance of the object surface touches it (the synthetic grasps' TOUCH_MM)
TOUCH_M = 0.004


def hand_contacts(hand_vertices: np.ndarray, regions: dict[str, np.ndarray], object_points: np.ndarray,
                  touch_m: float = TOUCH_M, max_points: int = 20) -> dict:
    """Per region name (``regions``: ``V`` bool masks of ``hand_vertices`` ``Vx3``, m): whether it is in
    contact, its smallest distance to ``object_points`` (``Mx3`` dense samples of the object surface, m)
    in mm, and up to ``max_points`` contact points on the object (m, object frame)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(object_points)
    out = {}
    for name, mask in regions.items():
        V = hand_vertices[np.asarray(mask, bool)]
        if not len(V):
            out[name] = {"in_contact": False, "distance_mm": None, "points": []}
            continue
        d, j = tree.query(V, workers=1)
        touching = np.flatnonzero(d <= touch_m)
        pts = object_points[np.unique(j[touching])]
        if len(pts) > max_points:
            pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(int)]
        out[name] = {"in_contact": bool(len(touching)), "distance_mm": round(float(d.min()) * 1e3, 2),
                     "points": np.round(pts, 5).tolist()}
    return out


def fingers_in_contact(contacts: dict) -> list[str]:
    """The names of the fingers (not the palm) in contact."""
    return [k for k, v in contacts.items() if k != "palm" and v["in_contact"]]
