"""The object library: vendored YCB scans, procedural shapes, and any mesh the user passes.

Every object is returned centred on its bounding-box centre, in metres, with
UV coordinates (procedural shapes and UV-less user meshes get a spherical
projection), and a size class: ``small`` when its largest side is under
``SMALL_MAX_EXTENT_M``, else ``large``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from showme.errors import ShowmeError

SMALL_MAX_EXTENT_M = 0.12
YCB_NAMES = ("003_cracker_box", "004_sugar_box", "006_mustard_bottle", "010_potted_meat_can", "011_banana",
             "021_bleach_cleanser", "025_mug", "035_power_drill")
PROCEDURAL_NAMES = ("sphere", "cube", "can", "bottle", "long_box")


@dataclass
class SynthObject:
    """A library object: ``mesh`` (trimesh, metres, centred, with ``uv``), its name, source and size class."""

    name: str
    mesh: object
    source: str

    @property
    def extent(self) -> float:
        return float(self.mesh.extents.max())

    @property
    def size_class(self) -> str:
        return "small" if self.extent < SMALL_MAX_EXTENT_M else "large"


def library_names() -> list[str]:
    return list(YCB_NAMES) + list(PROCEDURAL_NAMES)


def _spherical_uv(vertices: np.ndarray) -> np.ndarray:
    d = vertices - vertices.mean(0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    u = 0.5 + np.arctan2(d[:, 0], d[:, 2]) / (2 * np.pi)
    v = 0.5 + np.arcsin(np.clip(d[:, 1], -1, 1)) / np.pi
    return np.stack([u, v], axis=1)


def _procedural(name: str):
    import trimesh

    if name == "sphere":
        m = trimesh.creation.icosphere(subdivisions=4, radius=0.035)
    elif name == "cube":
        m = trimesh.creation.box(extents=(0.06, 0.06, 0.06))
        m = m.subdivide().subdivide().subdivide()
    elif name == "can":
        m = trimesh.creation.cylinder(radius=0.033, height=0.1, sections=48)
        m = m.subdivide()
    elif name == "bottle":
        body = trimesh.creation.cylinder(radius=0.036, height=0.16, sections=48)
        neck = trimesh.creation.cylinder(radius=0.015, height=0.05, sections=32)
        neck.apply_translation([0, 0, 0.1])
        m = trimesh.util.concatenate([body, neck]).subdivide()
    elif name == "long_box":
        m = trimesh.creation.box(extents=(0.05, 0.08, 0.20)).subdivide().subdivide().subdivide()
    else:
        raise KeyError(name)
    return m


def _with_uv(mesh):
    import trimesh

    uv = getattr(mesh.visual, "uv", None)
    if uv is None or len(uv) != len(mesh.vertices):
        mesh.visual = trimesh.visual.TextureVisuals(uv=_spherical_uv(np.asarray(mesh.vertices)))
    return mesh


def _centred(mesh):
    mesh.apply_translation(-mesh.bounds.mean(0))
    return mesh


def load_object(name_or_path: str | Path) -> SynthObject:
    """An object of the library by name, or a user mesh by path (mm meshes are scaled to metres)."""
    import trimesh

    name = str(name_or_path)
    if name in YCB_NAMES:
        ref = resources.files("showme") / "assets" / "ycb" / name / "textured_simple_2000.obj"
        with resources.as_file(ref) as p, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh = trimesh.load(str(p), force="mesh", process=False)
        return SynthObject(name, _centred(_with_uv(mesh)), "YCB (CC BY 4.0)")
    if name in PROCEDURAL_NAMES:
        return SynthObject(name, _centred(_with_uv(_procedural(name))), "procedural")
    p = Path(name)
    if not p.is_file():
        raise ShowmeError(f"unknown object '{name}'", None,
                          f"use a mesh file or one of: {', '.join(library_names())}")
    from showme.data.meshes import load_geometry

    g = load_geometry(p, allow_cloud=False)
    mesh = g.mesh
    if not mesh.is_volume and len(mesh.faces) < 4:
        raise ShowmeError("the object mesh is too small to grasp", p, "pass a closed mesh")
    if not (0.02 <= float(mesh.extents.max()) <= 0.5):
        raise ShowmeError(f"object is {mesh.extents.max():.3f} m across: a hand cannot hold it", p,
                          "pass a mesh of a hand-held object (2-50 cm; mm and m units are recognised)")
    return SynthObject(p.stem, _centred(_with_uv(mesh)), f"user mesh {p}")
