"""Loop pairs by image retrieval: frames far apart in time that see the same side of the object.

A person turning an object in the hand shows each side more than once; sequential matching only pairs
frames a few steps apart, so SfM breaks the video into pieces that nothing ties together again.
Retrieval finds the pairs that close the loop without matching every pair: a bag of visual words
built from the sequence's own descriptors (no vocabulary file to download; COLMAP's vocabulary-tree
matcher needs one), each frame a tf-idf weighted histogram of its words, and each frame paired with
the ``per_frame`` frames whose histograms are most alike (cosine similarity) among those more than
``min_gap`` frames away. Appearance alone pairs the sides of a symmetric object that look the same (a
can's repeated label: its verified matches then fold the model onto itself), so ``sfm`` only lets
frames pair whose rough orientations, from the hand, agree (:func:`orientation_agrees`).
"""

from __future__ import annotations

import numpy as np


def visual_words(descriptors: list[np.ndarray], num_words: int = 256, sample: int = 30000,
                 iterations: int = 12, seed: int = 0) -> np.ndarray:
    """A vocabulary of ``num_words`` words (``num_words x D`` float32 cluster centres): k-means (Lloyd,
    seeded) over at most ``sample`` descriptors drawn from all frames (``descriptors[k]``: ``N_k x D``)."""
    rng = np.random.default_rng(seed)
    data = np.concatenate([np.asarray(d, np.float32).reshape(len(d), -1) for d in descriptors if len(d)])
    if len(data) > sample:
        data = data[rng.choice(len(data), sample, replace=False)]
    k = min(num_words, len(data))
    centres = data[rng.choice(len(data), k, replace=False)].copy()
    for _ in range(iterations):
        label = assign_words(data, centres)
        sums = np.zeros_like(centres)
        np.add.at(sums, label, data)
        counts = np.bincount(label, minlength=k)
        filled = counts > 0
        centres[filled] = sums[filled] / counts[filled, None]
    return centres


def assign_words(desc: np.ndarray, centres: np.ndarray, chunk: int = 8192) -> np.ndarray:
    """The nearest word of each descriptor (``N`` int indices into ``centres``)."""
    desc = np.asarray(desc, np.float32).reshape(len(desc), -1)
    c2 = np.einsum("ij,ij->i", centres, centres)
    out = np.empty(len(desc), np.int64)
    for s in range(0, len(desc), chunk):
        d = desc[s:s + chunk]
        out[s:s + chunk] = np.argmin(c2[None] - 2.0 * d @ centres.T, axis=1)
    return out


def bow_vectors(descriptors: list[np.ndarray], centres: np.ndarray, max_per_frame: int = 2000,
                seed: int = 0) -> np.ndarray:
    """Each frame's tf-idf weighted histogram of words, L2-normalised (``num_frames x num_words``; a
    frame without descriptors is a zero row). At most ``max_per_frame`` descriptors a frame (seeded)."""
    rng = np.random.default_rng(seed)
    hist = np.zeros((len(descriptors), len(centres)), np.float64)
    for k, d in enumerate(descriptors):
        if len(d) == 0:
            continue
        if len(d) > max_per_frame:
            d = d[rng.choice(len(d), max_per_frame, replace=False)]
        hist[k] = np.bincount(assign_words(d, centres), minlength=len(centres))
    frames_with = np.count_nonzero(hist > 0, axis=0)
    idf = np.log((len(descriptors) + 1.0) / (frames_with + 1.0))
    tf = hist / np.maximum(hist.sum(axis=1, keepdims=True), 1.0)
    v = tf * idf[None]
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def loop_pairs(descriptors: list[np.ndarray], per_frame: int, min_gap: int, allowed: np.ndarray | None = None,
               num_words: int = 256, seed: int = 0) -> list[tuple[int, int]]:
    """Frame pairs ``(i, j)``, ``i < j``, ``j - i > min_gap``: each frame with the ``per_frame`` frames
    most alike to it by their bag-of-words vectors (:func:`bow_vectors`), among those ``allowed`` (an
    ``N x N`` boolean matrix, e.g. frames whose rough orientations agree; default all), sorted, without
    repeats. ``per_frame < 0`` with ``allowed``: every allowed pair that far apart, unranked."""
    n = len(descriptors)
    if per_frame < 0 and allowed is not None:  # every allowed pair, no ranking
        return allowed_pairs(allowed, min_gap)
    if per_frame <= 0 or n < 2 or not any(len(d) for d in descriptors):
        return []
    vec = bow_vectors(descriptors, visual_words(descriptors, num_words, seed=seed), seed=seed)
    sim = vec @ vec.T
    idx = np.arange(n)
    sim[np.abs(idx[:, None] - idx[None]) <= min_gap] = -np.inf
    if allowed is not None:
        sim[~np.asarray(allowed, bool)] = -np.inf
    pairs = set()
    for i in range(n):
        best = np.argsort(-sim[i], kind="stable")[:per_frame]
        for j in best:
            if np.isfinite(sim[i, j]) and sim[i, j] > 0:
                pairs.add((min(i, int(j)), max(i, int(j))))
    return sorted(pairs)


def allowed_pairs(allowed: np.ndarray, min_gap: int) -> list[tuple[int, int]]:
    """Every pair ``(i, j)``, ``j - i > min_gap``, that ``allowed`` (``N x N`` boolean) allows, sorted."""
    i, j = np.nonzero(np.triu(np.asarray(allowed, bool), k=min_gap + 1))
    return list(zip(i.tolist(), j.tolist()))


def orientation_agrees(rotations: list[np.ndarray | None], max_deg: float) -> np.ndarray:
    """``N x N`` boolean: frames ``i`` and ``j`` both have a rough rotation (``3x3`` ``cam_from_obj``, or
    ``None``) and the object's relative rotation between them, ``R_i R_j^T``, is at most ``max_deg``."""
    from showme.geometry.rotations import geodesic_distance

    n = len(rotations)
    has = np.array([R is not None for R in rotations])
    if not has.any():
        return np.zeros((n, n), bool)
    R = np.stack([np.asarray(r, float) if r is not None else np.eye(3) for r in rotations])
    # the angle of R_i^T R_j is that of R_i R_j^T (the same trace)
    angle = geodesic_distance(np.broadcast_to(R[:, None], (n, n, 3, 3)), np.broadcast_to(R[None], (n, n, 3, 3)))
    return (angle <= np.deg2rad(max_deg)) & has[:, None] & has[None]
