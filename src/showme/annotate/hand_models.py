"""Differentiable parametric hands for the hand-model registration: anny (installed) and MANO (from
the user's own ``MANO_RIGHT.pkl``, licence-gated, never bundled).

Both expose the same interface: ``faces`` (``Fx3``), ``pose_size`` / ``shape_size``, and
:meth:`forward(pose, shape)` -> vertices ``Vx3`` and the usual 21 keypoints ``21x3`` (wrist, then
thumb, index, middle, ring, little, base to tip), metres, in the hand's own frame (torch, float64).
The global placement is applied by the fitter.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from showme.errors import ShowmeError

FINGER_ORDER = ("thumb", "index", "middle", "ring", "little")


class AnnyHandModel:
    """anny's right hand (``anny-hand.R`` rig, ``hand.R`` topology): the pose is one rotation vector
    (radians, in each bone's rest frame) per finger bone (15 x 3), the shape anny's six phenotype
    values through a sigmoid (``shape`` = their logits, 0 = the average hand)."""

    name = "anny"

    def __init__(self):
        import torch

        from showme.synth.hand import FINGER_BONES, FINGERS, PHENOTYPE_KEYS, AnnyHand

        self.torch = torch
        self._hand = AnnyHand()
        self.model = self._hand.model
        self.faces = self._hand.faces
        self.bones = [self._hand.bone(b) for f in FINGERS for b in FINGER_BONES[f]]
        self.pose_size, self.shape_size = 3 * len(self.bones), len(PHENOTYPE_KEYS)
        self._pheno_keys = PHENOTYPE_KEYS
        self._heads = {f: [self._hand.bone(b) for b in FINGER_BONES[f]] for f in FINGERS}
        self._wrist = self._hand.bone("wrist.R")
        rest = self._hand.forward_batch([self.rest_pose()])
        V, heads = rest["vertices"][0], rest["bone_heads"][0]
        self._tips = {}
        for f in FINGERS:
            ids = self._heads[f]
            mask = np.flatnonzero(self._hand.dominant_bone == ids[2])
            d = heads[ids[2]] - heads[ids[1]]
            proj = (V[mask] - heads[ids[2]]) @ (d / np.linalg.norm(d))
            self._tips[f] = mask[np.argsort(-proj)[:3]]
        #: each finger bone's flexion axis (its rest frame), for the anatomical prior
        self.flexion_axes = np.stack([self._hand._axes[b] for b in self.bones])

    def regions(self) -> dict[str, np.ndarray]:
        """Contact regions (``V`` bool each): per finger its two last segments (dominated by its middle and
        distal bones, as the synthetic grasps define a finger's contact), and ``palm`` (every vertex no
        finger bone dominates)."""
        fingers = {f: self._hand.finger_vertex_mask(f, 1) for f in FINGER_ORDER}
        any_finger = np.zeros(len(self._hand.dominant_bone), bool)
        for f in FINGER_ORDER:
            any_finger |= self._hand.finger_vertex_mask(f, 0)
        return {**fingers, "palm": ~any_finger}

    def rest_pose(self):
        from showme.synth.hand import HandPose

        return HandPose(np.zeros((5, 3)))

    def forward(self, pose, shape):
        """``pose`` (45,) rotation vectors, ``shape`` (6,) logits -> vertices ``1609x3``, keypoints ``21x3``."""
        import roma

        torch = self.torch
        D = torch.eye(4, dtype=torch.float64).repeat(1, 21, 1, 1)
        R = roma.rotvec_to_rotmat(pose.reshape(-1, 3))
        D = D.clone()
        D[0, self.bones, :3, :3] = R
        ph = {k: torch.sigmoid(shape[i]).reshape(1) for i, k in enumerate(self._pheno_keys)}
        out = self.model(pose_parameters=D, phenotype_kwargs=ph, pose_parameterization="local-bone")
        V = out["vertices"][0]
        heads = out["bone_poses"][0, :, :3, 3]
        kp = [heads[self._wrist]]
        for f in FINGER_ORDER:
            kp += [heads[i] for i in self._heads[f]] + [V[self._tips[f]].mean(0)]
        return V, torch.stack(kp)


# MANO: the 16 joints are wrist, index 1-3, middle 1-3, little 1-3, ring 1-3, thumb 1-3
_MANO_CHAINS = {"thumb": (13, 14, 15), "index": (1, 2, 3), "middle": (4, 5, 6), "ring": (10, 11, 12),
                "little": (7, 8, 9)}
#: fingertip vertices of the 778-vertex MANO mesh (as used by the SMPL-X tools)
_MANO_TIPS = {"thumb": 744, "index": 320, "middle": 443, "ring": 554, "little": 671}


class _ChumpyStub:
    """Stands in for chumpy arrays when unpickling a MANO file without chumpy installed."""

    def __init__(self, *args, **kwargs):
        self.state = {}

    def __setstate__(self, state):
        self.state = state if isinstance(state, dict) else {"x": state}

    def array(self) -> np.ndarray:
        for key in ("x", "_x", "a", "r"):
            v = self.state.get(key)
            if isinstance(v, np.ndarray):
                return v
        for v in self.state.values():
            if isinstance(v, np.ndarray):
                return v
        raise ValueError("no array in a chumpy object")


class _ManoUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module.startswith("chumpy"):
            return _ChumpyStub
        return super().find_class(module, name)


def load_mano_file(path: str | Path) -> dict:
    """The arrays of a ``MANO_RIGHT.pkl`` (``v_template``, ``shapedirs``, ``posedirs``, ``J_regressor``,
    ``weights``, ``kintree_table``, ``f``) as numpy; chumpy and scipy-sparse entries are converted."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            raw = _ManoUnpickler(fh, encoding="latin1").load()
    except FileNotFoundError:
        raise ShowmeError("MANO model file not found", path, "give the path of your MANO_RIGHT.pkl "
                          "(download it from mano.is.tue.mpg.de; it is not bundled)") from None
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, ModuleNotFoundError) as e:
        raise ShowmeError(f"not a readable MANO pickle ({e})", path, "give the MANO_RIGHT.pkl of the MANO release") from None
    if not isinstance(raw, dict):
        raise ShowmeError("a MANO pickle must hold a dict", path, "give the MANO_RIGHT.pkl of the MANO release")
    out = {}
    for key in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f"):
        if key not in raw:
            raise ShowmeError(f"the MANO pickle has no '{key}'", path, "give the MANO_RIGHT.pkl of the MANO release")
        v = raw[key]
        if isinstance(v, _ChumpyStub):
            v = v.array()
        if hasattr(v, "toarray"):
            v = v.toarray()
        out[key] = np.asarray(v)
    return out


