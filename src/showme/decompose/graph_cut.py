"""Binary labelling of a mesh's vertices by a minimum cut (graph cut with a Potts smoothness term).

The energy of a labelling ``L`` (``True``: hand) is
``sum_v cost_hand[v] * L[v] + cost_object[v] * (1 - L[v]) + smoothness * sum_(v,w) in edges [L[v] != L[w]]``;
its exact minimum is a minimum s-t cut of a graph with one node a vertex (scipy's maximum flow, Dinic's
algorithm, on integer capacities: the costs are quantised to ``1 / resolution``).
"""

from __future__ import annotations

import numpy as np


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """The unique undirected edges ``Ex2`` (smaller index first) of triangles ``Fx3``."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    n = int(f.max()) + 1 if len(f) else 1
    key = np.unique(e[:, 0] * n + e[:, 1])
    return np.stack([key // n, key % n], axis=1)


def min_cut_labels(cost_hand: np.ndarray, cost_object: np.ndarray, edges: np.ndarray, smoothness: float | np.ndarray,
                   resolution: float = 1000.0) -> np.ndarray:
    """The labelling (``V`` bool, ``True``: hand) of least energy (module docstring).

    Args:
        cost_hand, cost_object: ``V`` non-negative costs of each label (a unary term; subtract a common
            value first, only the difference matters).
        edges: ``Ex2`` vertex pairs; smoothness: the cost of cutting each (a scalar or ``E``).
        resolution: capacities are ``round(cost * resolution)`` integers.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order, maximum_flow

    ch = np.asarray(cost_hand, dtype=np.float64)
    co = np.asarray(cost_object, dtype=np.float64)
    base = np.minimum(ch, co)  # the common part of the two costs changes no labelling
    ch, co = ch - base, co - base
    n = len(ch)
    src, snk = n, n + 1
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    w = np.broadcast_to(np.asarray(smoothness, dtype=np.float64), (len(e),))

    def q(x):
        return np.minimum(np.round(x * resolution), 2 ** 30).astype(np.int64)

    # the source side is the object: cutting source -> v (v on the hand side) costs cost_hand[v]
    rows = np.concatenate([np.full(n, src), np.arange(n), e[:, 0], e[:, 1]])
    cols = np.concatenate([np.arange(n), np.full(n, snk), e[:, 1], e[:, 0]])
    caps = np.concatenate([q(ch), q(co), q(w), q(w)])
    keep = caps > 0
    graph = csr_matrix((caps[keep].astype(np.int32), (rows[keep], cols[keep])), shape=(n + 2, n + 2))
    graph.sum_duplicates()
    flow = maximum_flow(graph, src, snk, method="dinic").flow
    residual = graph - flow  # the flow is skew-symmetric: this holds the reverse residuals too
    residual.data[residual.data < 0] = 0
    residual.eliminate_zeros()
    reached = breadth_first_order(residual, src, directed=True, return_predecessors=False)
    on_source = np.zeros(n + 2, bool)
    on_source[reached] = True
    return ~on_source[:n]
