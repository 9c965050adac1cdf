"""The graph cut finds the labelling of least energy (against brute force) and mesh edges are unique."""

import itertools

import numpy as np

from showme.decompose.graph_cut import mesh_edges, min_cut_labels


def energy(labels, ch, co, edges, w):
    return float(np.sum(np.where(labels, ch, co)) + np.sum(w * (labels[edges[:, 0]] != labels[edges[:, 1]])))


def test_min_cut_matches_brute_force_on_small_graphs():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = 9
        edges = np.array([(i, j) for i in range(n) for j in range(i + 1, n) if rng.random() < 0.35])
        ch, co = rng.random(n) * 2, rng.random(n) * 2
        w = rng.random(len(edges))
        best = min(energy(np.array(b, bool), ch, co, edges, w) for b in itertools.product([0, 1], repeat=n))
        got = energy(min_cut_labels(ch, co, edges, w, resolution=1e6), ch, co, edges, w)
        assert abs(got - best) < 1e-4


def test_smoothness_removes_isolated_noise_on_a_mesh():
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=4)
    truth = mesh.vertices[:, 0] > 0
    rng = np.random.default_rng(0)
    flip = rng.random(len(truth)) < 0.15  # 15% of the unaries say the wrong label
    noisy = truth ^ flip
    ch, co = np.where(noisy, 0.0, 1.0), np.where(noisy, 1.0, 0.0)
    labels = min_cut_labels(ch, co, mesh_edges(mesh.faces), 0.6)
    assert np.mean(labels == truth) > 0.97 > np.mean(noisy == truth)


def test_mesh_edges_are_the_unique_undirected_edges():
    import trimesh

    mesh = trimesh.creation.box()
    e = mesh_edges(mesh.faces)
    assert len(e) == len(mesh.edges_unique) == 18
    assert np.all(e[:, 0] < e[:, 1])
