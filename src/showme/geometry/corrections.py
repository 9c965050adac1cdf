"""Small corrections of camera poses about the object's centre (torch, differentiable).

A pose ``cam_from_obj = [R0 | t0]`` corrected by ``xi`` (a 6-vector: rotation vector, radians, then a
shift in units of ``scale``, the object's size, so both parts are of the same order) becomes
``cam_from_obj * C(xi)``: the object is first rotated by ``xi[:3]`` about its centre ``c`` and shifted
by ``xi[3:] * scale`` (object frame), then seen by the camera. Rotating about the object rather than
the camera keeps the rotation and the shift from trading off. Stage 2's pose refinement
(:mod:`showme.recon.pose_refine`) and stage 1's silhouette coherence (:mod:`showme.poses.silhouette`)
both use it.
"""

from __future__ import annotations


def corrected_poses(R0, t0, xi, centre, scale: float):
    """``(R, t)`` (``Mx3x3``, ``Mx3``) of poses ``(R0, t0)`` corrected by ``xi`` (``Mx6``); ``centre``
    a 3-vector tensor (object frame, metres), ``scale`` metres per unit of shift."""
    import roma

    dR = roma.rotvec_to_rotmat(xi[:, :3])
    c = centre[None, :, None]
    shift = (c - dR @ c)[..., 0] + xi[:, 3:] * scale  # object frame
    return R0 @ dR, (R0 @ shift[..., None])[..., 0] + t0
