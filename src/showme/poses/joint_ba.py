"""Joint bundle adjustment of a pose track: SfM points, hand keypoints and a smooth motion together.

The grasp is rigid, so the 21 hand keypoints are 21 more points fixed in the object frame, seen (by
the detector, roughly) in nearly every frame, where SfM sees its points well but only in the frames
it registered. One robust least-squares problem over

- every frame's ``cam_from_obj`` (a rotation vector perturbing the initial rotation, and a
  translation, metres),
- the SfM models' 3-D points, already placed in the object frame by their similarity (metres),
- the 21 hand keypoints in the object frame (metres),

with residuals, each divided by its standard deviation:

- SfM reprojection errors (``sigma_sfm_px``),
- hand-keypoint reprojection errors of the detector's 2-D keypoints (``sigma_hand_px``),
- the second difference of the motion (rotation, degrees, and translation, metres, per frame²):
  a 30-fps video of a held object moves smoothly (``sigma_acc_deg``, ``sigma_acc_m``),
- pose-graph edges (relative motions between two frames, such as the RGB-D odometry's links and
  loop closures of :mod:`showme.poses.depth_odometry`): the rotation (``sigma_link_deg``) and
  translation (``sigma_link_m``) of ``T_i T_j^-1`` against the measured motion,
- the hand shape against its starting shape (``sigma_shape_m``): it holds the gauge (the frame and
  the metric scale, which the hand keypoints carry),

under a soft-L1 loss ``robust_scale`` standard deviations wide, solved by scipy's trust-region
least squares with a sparse finite-difference Jacobian. After a first solve, the frames whose hand
keypoints still miss by more than ``hand_outlier_px`` (median over joints) lose their hand
observations and it is solved again. The pieces of a broken SfM run are tied to each other through
the hand keypoints (and the motion), and frames SfM missed get the hand plus the motion instead of
the hand alone.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from showme.geometry.transforms import make_transform
from showme.log import logger


@dataclass
class JointBAConfig:
    """Standard deviations of the residuals (pixels, degrees and metres per frame² for the motion,
    metres for the shape and the links), the soft-L1 width ``robust_scale`` (in standard
    deviations), the median hand error (px) beyond which a frame's detection is dropped, and the
    solver's budget (``max_nfev`` evaluations per round, ``max_points_per_model`` SfM points)."""

    sigma_sfm_px: float = 1.0
    sigma_hand_px: float = 4.0
    sigma_acc_deg: float = 0.2
    sigma_acc_m: float = 0.0005
    sigma_shape_m: float = 0.01
    sigma_link_deg: float = 0.15
    sigma_link_m: float = 0.001
    robust_scale: float = 2.5
    hand_outlier_px: float = 15.0
    min_hand_score: float = 0.0
    max_nfev: int = 40
    max_points_per_model: int = 2000

    def to_dict(self) -> dict:
        return asdict(self)


