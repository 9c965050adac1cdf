"""Marching cubes of a field that is positive inside gives a surface with outward normals."""

import numpy as np

from showme.recon.mesh_extract import field_to_mesh


def test_field_to_mesh_of_a_ball_faces_outwards():
    g = np.linspace(-1, 1, 41)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    field = 0.6 - np.sqrt(X ** 2 + Y ** 2 + Z ** 2)  # > 0 inside, as every stage-2 field
    mesh = field_to_mesh(field, np.array([-1.0, -1.0, -1.0]), g[1] - g[0])
    assert abs(mesh.volume - 4 / 3 * np.pi * 0.6 ** 3) < 0.02  # positive: the faces wind outwards
    outward = np.sum(mesh.vertex_normals * mesh.vertices, axis=1) > 0
    assert outward.all()
