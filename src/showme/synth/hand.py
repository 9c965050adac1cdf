"""The anny parametric hand (right hand, 1609 vertices, 21 bones) posed by finger flexion.

Hand frame (metres): wrist at the origin, fingers along +y, palm facing -x,
thumb on the +z side. Flexion angles are per finger and joint (base, middle,
distal), radians; positive curls the finger towards the palm. The thumb also
has an opposition angle that swings it in front of the palm.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

FINGERS = ("thumb", "index", "middle", "ring", "little")
#: anny bone names of each finger's three joints (base to tip)
FINGER_BONES = {
    "thumb": ("finger1-1.R", "finger1-2.R", "finger1-3.R"),
    "index": ("finger2-1.R", "finger2-2.R", "finger2-3.R"),
    "middle": ("finger3-1.R", "finger3-2.R", "finger3-3.R"),
    "ring": ("finger4-1.R", "finger4-2.R", "finger4-3.R"),
    "little": ("finger5-1.R", "finger5-2.R", "finger5-3.R"),
}
PALM_NORMAL = np.array([-1.0, 0.0, 0.0])
#: phenotype parameters of anny's hand, each in [0, 1]
PHENOTYPE_KEYS = ("gender", "age", "muscle", "weight", "height", "proportions")


@lru_cache(maxsize=1)
def _anny_model():
    import warnings

    try:
        import anny
    except ImportError as e:  # pragma: no cover - anny is a core dependency
        from showme.errors import ShowmeError

        raise ShowmeError(f"the anny hand model is not installed ({e})", None,
                          "pip install anny warp-lang (bash scripts/setup.sh does it)") from None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return anny.Anny(rig="anny-hand.R", topology="hand.R")


@dataclass
class HandPose:
    """Finger flexion ``5x3`` (radians, FINGERS order), thumb opposition (radians), phenotype."""

    flexion: np.ndarray
    thumb_opposition: float = 0.0
    phenotype: dict | None = None

    def copy(self) -> "HandPose":
        return HandPose(self.flexion.copy(), self.thumb_opposition, dict(self.phenotype or {}))


class AnnyHand:
    """A posable anny right hand. ``faces`` is ``Fx3``; :meth:`forward` gives vertices and keypoints."""

    def __init__(self):
        import torch

        self.model = _anny_model()
        self.torch = torch
        self.faces = self.model.faces.cpu().numpy().astype(np.int64)
        self.bone_labels = list(self.model.bone_labels)
        idx = self.model.vertex_bone_indices.cpu().numpy()
        w = self.model.vertex_bone_weights.cpu().numpy()
        self.dominant_bone = idx[np.arange(len(idx)), np.argmax(w, axis=1)]
        with torch.no_grad():
            rest = self.model()
        self._init_axes(rest["bone_poses"][0].cpu().numpy())

    def bone(self, name: str) -> int:
        return self.bone_labels.index(name)

    def finger_vertex_mask(self, finger: str, from_joint: int = 0) -> np.ndarray:
        """Vertices dominated by the finger's bones from ``from_joint`` on (``V`` bool)."""
        ids = [self.bone(b) for b in FINGER_BONES[finger][from_joint:]]
        return np.isin(self.dominant_bone, ids)

    def _delta_transforms(self, poses: list[HandPose]):
        """``Bx21x4x4`` per-bone rotations in anny's ``local-bone`` parameterization.

        Each flexion axis is fixed in the rest hand frame (perpendicular to the
        bone and the palm normal) and expressed in the bone's own rest frame, so
        that it stays anatomical when the parent bones move.
        """
        import roma

        torch = self.torch
        B = len(poses)
        D = torch.eye(4, dtype=torch.float64).repeat(B, len(self.bone_labels), 1, 1)
        joints = [(f, j, self.bone(name)) for f, finger in enumerate(FINGERS)
                  for j, name in enumerate(FINGER_BONES[finger])]
        f_idx, j_idx, bones = (list(c) for c in zip(*joints))
        flexion = np.stack([pose.flexion for pose in poses])[:, f_idx, j_idx]  # B x 15 radians
        axes = np.stack([self._axes[k] for k in bones])  # 15 x 3, each in its bone's rest frame
        R = roma.rotvec_to_rotmat(torch.as_tensor(axes[None] * flexion[..., None]))  # B x 15 x 3 x 3
        opposition = np.array([pose.thumb_opposition for pose in poses], dtype=np.float64)
        turned = np.flatnonzero(opposition)  # the thumb's first bone also turns about the opposition axis
        if len(turned):
            thumb = bones.index(self.bone(FINGER_BONES["thumb"][0]))
            R_opp = roma.rotvec_to_rotmat(torch.as_tensor(self._opposition_axis[None] * opposition[turned, None]))
            R[turned, thumb] = R_opp @ R[turned, thumb]
        D[:, bones, :3, :3] = R
        return D

    def _init_axes(self, rest_poses: np.ndarray) -> None:
        heads = rest_poses[:, :3, 3]
        self._axes = {}
        for finger in FINGERS:
            names = FINGER_BONES[finger]
            for j, name in enumerate(names):
                k = self.bone(name)
                d = heads[self.bone(names[j + 1])] - heads[k] if j < 2 else heads[k] - heads[self.bone(names[j - 1])]
                axis = np.cross(d / np.linalg.norm(d), PALM_NORMAL)
                self._axes[k] = rest_poses[k, :3, :3].T @ (axis / np.linalg.norm(axis))
        k = self.bone(FINGER_BONES["thumb"][0])
        self._opposition_axis = rest_poses[k, :3, :3].T @ np.array([0.0, 1.0, 0.0])

    def forward_batch(self, poses: list[HandPose]) -> dict:
        """Vertices ``BxVx3``, bone heads ``Bx21x3``, keypoints ``Bx21x3`` (metres, hand frame)."""
        torch = self.torch
        ph = poses[0].phenotype or {}
        pheno = {k: torch.full((len(poses),), float(ph.get(k, 0.5)), dtype=torch.float64) for k in PHENOTYPE_KEYS}
        with torch.no_grad():
            out = self.model(pose_parameters=self._delta_transforms(poses), phenotype_kwargs=pheno,
                             pose_parameterization="local-bone")
        V = out["vertices"].cpu().numpy()
        heads = out["bone_poses"][..., :3, 3].cpu().numpy()
        return {"vertices": V, "bone_heads": heads, "keypoints": self._keypoints(V, heads)}

    def forward(self, pose: HandPose) -> dict:
        out = self.forward_batch([pose])
        return {k: v[0] for k, v in out.items()}

    def _keypoints(self, V: np.ndarray, heads: np.ndarray) -> np.ndarray:
        """The usual 21 keypoints: wrist, then per finger its three joint heads and the fingertip."""
        B = V.shape[0]
        out = np.zeros((B, 21, 3))
        out[:, 0] = heads[:, self.bone("wrist.R")]
        for f, finger in enumerate(FINGERS):
            ids = [self.bone(n) for n in FINGER_BONES[finger]]
            out[:, 1 + 4 * f: 4 + 4 * f] = heads[:, ids]
            tip_mask = self.dominant_bone == ids[2]
            d = heads[:, ids[2]] - heads[:, ids[1]]
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            proj = np.einsum("bvk,bk->bv", V[:, tip_mask] - heads[:, None, ids[2]], d)
            top = np.argsort(-proj, axis=1)[:, :3]
            out[:, 4 + 4 * f] = np.take_along_axis(V[:, tip_mask], top[..., None], axis=1).mean(1)
        return out