class ManoHandModel:
    """MANO (Romero et al. 2017) from its pickle: the pose is 15 joint rotation vectors (45,), the
    shape 10 (or the file's number of) PCA coefficients; linear blend skinning with pose correctives."""

    name = "mano"

    def __init__(self, path: str | Path):
        import torch

        self.torch = torch
        d = load_mano_file(path)
        t = lambda a: torch.as_tensor(np.asarray(a, np.float64))  # noqa: E731
        self.v_template = t(d["v_template"])
        self.shapedirs = t(d["shapedirs"])
        self.posedirs = t(d["posedirs"])
        self.J_regressor = t(d["J_regressor"])
        self.weights = t(d["weights"])
        self.parents = np.asarray(d["kintree_table"])[0].astype(np.int64)
        self.faces = np.asarray(d["f"], np.int64)
        self.pose_size = 3 * (len(self.parents) - 1)
        self.shape_size = self.shapedirs.shape[-1]
        V = len(self.v_template)
        if V == 778:
            self._tips = dict(_MANO_TIPS)
        else:  # a MANO-structured model of another size: the vertex farthest along each chain's last bone
            Jr = (self.J_regressor @ self.v_template).numpy()
            vt = self.v_template.numpy()
            dom = np.argmax(d["weights"], axis=1)
            self._tips = {}
            for f, ch in _MANO_CHAINS.items():
                cand = np.flatnonzero(dom == ch[2])
                cand = cand if len(cand) else np.arange(V)
                self._tips[f] = int(cand[np.argmax(np.linalg.norm(vt[cand] - Jr[ch[2]], axis=1))])

    def regions(self) -> dict[str, np.ndarray]:
        """Contact regions (``V`` bool each): per finger the vertices its two last joints dominate (by the
        skinning weights), and ``palm`` (those the root joint dominates)."""
        dom = np.argmax(self.weights.numpy(), axis=1)
        return {**{f: np.isin(dom, ch[1:]) for f, ch in _MANO_CHAINS.items()}, "palm": dom == 0}

    def forward(self, pose, shape):
        """``pose`` (45,), ``shape`` (10,) -> vertices ``Vx3``, keypoints ``21x3`` (hand frame)."""
        import roma

        torch = self.torch
        v = self.v_template + torch.einsum("vik,k->vi", self.shapedirs, shape)
        J = self.J_regressor @ v
        rots = torch.cat([torch.eye(3, dtype=torch.float64)[None], roma.rotvec_to_rotmat(pose.reshape(-1, 3))])
        feat = (rots[1:] - torch.eye(3, dtype=torch.float64)).reshape(-1)
        v = v + torch.einsum("vik,k->vi", self.posedirs, feat)
        G = [None] * len(self.parents)
        for k in range(len(self.parents)):
            T = torch.eye(4, dtype=torch.float64)
            T = T.clone()
            T[:3, :3] = rots[k]
            p = self.parents[k]
            T[:3, 3] = J[k] - (J[p] if k > 0 else 0)
            G[k] = T if k == 0 else G[p] @ T
        G = torch.stack(G)
        rest = torch.cat([J, torch.zeros((len(J), 1), dtype=torch.float64)], 1)
        G = torch.cat([G[:, :, :3], (G[:, :, 3] - torch.einsum("kij,kj->ki", G, rest))[..., None]], -1)
        A = torch.einsum("vk,kij->vij", self.weights, G)
        vh = torch.cat([v, torch.ones((len(v), 1), dtype=torch.float64)], 1)
        V = torch.einsum("vij,vj->vi", A, vh)[:, :3]
        Jp = G[:, :3, 3] + torch.einsum("kij,kj->ki", G[:, :3, :3], J)
        kp = [Jp[0]]
        for f in FINGER_ORDER:
            kp += [Jp[i] for i in _MANO_CHAINS[f]] + [V[self._tips[f]]]
        return V, torch.stack(kp)


def hand_model(name: str = "anny", mano_path: str | Path | None = None):
    """``anny`` or ``mano`` (which needs ``mano_path``)."""
    if name == "anny":
        return AnnyHandModel()
    if name == "mano":
        if mano_path is None:
            raise ShowmeError("the MANO hand needs its model file", None,
                              "give --mano PATH/MANO_RIGHT.pkl (licence-gated, not bundled), or use --hand-model anny")
        return ManoHandModel(mano_path)
    raise ShowmeError(f"unknown hand model '{name}'", None, "use anny or mano")
