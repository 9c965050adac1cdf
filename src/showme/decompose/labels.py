"""Each vertex of the fused hand-object mesh labelled hand or object.

Three cues, each a log-odds of "hand" per vertex, summed with weights, then smoothed on the mesh by a
graph cut (:func:`showme.decompose.graph_cut.min_cut_labels`):

- **geometry**: the distance to the fitted hand's surface: a vertex within ``hand_margin_m`` is the
  hand, one beyond it the object (a logistic of width ``margin_width_m``); the pipeline widens the
  margin for the vertices that no view sees when the masks decide the others;
- **label masks**, where the sequence has them (SHOWMe-layout masks with 1 hand, 2 object, 3 arm): the
  share of the views that see a vertex and call it hand (or arm) rather than object;
- **colour**: the frame colours projected on the vertices (:func:`showme.geometry.vertex_views.vertex_means`),
  scored by two colour histograms learnt from the vertices the geometry is sure of (skin and sleeve
  against the object's own colours).

Shapes: ``V`` per vertex; colours RGB 0-255.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from showme.decompose.graph_cut import mesh_edges, min_cut_labels

#: label values of a SHOWMe-layout mask
MASK_HAND, MASK_OBJECT, MASK_ARM = 1, 2, 3


@dataclass
class LabelConfig:
    """Weights and scales of the labelling (metres).

    Attributes:
        hand_margin_m, margin_width_m: the geometric cue's boundary and its logistic width.
        geometry_weight, mask_weight, colour_weight: weights of the three log-odds.
        colour_bins: histogram bins per channel; sure_hand_m / sure_object_m: the distances within / beyond
            which a vertex trains the colour model.
        smoothness: the graph cut's cost of a hand-object edge (in log-odds units).
        max_odds: each cue's log-odds clipped to this magnitude; max_geometry_odds: the geometric cue's (the
            hand fit can be centimetres off where the detector's keypoints are: measured on the bench,
            so where the masks speak they outweigh it).
    """

    hand_margin_m: float = 0.004
    margin_width_m: float = 0.0015
    geometry_weight: float = 1.0
    mask_weight: float = 1.5
    colour_weight: float = 0.7
    colour_bins: int = 12
    sure_hand_m: float = 0.002
    sure_object_m: float = 0.012
    smoothness: float = 1.0
    max_odds: float = 6.0
    max_geometry_odds: float = 2.0


def geometry_odds(distance_m: np.ndarray, cfg: LabelConfig, margin_m: np.ndarray | float | None = None) -> np.ndarray:
    """Log-odds of "hand" from each vertex's distance (m) to the fitted hand surface; ``margin_m`` (``V`` or
    one value, m) replaces ``cfg.hand_margin_m`` as the boundary."""
    margin = cfg.hand_margin_m if margin_m is None else np.asarray(margin_m, float)
    return np.clip((margin - distance_m) / cfg.margin_width_m, -cfg.max_geometry_odds, cfg.max_geometry_odds)


def mask_odds(votes: np.ndarray, weights: np.ndarray, cfg: LabelConfig) -> np.ndarray:
    """Log-odds of "hand" from the views' label votes: ``votes`` ``Vx2`` (the weighted share of the
    views that call a vertex hand-or-arm, and object), ``weights`` ``V`` (how much view saw it; 0: none).
    A Beta(1, 1) prior keeps a vertex few views see near even odds."""
    seen = np.maximum(weights, 0.0)
    hand = votes[:, 0] * seen + 1.0
    obj = votes[:, 1] * seen + 1.0
    return np.clip(np.log(hand / obj), -cfg.max_odds, cfg.max_odds)


def colour_odds(colours: np.ndarray, seen: np.ndarray, sure_hand: np.ndarray, sure_object: np.ndarray,
                cfg: LabelConfig) -> np.ndarray:
    """Log-odds of "hand" from each vertex's colour (``Vx3`` 0-255) under two histograms learnt on the
    seen vertices the geometry is sure of (``sure_hand`` / ``sure_object`` ``V`` bool); 0 where the
    vertex is unseen or either class has too few examples."""
    out = np.zeros(len(colours))
    train_h, train_o = sure_hand & seen, sure_object & seen
    if train_h.sum() < 50 or train_o.sum() < 50:
        return out
    b = cfg.colour_bins
    idx = np.clip((np.asarray(colours, float) / 256.0 * b).astype(int), 0, b - 1)
    flat = (idx[:, 0] * b + idx[:, 1]) * b + idx[:, 2]
    h = np.bincount(flat[train_h], minlength=b ** 3) + 0.5
    o = np.bincount(flat[train_o], minlength=b ** 3) + 0.5
    ratio = np.log(h / h.sum()) - np.log(o / o.sum())
    out[seen] = np.clip(ratio[flat[seen]], -cfg.max_odds, cfg.max_odds)
    return out


def label_vertices(faces: np.ndarray, odds: dict[str, np.ndarray], cfg: LabelConfig) -> np.ndarray:
    """``V`` bool (``True``: hand): the weighted sum of the cues' log-odds (``odds`` by cue name:
    ``geometry``, ``mask``, ``colour``), smoothed by the graph cut on the mesh's edges."""
    weight = {"geometry": cfg.geometry_weight, "mask": cfg.mask_weight, "colour": cfg.colour_weight}
    total = sum(weight[k] * v for k, v in odds.items())
    # labelling a vertex hand costs its odds against (softplus of -L), object its odds for (softplus of L)
    cost_hand = np.logaddexp(0.0, -total)
    cost_object = np.logaddexp(0.0, total)
    return min_cut_labels(cost_hand, cost_object, mesh_edges(faces), cfg.smoothness)
