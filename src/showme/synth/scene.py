"""Building the meshes of one synthetic sequence: textured object, coloured hand, sleeved forearm,
and the textured hand+object scan written as ``homesh.obj``."""

from __future__ import annotations

import numpy as np


def textured_object(mesh, albedo: np.ndarray):
    """A copy of ``mesh`` (with ``uv``) carrying ``albedo`` (``HxWx3`` uint8) as its texture."""
    import trimesh
    from PIL import Image

    m = mesh.copy()
    m.visual = trimesh.visual.TextureVisuals(uv=np.asarray(mesh.visual.uv),
                                             material=trimesh.visual.material.SimpleMaterial(
                                                 image=Image.fromarray(albedo), diffuse=[255, 255, 255, 255]))
    return m


def coloured_hand(vertices: np.ndarray, faces: np.ndarray, skin_rgb, rng: np.random.Generator):
    """The hand mesh with its skin tone and a faint per-vertex variation."""
    import trimesh

    base = np.asarray(skin_rgb, float)
    col = np.clip(base[None] * rng.uniform(0.94, 1.04, (len(vertices), 1)), 0, 255).astype(np.uint8)
    colors = np.concatenate([col, np.full((len(vertices), 1), 255, np.uint8)], axis=1)
    return trimesh.Trimesh(vertices, faces, vertex_colors=colors, process=False)


def forearm(hand_vertices_handframe: np.ndarray, obj_from_hand: np.ndarray, sleeve_rgb,
            length: float = 0.28, sections: int = 40):
    """An elliptic-cylinder forearm in a sleeve, from just inside the wrist to ``length`` (m) towards
    the elbow (hand -y), sized by the wrist cross-section, in the object frame.

    Returns the mesh and the unit forearm direction (wrist -> elbow) in the object frame.
    """
    import trimesh

    V = hand_vertices_handframe
    ring = V[(V[:, 1] > 0.0) & (V[:, 1] < 0.02)]
    centre = ring.mean(0)
    rx = 0.5 * np.ptp(ring[:, 0]) * 1.12 + 0.002
    rz = 0.5 * np.ptp(ring[:, 2]) * 1.12 + 0.002
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    ys = np.linspace(0.012, -length, 12)
    grow = 1.0 + 0.25 * (np.clip(-ys, 0, None) / length)  # the forearm widens towards the elbow
    verts = np.concatenate([np.stack([centre[0] + rx * g * np.cos(ang), np.full(sections, y),
                                      centre[2] + rz * g * np.sin(ang)], axis=1) for y, g in zip(ys, grow)])
    faces = []
    for i in range(len(ys) - 1):
        for j in range(sections):
            a, b = i * sections + j, i * sections + (j + 1) % sections
            c, d = a + sections, b + sections
            faces += [[a, c, b], [b, c, d]]
    verts = np.vstack([verts, [[centre[0], ys[-1], centre[2]]]])
    last = (len(ys) - 1) * sections
    faces += [[last + (j + 1) % sections, last + j, len(verts) - 1] for j in range(sections)]
    mesh = trimesh.Trimesh(verts, np.asarray(faces), process=False)
    mesh.fix_normals()
    col = np.array(list(sleeve_rgb) + [255], np.uint8)
    mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=np.tile(col, (len(mesh.vertices), 1)))
    mesh.apply_transform(obj_from_hand)
    direction = obj_from_hand[:3, :3] @ np.array([0.0, -1.0, 0.0])
    return mesh, direction


def scan_mesh(object_mesh, albedo: np.ndarray, hand_vertices: np.ndarray, hand_faces: np.ndarray, skin_rgb):
    """The hand+object scan as one textured mesh: a texture atlas with the object's albedo on its left
    half and the skin colour on its right half."""
    import trimesh
    from PIL import Image

    h, w = albedo.shape[:2]
    atlas = np.zeros((h, 2 * w, 3), np.uint8)
    atlas[:, :w] = albedo
    atlas[:, w:] = np.asarray(skin_rgb, np.uint8)
    uv_obj = np.asarray(object_mesh.visual.uv, float).copy()
    uv_obj[:, 0] = np.clip(uv_obj[:, 0] % 1.0, 0, 1) * 0.5
    uv_hand = np.tile([0.75, 0.5], (len(hand_vertices), 1))
    V = np.vstack([object_mesh.vertices, hand_vertices])
    F = np.vstack([object_mesh.faces, np.asarray(hand_faces) + len(object_mesh.vertices)])
    m = trimesh.Trimesh(V, F, process=False)
    m.visual = trimesh.visual.TextureVisuals(uv=np.vstack([uv_obj, uv_hand]),
                                             material=trimesh.visual.material.SimpleMaterial(
                                                 image=Image.fromarray(atlas)))
    return m
