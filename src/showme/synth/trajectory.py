"""Smooth rigid motion of the held object in front of a static camera, as in the SHOWMe capture.

The person turns the object with the wrist and forearm: the motion is a twist
about the forearm (unbounded, so every side is seen), a bounded swing of the
forearm (up to ``max_swing_deg`` from its rest direction), and a small
translation, with angular speeds that vary smoothly and a few pauses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from showme.geometry.rotations import rotation_about_axis, rotvec_to_matrix
from showme.geometry.transforms import make_transform


@dataclass
class MotionConfig:
    """Motion settings: frame rate (Hz), mean twist speed (deg/s), swing bound (deg), translation (m),
    camera distance (m), number of pauses and their duration (s)."""

    fps: float = 30.0
    twist_speed_deg_s: float = 55.0
    max_swing_deg: float = 50.0
    swing_speed_deg_s: float = 25.0
    translation_m: float = 0.03
    distance_m: float = 0.5
    pauses: int = 2
    pause_s: float = 0.6


def _smooth_noise(rng: np.random.Generator, n: int, knots: int) -> np.ndarray:
    """A smooth random curve in [-1, 1] sampled at ``n`` points (cubic interpolation of ``knots`` values)."""
    from scipy.interpolate import CubicSpline

    k = max(knots, 4)
    xs = np.linspace(0, 1, k)
    ys = rng.uniform(-1, 1, k)
    return np.clip(CubicSpline(xs, ys, bc_type="natural")(np.linspace(0, 1, n)), -1, 1)


def speed_profile(n: int, cfg: MotionConfig, rng: np.random.Generator) -> np.ndarray:
    """Per-frame speed factor in [0, 1.5]: smoothly varying, with ``cfg.pauses`` smooth stops."""
    f = 1.0 + 0.4 * _smooth_noise(rng, n, max(4, n // 45))
    t = np.arange(n) / cfg.fps
    duration = n / cfg.fps
    for _ in range(cfg.pauses):
        if duration < 4 * cfg.pause_s:
            break
        c = rng.uniform(0.15, 0.85) * duration
        f *= 1.0 - np.exp(-0.5 * ((t - c) / (cfg.pause_s / 2)) ** 2)
    return np.clip(f, 0.0, 1.5)


def object_trajectory(n: int, arm_dir_obj: np.ndarray, cfg: MotionConfig, rng: np.random.Generator,
                      centre_obj: np.ndarray | None = None) -> np.ndarray:
    """``n x 4 x 4`` ``cam_from_obj`` poses.

    Args:
        arm_dir_obj: unit direction of the forearm (from the wrist towards the elbow) in the object frame.
        centre_obj: the point of the object frame kept near the optical axis (default: the origin).
    The forearm points down and away from the camera in the rest direction, the
    object twists about it (about 2 turns at the default speed over 10 s) and
    swings within ``max_swing_deg``.
    """
    centre_obj = np.zeros(3) if centre_obj is None else np.asarray(centre_obj, float)
    arm = np.asarray(arm_dir_obj, float) / np.linalg.norm(arm_dir_obj)
    # rest orientation: the forearm towards (camera) down-right-back
    rest_dir = np.array([0.35, 0.75, 0.55])
    rest_dir /= np.linalg.norm(rest_dir)
    R0 = _rotation_between(arm, rest_dir)
    speed = speed_profile(n, cfg, rng)
    # motion time: everything advances with the speed, so a pause freezes the whole motion
    progress = np.concatenate([[0.0], np.cumsum(speed[1:])])
    tau = progress / max(progress[-1], 1e-9) * (n - 1)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    twist = sign * np.deg2rad(cfg.twist_speed_deg_s) / cfg.fps * progress + rng.uniform(0, 2 * np.pi)

    def curve(knots):
        c = _smooth_noise(rng, n, knots)
        return np.interp(tau, np.arange(n), c)

    sx, sy = curve(max(4, n // 60)), curve(max(4, n // 60))
    swing_max = np.deg2rad(cfg.max_swing_deg)
    e1 = np.cross(rest_dir, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(rest_dir, e1)
    trans = np.stack([curve(max(4, n // 50)) for _ in range(3)], axis=1) * cfg.translation_m
    trans[:, 2] *= 1.5
    out = np.zeros((n, 4, 4))
    for i in range(n):
        R_twist = rotation_about_axis(rest_dir, twist[i])
        R_swing = rotvec_to_matrix(swing_max * (sx[i] * e1 + sy[i] * e2))
        R = R_swing @ R_twist @ R0
        t = np.array([0.0, 0.0, cfg.distance_m]) + trans[i] - R @ centre_obj
        out[i] = make_transform(R, t)
    return out


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    v = np.cross(a, b)
    c = float(np.clip(a @ b, -1, 1))
    if np.linalg.norm(v) < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return rotation_about_axis(perp, np.pi)
    return rotation_about_axis(v, float(np.arccos(c)))
