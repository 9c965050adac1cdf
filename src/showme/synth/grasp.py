"""Fitting an anny hand grasp to an object: the three SHOWMe grasp types.

The hand approaches the object along a random direction perpendicular to the
axis its fingers wrap around, stops when any part of it touches, then closes
its fingers (thumb opposition, then all joints coupled, then the distal two,
then the last), each stage stopping at contact, found by a coarse then a
fine search over the joint angle. Contact and penetration are measured with
a signed distance to the object surface.

Grasp types (SHOWMe): ``power`` (palm on the object, fingers wrapped around
it, in its middle), ``use`` (fingertips towards one end, palm off the
surface), ``handover`` (fingertips on one end of the object, most of it free).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from showme.geometry.sampling import sample_triangles
from showme.synth.hand import FINGERS, AnnyHand, HandPose

GRASP_TYPES = ("power", "use", "handover")
CONTACT_MM = 1.0  # a finger stops this close to the surface
TOUCH_MM = 4.0  # a finger segment within this distance is in contact

#: per grasp type: palm standoff (m), position along the object's long axis (fraction of its length, range)
GRASP_PARAMS = {
    "power": {"standoff": 0.0, "along": (-0.12, 0.12)},
    "use": {"standoff": 0.012, "along": (0.18, 0.28)},
    "handover": {"standoff": 0.015, "along": (0.22, 0.30)},
}
#: maximum angles (degrees): finger joints base/middle/distal, thumb joints, thumb opposition
MAX_FLEX_DEG = np.array([[35.0, 45.0, 55.0]] + [[85.0, 100.0, 75.0]] * 4)
MAX_OPPOSITION_DEG = 75.0
APPROACH_FLEX_DEG = -8.0
APPROACH_OPPOSITION_DEG = -25.0
COUPLING = np.array([1.0, 1.1, 0.8])


class ObjectSDF:
    """Approximate signed distance to a mesh surface (metres, > 0 outside), from dense samples and normals.

    The magnitude is the distance to the nearest sample; the sign is the majority, over the ``k``
    nearest samples, of the side of their tangent plane the point is on (robust to the few flipped
    normals of real scans, far from the surface too).
    """

    def __init__(self, mesh, samples: int = 60_000, seed: int = 0, k: int = 8):
        pts, normals = sample_triangles(mesh.vertices, mesh.faces, samples, seed)
        self.points, self.normals = pts, normals
        self.tree = cKDTree(pts)
        self.k = k

    def __call__(self, P: np.ndarray) -> np.ndarray:
        P = np.asarray(P, dtype=np.float64)
        Q = P.reshape(-1, 3)
        d, j = self.tree.query(Q, k=self.k, workers=-1)
        side = np.einsum("nkj,nkj->nk", Q[:, None, :] - self.points[j], self.normals[j])
        outside = np.sum(np.sign(side), axis=1) >= 0
        return np.where(outside, d[:, 0], -d[:, 0]).reshape(P.shape[:-1])


@dataclass
class GraspResult:
    """A fitted grasp. Arrays are in the object frame (metres).

    Attributes:
        grasp_type: power | use | handover.
        obj_from_hand: ``4x4`` placing the hand frame in the object frame.
        pose: the hand pose (flexion, opposition, phenotype).
        vertices: ``Vx3`` hand vertices; keypoints: ``21x3``.
        contacts: fingers whose distal part touches the object (within TOUCH_MM).
        penetration_mm: deepest hand vertex inside the object (0 when none).
        contact_mm: per finger, the smallest distance of the finger to the surface.
    """

    grasp_type: str
    obj_from_hand: np.ndarray
    pose: HandPose
    vertices: np.ndarray
    keypoints: np.ndarray
    contacts: list[str] = field(default_factory=list)
    penetration_mm: float = 0.0
    contact_mm: dict = field(default_factory=dict)
    attempts: int = 1

    def summary(self) -> dict:
        return {"grasp_type": self.grasp_type, "fingers_in_contact": self.contacts,
                "penetration_mm": round(self.penetration_mm, 3),
                "finger_surface_distance_mm": {k: round(v, 2) for k, v in self.contact_mm.items()},
                "flexion_deg": np.rad2deg(self.pose.flexion).round(1).tolist(),
                "thumb_opposition_deg": round(float(np.rad2deg(self.pose.thumb_opposition)), 1),
                "attempts": self.attempts}


def _principal_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = points - points.mean(0)
    _, s, Vt = np.linalg.svd(c, full_matrices=False)
    lengths = np.ptp(c @ Vt.T, axis=0)
    return Vt, lengths


def _transform(R, p, V):
    return V @ R.T + p


class _Closer:
    """Batched searches over hand joint angles against an object SDF."""

    def __init__(self, hand: AnnyHand, sdf: ObjectSDF, R: np.ndarray, p: np.ndarray):
        self.hand, self.sdf, self.R, self.p = hand, sdf, R, p
        self.masks = {f: [hand.finger_vertex_mask(f, k) for k in range(3)] for f in FINGERS}

    def min_sd(self, poses: list[HandPose], masks: list[np.ndarray]) -> np.ndarray:
        """``B x len(masks)``: for each pose, the smallest signed distance of each vertex subset."""
        used = np.logical_or.reduce(masks)  # the SDF only where a subset asks for it (the same minima)
        column = np.cumsum(used) - 1  # a used vertex's column in ``sd``
        V = self.hand.forward_batch(poses)["vertices"][:, used]
        sd = self.sdf(_transform(self.R, self.p, V))
        return np.stack([sd[:, column[m]].min(axis=1) for m in masks], axis=1)

    def search(self, base: HandPose, apply, fingers, max_value: float, masks, coarse: int = 16, fine: int = 10):
        """Per finger, the increment in [0, max] of ``apply(pose, finger, value)`` that brings the
        finger to the surface: the last value before contact, or (when it never touches) the value
        of closest approach. A coarse grid then a fine one around the choice.

        Returns the chosen value per finger and whether each touched.
        """
        lo = {f: 0.0 for f in fingers}
        hi = {f: max_value for f in fingers}
        best = {f: 0.0 for f in fingers}
        touched = {f: False for f in fingers}
        for n in (coarse, fine):
            grids = {f: np.linspace(lo[f], hi[f], n) for f in fingers}
            poses = []
            for i in range(n):
                pose = base.copy()
                for f in fingers:
                    apply(pose, f, grids[f][i])
                poses.append(pose)
            sd = self.min_sd(poses, [masks[f] for f in fingers])
            for k, f in enumerate(fingers):
                g = grids[f]
                bad = np.nonzero(sd[:, k] < CONTACT_MM * 1e-3)[0]
                if len(bad):
                    first = int(bad[0])
                    touched[f] = True
                    best[f] = g[max(first - 1, 0)]
                    lo[f], hi[f] = g[max(first - 1, 0)], g[first]
                else:
                    i = int(np.argmin(sd[:, k]))
                    best[f] = g[i]
                    lo[f], hi[f] = g[max(i - 1, 0)], g[min(i + 1, n - 1)]
        return best, touched


def _place_thumb(closer: "_Closer", pose: HandPose) -> HandPose:
    opps = np.deg2rad(np.arange(-40.0, MAX_OPPOSITION_DEG + 1e-9, 7.5))
    flexes = np.deg2rad(np.arange(-10.0, 61.0, 7.5))
    cands = []
    for o in opps:
        for fl in flexes:
            pz = pose.copy()
            pz.thumb_opposition = float(o)
            pz.flexion[0] = fl * COUPLING
            cands.append(pz)
    thumb_all = closer.masks["thumb"][0]
    thumb_tip = closer.masks["thumb"][1]
    sd = np.concatenate([closer.min_sd(cands[i:i + 128], [thumb_all, thumb_tip])
                         for i in range(0, len(cands), 128)])
    ok = sd[:, 0] >= CONTACT_MM * 1e-3
    if not ok.any():
        return pose
    score = np.where(ok, sd[:, 1], np.inf)
    return cands[int(np.argmin(score))]


MIN_CONTACTS = 3
MAX_ATTEMPTS = 8


def fit_grasp(hand: AnnyHand, obj_mesh, grasp_type: str, rng: np.random.Generator,
              phenotype: dict | None = None, sdf: ObjectSDF | None = None) -> GraspResult:
    """Fit a hand of ``phenotype`` to ``obj_mesh`` (metres, centred) in a grasp of ``grasp_type``.

    Approach directions are drawn until at least ``MIN_CONTACTS`` fingers touch
    the object (up to ``MAX_ATTEMPTS``; the grasp with most contacts is kept).
    """
    if grasp_type not in GRASP_TYPES:
        raise ValueError(f"grasp type must be one of {GRASP_TYPES}")
    sdf = sdf or ObjectSDF(obj_mesh)
    best = None
    for attempt in range(MAX_ATTEMPTS):
        g = _fit_once(hand, sdf, grasp_type, rng, phenotype)
        g.attempts = attempt + 1
        key = (g.penetration_mm <= 0.5, len(g.contacts), -g.penetration_mm)
        if best is None or key > (best.penetration_mm <= 0.5, len(best.contacts), -best.penetration_mm):
            best = g
        if len(g.contacts) >= MIN_CONTACTS and g.penetration_mm <= 0.5:
            break
    return best


def _fit_once(hand: AnnyHand, sdf: ObjectSDF, grasp_type: str, rng: np.random.Generator,
              phenotype: dict | None) -> GraspResult:
    params = GRASP_PARAMS[grasp_type]
    axes, lengths = _principal_axes(sdf.points)
    wrap = axes[0] * (1 if rng.random() < 0.5 else -1)
    length = lengths[0]
    if length < 0.08:  # small objects: held in their middle
        along = rng.uniform(-0.1, 0.1) * length
    else:
        lo_, hi_ = params["along"]
        along = rng.uniform(lo_, hi_) * length * (1 if rng.random() < 0.5 else -1)
    # approach direction: perpendicular to the wrap axis
    phi = rng.uniform(0, 2 * np.pi)
    u = np.cos(phi) * axes[1] + np.sin(phi) * axes[2]
    tilt = np.deg2rad(rng.uniform(-12, 12))
    y = np.cross(wrap, u)
    R = np.stack([u, y, wrap], axis=1)  # hand x -> u, hand z -> wrap axis
    from showme.geometry.rotations import rotation_about_axis

    R = rotation_about_axis(u, tilt) @ R
    # approach with the fingers straight and the thumb swung out of the way
    pose = HandPose(np.full((5, 3), np.deg2rad(APPROACH_FLEX_DEG)), np.deg2rad(APPROACH_OPPOSITION_DEG),
                    dict(phenotype or {}))
    rest = hand.forward(pose)
    V0 = rest["vertices"]
    palm_mask = np.isin(hand.dominant_bone, [hand.bone(n) for n in ("metacarpal1.R", "metacarpal2.R",
                                                                       "metacarpal3.R", "metacarpal4.R")])
    palm_mask &= (V0[:, 1] > 0.035) & (V0[:, 1] < 0.09)
    palm_pt = V0[palm_mask].mean(0)
    palm_pt[0] = V0[palm_mask, 0].min()
    centre = sdf.points.mean(0) + wrap * along

    def placement(s):
        return centre + u * s - R @ palm_pt

    not_thumb = ~hand.finger_vertex_mask("thumb", 0)

    near_mask = not_thumb | palm_mask  # the SDF only where the two minima look

    def min_dists(s):
        sd = sdf(_transform(R, placement(s), V0[near_mask]))
        return sd[not_thumb[near_mask]].min(), sd[palm_mask[near_mask]].min()

    # the largest standoff s (from far away) at which the hand (thumb aside) first touches,
    # or the palm reaches its standoff
    far, near = 0.5, 0.0
    for _ in range(40):
        mid = (far + near) / 2
        d_all, d_palm = min_dists(mid)
        if d_all < CONTACT_MM * 1e-3 or d_palm < params["standoff"] + CONTACT_MM * 1e-3:
            near = mid
        else:
            far = mid
    p = placement(far)
    closer = _Closer(hand, sdf, R, p)

    # fingers: all joints coupled, then the distal two, then the last, each until contact
    fingers = [f for f in FINGERS if f != "thumb"]
    for first_joint in (0, 1, 2):
        def apply(pz, f, v, j0=first_joint):
            i = FINGERS.index(f)
            for j in range(j0, 3):
                pz.flexion[i, j] = min(pz.flexion[i, j] + COUPLING[j] * v, np.deg2rad(MAX_FLEX_DEG[i, j]))
        masks = {f: closer.masks[f][first_joint] for f in fingers}
        max_inc = np.deg2rad(MAX_FLEX_DEG.max() - APPROACH_FLEX_DEG)
        val, _ = closer.search(pose, apply, fingers, max_inc, masks)
        for f in fingers:
            apply(pose, f, val[f])

    # thumb: the non-penetrating (opposition, flexion) of a grid whose tip is nearest the surface
    pose = _place_thumb(closer, pose)
    out = hand.forward(pose)
    Vw = _transform(R, p, out["vertices"])
    sd = sdf(Vw)
    contact_mm = {f: float(sd[closer.masks[f][1]].min() * 1e3) for f in FINGERS}
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return GraspResult(grasp_type, T, pose, Vw, _transform(R, p, out["keypoints"]),
                       [f for f in FINGERS if contact_mm[f] <= TOUCH_MM],
                       float(max(0.0, -sd.min()) * 1e3), contact_mm)
