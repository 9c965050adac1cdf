"""Geometry core: rigid and similarity transforms, rotations, Procrustes,
trajectory alignment, pinhole cameras, PnP, surface sampling, ray casting,
point clouds and their registration (Open3D).

Conventions: metres and radians; a pose ``cam_from_obj`` is a 4x4 matrix that
maps object (scan) coordinates to camera coordinates; arrays are float64
unless a docstring says otherwise; leading ``...`` dimensions batch.
"""

from showme.geometry.transforms import (
    camera_center,
    compose,
    decompose_sim3,
    invert,
    is_finite_transform,
    make_sim3,
    make_transform,
    transform_points,
)

__all__ = [
    "camera_center",
    "compose",
    "decompose_sim3",
    "invert",
    "is_finite_transform",
    "make_sim3",
    "make_transform",
    "transform_points",
]