def rodrigues(w: np.ndarray) -> np.ndarray:
    """Rotation matrices ``Nx3x3`` from rotation vectors ``Nx3`` (radians), vectorised."""
    theta = np.linalg.norm(w, axis=1)
    small = theta < 1e-8
    k = w / np.where(small, 1.0, theta)[:, None]
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(theta)[:, None, None], (1 - np.cos(theta))[:, None, None]
    R = np.eye(3)[None] + s * K + c * (K @ K)
    # first order for tiny angles (the finite differences perturb from zero)
    Ks = np.zeros((len(w), 3, 3))
    Ks[:, 0, 1], Ks[:, 0, 2], Ks[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    Ks[:, 1, 0], Ks[:, 2, 0], Ks[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    R[small] = np.eye(3)[None] + Ks[small]
    return R


def log_rotation(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``Nx3`` of rotation matrices ``Nx3x3`` (angles below 180°), vectorised."""
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    theta = np.arccos(cos)
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    sin = np.sin(theta)
    f = np.where(sin > 1e-6, theta / (2 * np.where(sin > 1e-6, sin, 1.0)), 0.5)
    return v * f[:, None]


@dataclass
class Observations:
    """What the adjustment fits, with frames as indices into the track's frame list.

    ``sfm_frame``/``sfm_point``/``sfm_uv``: O SfM observations (frame index, point index into
    ``points``, pixel); ``points``: Px3 initial SfM points in the object frame (m);
    ``hand_uv``: F x 21 x 2 detector keypoints (NaN where a frame has none); ``hand_shape``: 21x3
    initial keypoints in the object frame (m); ``K``: F x 3 x 3 intrinsics; ``link_i``,
    ``link_j``, ``link_M``: L pose-graph edges, frame indices and the measured ``cam_i_from_cam_j``
    (L x 4 x 4, metres), i.e. ``T_i T_j^-1`` for the ``cam_from_obj`` poses.
    """

    sfm_frame: np.ndarray
    sfm_point: np.ndarray
    sfm_uv: np.ndarray
    points: np.ndarray
    hand_uv: np.ndarray
    hand_shape: np.ndarray
    K: np.ndarray
    link_i: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    link_j: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    link_M: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))


class _Problem:
    def __init__(self, poses0: np.ndarray, obs: Observations, conf: JointBAConfig, points0=None, shape0=None):
        self.R0 = poses0[:, :3, :3]
        self.t0 = poses0[:, :3, 3]
        self.obs, self.c = obs, conf
        self.F, self.P = len(poses0), len(obs.points)
        hv = np.all(np.isfinite(obs.hand_uv), axis=2)  # F x 21
        self.hf, self.hj = np.nonzero(hv)
        self.n_pose, self.n_pts = 6 * self.F, 3 * self.P
        self.points0 = obs.points if points0 is None else points0
        self.shape0 = obs.hand_shape if shape0 is None else shape0

    def unpack(self, x):
        w = x[:3 * self.F].reshape(-1, 3)
        t = x[3 * self.F:self.n_pose].reshape(-1, 3)
        pts = x[self.n_pose:self.n_pose + self.n_pts].reshape(-1, 3)
        shape = x[self.n_pose + self.n_pts:].reshape(21, 3)
        R = rodrigues(w) @ self.R0
        return R, t, pts, shape

    def x0(self):
        return np.concatenate([np.zeros(3 * self.F), self.t0.ravel(), np.ravel(self.points0),
                               np.ravel(self.shape0)])

    def _project(self, R, t, K, X):
        Xc = np.einsum("nij,nj->ni", R, X) + t
        z = np.maximum(Xc[:, 2], 1e-3)
        u = K[:, 0, 0] * Xc[:, 0] / z + K[:, 0, 2]
        v = K[:, 1, 1] * Xc[:, 1] / z + K[:, 1, 2]
        return np.stack([u, v], axis=1)

    def residuals(self, x):
        c, o = self.c, self.obs
        R, t, pts, shape = self.unpack(x)
        out = []
        if len(o.sfm_frame):
            f = o.sfm_frame
            uv = self._project(R[f], t[f], o.K[f], pts[o.sfm_point])
            out.append(((uv - o.sfm_uv) / c.sigma_sfm_px).ravel())
        if len(self.hf):
            f = self.hf
            uv = self._project(R[f], t[f], o.K[f], shape[self.hj])
            out.append(((uv - o.hand_uv[self.hf, self.hj]) / c.sigma_hand_px).ravel())
        if self.F >= 3:
            rel = np.einsum("nji,njk->nik", R[:-1], R[1:])  # R_i^T R_{i+1}
            w = log_rotation(rel)
            out.append((np.rad2deg(w[1:] - w[:-1]) / c.sigma_acc_deg).ravel())
            out.append(((t[2:] - 2 * t[1:-1] + t[:-2]) / c.sigma_acc_m).ravel())
        if len(o.link_i):
            i, j, M = o.link_i, o.link_j, o.link_M
            Rij = np.einsum("nik,njk->nij", R[i], R[j])  # R_i R_j^T
            E = np.einsum("nij,nkj->nik", Rij, M[:, :3, :3])  # R_i R_j^T M_R^T
            out.append((np.rad2deg(log_rotation(E)) / c.sigma_link_deg).ravel())
            tij = t[i] - np.einsum("nij,nj->ni", Rij, t[j])
            out.append(((tij - M[:, :3, 3]) / c.sigma_link_m).ravel())
        out.append(((shape - o.hand_shape) / c.sigma_shape_m).ravel())
        return np.concatenate(out)

    def sparsity(self):
        from scipy.sparse import coo_matrix

        o, F = self.obs, self.F
        rows, cols = [], []
        row = 0

        def block(n_rows_each: int, col_sets: np.ndarray):
            """``len(col_sets)`` residual groups of ``n_rows_each`` rows, each depending on its columns."""
            nonlocal row
            n, m = col_sets.shape
            r = row + np.arange(n)[:, None] * n_rows_each + np.arange(n_rows_each)[None, :]  # n x k
            rows.append(np.repeat(r, m, axis=1).ravel())
            cols.append(np.tile(col_sets, (1, n_rows_each)).ravel())
            row += n * n_rows_each

        def pose_cols(f):
            f = np.asarray(f)[:, None]
            return np.hstack([3 * f + np.arange(3), 3 * F + 3 * f + np.arange(3)])

        if len(o.sfm_frame):
            p = o.sfm_point[:, None]
            block(2, np.hstack([pose_cols(o.sfm_frame), self.n_pose + 3 * p + np.arange(3)]))
        base = self.n_pose + self.n_pts
        if len(self.hf):
            block(2, np.hstack([pose_cols(self.hf), base + 3 * self.hj[:, None] + np.arange(3)]))
        if F >= 3:
            i = np.arange(F - 2)[:, None]
            trip = np.hstack([3 * (i + k) + np.arange(3) for k in range(3)])
            block(3, trip)
            block(3, trip + 3 * F)
        if len(o.link_i):
            both = np.hstack([pose_cols(o.link_i), pose_cols(o.link_j)])
            block(3, both)
            block(3, both)
        block(1, base + np.arange(63)[:, None])
        r, c = np.concatenate(rows), np.concatenate(cols)
        return coo_matrix((np.ones(len(r), np.int8), (r, c)), shape=(row, base + 63)).tocsr()


def joint_bundle_adjust(poses0: np.ndarray, obs: Observations, conf: JointBAConfig | None = None
                        ) -> tuple[np.ndarray, np.ndarray, dict]:
    """Refined ``cam_from_obj`` (F x 4 x 4) and hand keypoints (21x3, object frame), and a summary.

    ``poses0``: F x 4 x 4 initial poses of consecutive frames (every frame needs one: gaps filled
    beforehand); ``obs``: :class:`Observations`.
    """
    from scipy.optimize import least_squares

    conf = conf or JointBAConfig()
    obs = Observations(**{k: np.asarray(v) for k, v in obs.__dict__.items()})
    info: dict = {"frames": len(poses0), "sfm_points": len(obs.points), "sfm_observations": len(obs.sfm_frame),
                  "links": len(obs.link_i), "settings": conf.to_dict()}
    hand_rms = []
    pts0 = shape0 = None
    for rnd in range(2):
        prob = _Problem(np.asarray(poses0, float), obs, conf, pts0, shape0)
        res = least_squares(prob.residuals, prob.x0(), jac_sparsity=prob.sparsity(), method="trf",
                            loss="soft_l1", f_scale=conf.robust_scale, x_scale="jac", max_nfev=conf.max_nfev,
                            tr_solver="lsmr", verbose=0)
        R, t, pts, shape = prob.unpack(res.x)
        # hand keypoints that still miss by far: a wrong detection (a flipped hand, another hand)
        uv = np.full(obs.hand_uv.shape, np.nan)
        if len(prob.hf):
            uv[prob.hf, prob.hj] = prob._project(R[prob.hf], t[prob.hf], obs.K[prob.hf], shape[prob.hj])
        err = np.linalg.norm(uv - obs.hand_uv, axis=2)  # F x 21, NaN without a detection
        per_frame = np.full(len(poses0), np.nan)
        seen = np.isfinite(err).any(axis=1)
        per_frame[seen] = np.nanmedian(err[seen], axis=1)
        bad = np.isfinite(per_frame) & (per_frame > conf.hand_outlier_px)
        hand_rms.append(float(np.sqrt(np.nanmean(err**2))) if len(prob.hf) else None)
        info[f"round{rnd}"] = {"cost": float(res.cost), "nfev": int(res.nfev), "hand_outlier_frames": int(bad.sum()),
                               "hand_rms_px": hand_rms[-1]}
        logger.info("joint BA round %d: cost %.1f after %d evaluations, %d frames with hand outliers", rnd,
                    res.cost, res.nfev, bad.sum())
        if rnd == 0:
            if not bad.any():
                break
            hand_uv = obs.hand_uv.copy()
            hand_uv[bad] = np.nan
            obs = replace(obs, hand_uv=hand_uv)
            poses0 = np.stack([make_transform(Ri, ti) for Ri, ti in zip(R, t)])
            pts0, shape0 = pts, shape
    poses = np.stack([make_transform(Ri, ti) for Ri, ti in zip(R, t)])
    return poses, shape, info
