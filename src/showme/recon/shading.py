"""Shading fixed in the camera frame: an order-2 spherical-harmonics irradiance of the camera-frame normal.

In a SHOWMe recording the camera and the room's lights are static while the
hand-object turns, so a surface point's brightness changes from frame to
frame with its normal *in the camera frame*. A colour model ``albedo(x) *
E(R n(x))``, with one irradiance ``E`` shared by all frames, explains that
change (ambient plus clamped-cosine lights are within a few percent of an
order-2 SH irradiance) instead of leaving it to the geometry.
"""

from __future__ import annotations


def sh_shading(n, coeffs):
    """Order-2 real spherical-harmonics irradiance ``...`` of unit normals ``...x3`` (camera frame) with
    9 ``coeffs`` (``[1, 0, ...]`` = no shading)."""
    import torch

    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    basis = torch.stack([torch.ones_like(x), y, z, x, x * y, y * z, 3 * z * z - 1, x * z, x * x - y * y], -1)
    return (basis * coeffs).sum(-1)


def unshaded_coeffs(device):
    """The 9 coefficients of a constant irradiance of 1."""
    import torch

    c = torch.zeros(9, device=device)
    c[0] = 1.0
    return c
