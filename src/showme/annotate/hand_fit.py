"""Step 4: register a parametric hand to the hand part of the scan (SHOWMe's objective).

1. Keypoints first: the hand's 21 keypoints fitted to given 3-D keypoints in the scan frame (manual
   clicks, or the detector's keypoints lifted with the depth and the annotation poses): the global
   placement by Procrustes, then pose, shape and placement by L-BFGS with a small pose prior.
2. The surface objective of the paper: the mean over ``samples`` points of the scan of the squared
   distance to the nearer of the hand and the object meshes, plus ``normal_weight`` (λ = 1 mm²) times
   the squared difference of the normals there; L-BFGS. The hand surface is represented by points at
   fixed barycentric coordinates on its faces (so that they move with the vertices); each objective
   evaluation pairs every scan point with its nearest hand point (KD-tree) and nearest object point.
   A reverse term (each hand point to its nearest scan point, weight ``reverse_weight``) is added: the
   one-sided objective alone stalls in local minima well above its value at the true hand.

The result is the fitted hand mesh in the scan frame (the release's ``gt_mesh/mano_mesh/mano.obj``)
and its parameters.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from showme.log import logger


@dataclass
class HandFitConfig:
    """Settings of the hand registration (distances in metres).

    Attributes:
        hand_model: ``anny`` or ``mano`` (with ``mano_path``).
        samples: scan points of the surface objective (30k in the paper).
        hand_samples: points on the hand surface that stand for it.
        normal_weight: λ of the normal term (m²; 1 mm² = 1e-6).
        keypoint_iterations, surface_iterations: L-BFGS iterations of the two stages.
        pose_prior: weight of the squared pose parameters (radians²) in both stages.
        shape_prior: weight of the squared shape parameters.
        reverse_weight: weight of the reverse term (mean over the hand's points of the squared distance
            to the nearest scan point; not in the paper): without it the one-sided objective lets parts
            of the hand drift where no scan point pulls them back.
        optimizer: ``lbfgs`` (the paper's) or ``adam``.
    """

    hand_model: str = "anny"
    mano_path: str | None = None
    samples: int = 30000
    hand_samples: int = 30000
    normal_weight: float = 1e-6
    keypoint_iterations: int = 150
    surface_iterations: int = 450
    pose_prior: float = 1e-6
    shape_prior: float = 1e-6
    optimizer: str = "lbfgs"
    reverse_weight: float = 1.0
    seed: int = 0


@dataclass
class HandFit:
    """The fitted hand: ``vertices`` ``Vx3`` and ``faces`` in the scan frame, its 21 ``keypoints``, the
    parameters, the objective before/after the surface stage, and the run time."""

    vertices: np.ndarray
    faces: np.ndarray
    keypoints: np.ndarray
    params: dict
    keypoint_rmse_m: float
    surface_loss: dict
    seconds: float


def _rigid(g, t, X):
    import roma

    return X @ roma.rotvec_to_rotmat(g).T + t


def _lbfgs(params, closure, iterations):
    import torch

    opt = torch.optim.LBFGS(params, lr=1.0, max_iter=iterations, history_size=20, line_search_fn="strong_wolfe",
                            tolerance_grad=1e-12, tolerance_change=1e-14)
    opt.step(closure)


def fit_hand_keypoints(model, target: np.ndarray, cfg: HandFitConfig):
    """Pose, shape and placement (rotation vector, translation) fitting ``model``'s keypoints to
    ``target`` (``21x3``, scan frame); returns the torch parameters and the keypoint RMSE (m)."""
    import torch

    from showme.geometry.procrustes import umeyama
    from showme.geometry.rotations import matrix_to_rotvec

    pose = torch.zeros(model.pose_size, dtype=torch.float64)
    shape = torch.zeros(model.shape_size, dtype=torch.float64)
    with torch.no_grad():
        _, kp0 = model.forward(pose, shape)
    _, R, t0 = umeyama(kp0.numpy(), target, with_scale=False)
    g = torch.as_tensor(matrix_to_rotvec(R), dtype=torch.float64)
    t = torch.as_tensor(t0, dtype=torch.float64)
    tgt = torch.as_tensor(target, dtype=torch.float64)
    for p in (pose, shape, g, t):
        p.requires_grad_(True)

    def closure():
        opt_zero([pose, shape, g, t])
        _, kp = model.forward(pose, shape)
        loss = ((_rigid(g, t, kp) - tgt) ** 2).sum(-1).mean() + cfg.pose_prior * (pose ** 2).sum() \
            + cfg.shape_prior * (shape ** 2).sum()
        loss.backward()
        return loss

    _lbfgs([pose, shape, g, t], closure, cfg.keypoint_iterations)
    with torch.no_grad():
        _, kp = model.forward(pose, shape)
        rmse = float(torch.sqrt(((_rigid(g, t, kp) - tgt) ** 2).sum(-1).mean()))
    return (pose, shape, g, t), rmse


def opt_zero(params):
    for p in params:
        if p.grad is not None:
            p.grad = None


def surface_sampler(model, pose, shape, count: int, rng: np.random.Generator):
    """Points that stand for the hand's surface and move with its vertices: ``count`` faces drawn by area
    (of the hand at ``pose``, ``shape``) and fixed barycentric coordinates in each. Returns the faces'
    vertex indices ``count x 3`` (torch long) and the coordinates ``count x 3``; a point is
    ``(bary[:, :, None] * V[fsel]).sum(1)``."""
    import torch

    faces = torch.as_tensor(np.asarray(model.faces), dtype=torch.long)
    with torch.no_grad():
        V0, _ = model.forward(pose, shape)
    tri = V0[faces].numpy()
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    fidx = rng.choice(len(area), size=count, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    bary = torch.as_tensor(np.stack([1 - r1, r1 * (1 - r2), r1 * r2], -1))
    return faces[torch.as_tensor(fidx)], bary


def fit_hand_surface(model, params, scan_pts: np.ndarray, scan_nrm: np.ndarray, obj_pts: np.ndarray | None,
                     obj_nrm: np.ndarray | None, cfg: HandFitConfig) -> dict:
    """Refine ``params`` (pose, shape, g, t) on the paper's surface objective (see the module
    docstring); returns the objective (m²) before and after."""
    import torch

    pose, shape, g, t = params
    fsel, bary = surface_sampler(model, pose, shape, cfg.hand_samples, np.random.default_rng(cfg.seed))
    P = torch.as_tensor(scan_pts)
    N = torch.as_tensor(scan_nrm)
    scan_tree = cKDTree(scan_pts)
    lam = cfg.normal_weight
    if obj_pts is not None and len(obj_pts):
        d, j = cKDTree(obj_pts).query(scan_pts, workers=-1)
        obj_term = torch.as_tensor(d ** 2 + lam * ((scan_nrm - obj_nrm[j]) ** 2).sum(-1))
    else:
        obj_term = torch.full((len(scan_pts),), np.inf, dtype=torch.float64)

    def objective():
        V, _ = model.forward(pose, shape)
        Vs = _rigid(g, t, V)
        tri = Vs[fsel]
        S = (bary[:, :, None] * tri).sum(1)
        n = torch.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], dim=-1)
        n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        _, j = cKDTree(S.detach().numpy()).query(scan_pts, workers=-1)
        jt = torch.as_tensor(j)
        hand_term = ((P - S[jt]) ** 2).sum(-1) + lam * ((N - n[jt]) ** 2).sum(-1)
        data = torch.minimum(hand_term, obj_term).mean()
        total = data
        if cfg.reverse_weight > 0:
            _, k = scan_tree.query(S.detach().numpy(), workers=-1)
            total = total + cfg.reverse_weight * ((S - P[torch.as_tensor(k)]) ** 2).sum(-1).mean()
        return data, total + cfg.pose_prior * (pose ** 2).sum() + cfg.shape_prior * (shape ** 2).sum()

    with torch.no_grad():
        before = float(objective()[0])

    def closure():
        opt_zero([pose, shape, g, t])
        _, loss = objective()
        loss.backward()
        return loss

    if cfg.optimizer == "lbfgs":
        for _ in range(3):  # restarts refresh L-BFGS's memory after the pairings have changed
            _lbfgs([pose, shape, g, t], closure, max(1, cfg.surface_iterations // 3))
    else:
        opt = torch.optim.Adam([{"params": [pose], "lr": 0.01}, {"params": [shape], "lr": 0.02},
                                {"params": [g], "lr": 0.003}, {"params": [t], "lr": 3e-4}])
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: 0.03 ** (k / max(1, cfg.surface_iterations - 1)))
        for _ in range(cfg.surface_iterations):
            closure()
            opt.step()
            sched.step()
    with torch.no_grad():
        after = float(objective()[0])
    return {"before_mm2": round(before * 1e6, 4), "after_mm2": round(after * 1e6, 4)}


def register_hand(scan_mesh, object_mesh, keypoints_scan: np.ndarray, cfg: HandFitConfig | None = None) -> HandFit:
    """Fit the hand (``cfg.hand_model``) to the scan (``trimesh``, metres, scan frame) given initial
    3-D keypoints ``21x3`` in the scan frame; ``object_mesh`` (in the scan frame) explains the
    object's part of the scan (``None``: every scan point is compared with the hand only)."""
    import torch

    from showme.annotate.hand_models import hand_model
    from showme.geometry.sampling import sample_triangles

    cfg = cfg or HandFitConfig()
    t0 = time.time()
    model = hand_model(cfg.hand_model, cfg.mano_path)
    params, kp_rmse = fit_hand_keypoints(model, np.asarray(keypoints_scan, np.float64), cfg)
    logger.info("hand registration: keypoints fitted (RMSE %.1f mm)", kp_rmse * 1e3)
    scan_pts, scan_nrm = sample_triangles(scan_mesh.vertices, scan_mesh.faces, cfg.samples, seed=cfg.seed)
    obj_pts = obj_nrm = None
    if object_mesh is not None:
        obj_pts, obj_nrm = sample_triangles(object_mesh.vertices, object_mesh.faces, 200000, seed=cfg.seed + 1)
    loss = fit_hand_surface(model, params, scan_pts, scan_nrm, obj_pts, obj_nrm, cfg)
    logger.info("hand registration: surface objective %.3f -> %.3f mm²", loss["before_mm2"], loss["after_mm2"])
    pose, shape, g, t = params
    with torch.no_grad():
        V, kp = model.forward(pose, shape)
        V, kp = _rigid(g, t, V).numpy(), _rigid(g, t, kp).numpy()
    out = {"hand_model": model.name, "pose": pose.detach().numpy().round(6).tolist(),
           "shape": shape.detach().numpy().round(6).tolist(), "global_rotvec": g.detach().numpy().round(8).tolist(),
           "global_translation_m": t.detach().numpy().round(8).tolist()}
    return HandFit(V, np.asarray(model.faces), kp, out, kp_rmse, loss, time.time() - t0)
