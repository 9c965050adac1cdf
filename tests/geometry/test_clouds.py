import numpy as np

from showme.geometry.clouds import surface_tree


def test_surface_tree_gives_the_exact_nearest_points_off_a_surface():
    rng = np.random.default_rng(0)
    # samples of a unit sphere's surface and a flat disc (axis-aligned: equal z for every disc point)
    s = rng.normal(size=(3000, 3))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    r, a = np.sqrt(rng.random(1000)), rng.random(1000) * 2 * np.pi
    disc = np.c_[r * np.cos(a), r * np.sin(a), np.full(1000, -1.2)]
    pts = np.r_[s, disc]
    queries = pts[rng.choice(len(pts), 500)] + rng.normal(scale=0.05, size=(500, 3))
    d, j = surface_tree(pts).query(queries)
    brute = np.linalg.norm(queries[:, None] - pts[None], axis=2)
    np.testing.assert_allclose(d, brute.min(1), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(j, brute.argmin(1))
