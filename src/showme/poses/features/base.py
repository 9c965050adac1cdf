"""Local features for ``sfm``: the keypoints of one image, and the base classes of extractors and matchers.

An :class:`Extractor` turns an image into :class:`Features` (keypoints, scores, descriptors); a
:class:`Matcher` turns the features of two images into index pairs. Each is registered by name
(:data:`EXTRACTORS`, :data:`MATCHERS`) with a settings dataclass; a *backend* of ``sfm`` is one
extractor and one matcher (:mod:`showme.poses.features.backends`).

Coordinates: keypoints are in pixels, ``x`` right and ``y`` down, with the centre of the top-left
pixel at ``(0, 0)`` (OpenCV's and the networks' convention); :mod:`showme.poses.features.colmap_db`
adds the half pixel of COLMAP's convention when it writes them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from showme.errors import ShowmeError


@dataclass
class Features:
    """The local features of one image.

    ``keypoints``: ``Nx2`` float32 pixels; ``scores``: ``N`` float32 (higher is better);
    ``descriptors``: ``NxD`` float32; ``image_size``: ``(width, height)`` of the image they come from.
    """

    keypoints: np.ndarray
    scores: np.ndarray
    descriptors: np.ndarray
    image_size: tuple[int, int]

    def __len__(self) -> int:
        return len(self.keypoints)

    def subset(self, keep: np.ndarray) -> Features:
        """The features selected by ``keep`` (a boolean mask or an index array)."""
        return Features(self.keypoints[keep], self.scores[keep], self.descriptors[keep], self.image_size)

    def save(self, path: Path) -> None:
        np.savez(path, keypoints=self.keypoints, scores=self.scores, descriptors=self.descriptors,
                 image_size=np.array(self.image_size, np.int64))

    @classmethod
    def load(cls, path: Path) -> Features:
        with np.load(path) as z:
            return cls(z["keypoints"], z["scores"], z["descriptors"], tuple(int(v) for v in z["image_size"]))


def inside_mask(features: Features, mask: np.ndarray | None, max_num: int | None = None) -> Features:
    """The features whose keypoint falls on a true pixel of ``mask`` (``HxW`` bool; ``None``: all),
    then the ``max_num`` of highest score."""
    keep = np.ones(len(features), bool)
    if mask is not None and len(features):
        h, w = mask.shape
        x = np.clip(np.round(features.keypoints[:, 0]).astype(int), 0, w - 1)
        y = np.clip(np.round(features.keypoints[:, 1]).astype(int), 0, h - 1)
        keep = mask[y, x]
    idx = np.nonzero(keep)[0]
    if max_num is not None and len(idx) > max_num:
        idx = idx[np.argsort(-features.scores[idx], kind="stable")[:max_num]]
    return features.subset(np.sort(idx))


class _Plugin:
    """A named component with a settings dataclass ``Settings``; ``settings`` is validated on construction."""

    name: ClassVar[str] = ""
    Settings: ClassVar[type] = None  # a dataclass

    def __init__(self, settings: dict | None = None):
        fields = {f.name for f in dataclasses.fields(self.Settings)}
        unknown = set(settings or {}) - fields
        if unknown:
            raise ShowmeError(f"unknown setting(s) {sorted(unknown)} for '{self.name}'", None,
                              f"use some of {sorted(fields)}")
        self.settings = self.Settings(**(settings or {}))

    def settings_dict(self) -> dict:
        return dataclasses.asdict(self.settings)


class Extractor(_Plugin):
    """Detects and describes keypoints in an image; subclasses implement :meth:`extract`."""

    def extract(self, rgb: np.ndarray) -> Features:  # pragma: no cover - abstract
        """The features of ``rgb`` (``HxWx3`` uint8)."""
        raise NotImplementedError


class Matcher(_Plugin):
    """Matches the features of two images; subclasses implement :meth:`match`."""

    #: the extractors whose descriptors it was trained for (empty: any)
    accepts: ClassVar[tuple[str, ...]] = ()

    def match(self, f0: Features, f1: Features) -> np.ndarray:  # pragma: no cover - abstract
        """``Mx2`` int64: pairs of indices into ``f0`` and ``f1``, one keypoint of each at most once."""
        raise NotImplementedError


EXTRACTORS: dict[str, type[Extractor]] = {}
MATCHERS: dict[str, type[Matcher]] = {}


def register_extractor(cls: type[Extractor]) -> type[Extractor]:
    EXTRACTORS[cls.name] = cls
    return cls


def register_matcher(cls: type[Matcher]) -> type[Matcher]:
    MATCHERS[cls.name] = cls
    return cls


def mutual_nearest(d0: np.ndarray, d1: np.ndarray, min_similarity: float = -1.0,
                   max_ratio: float = 1.0) -> np.ndarray:
    """Mutual nearest neighbours of two sets of L2-normalised descriptors (``N0xD``, ``N1xD``) by
    cosine similarity, kept when the similarity exceeds ``min_similarity`` and the distance ratio of
    the nearest to the second-nearest neighbour (in ``d1``) is below ``max_ratio``. ``Mx2`` int64."""
    if len(d0) == 0 or len(d1) == 0:
        return np.zeros((0, 2), np.int64)
    import torch

    a, b = torch.from_numpy(np.ascontiguousarray(d0, np.float32)), torch.from_numpy(np.ascontiguousarray(d1, np.float32))
    sim = a @ b.T
    best01 = sim.argmax(1)
    best10 = sim.argmax(0)
    idx0 = torch.arange(len(a))
    keep = best10[best01] == idx0
    top = sim.max(1).values
    keep &= top > min_similarity
    if max_ratio < 1.0 and sim.shape[1] >= 2:
        two = sim.topk(2, dim=1).values  # cosine similarity -> squared distance 2 - 2 s
        d_first, d_second = (2 - 2 * two[:, 0]).clamp(min=0).sqrt(), (2 - 2 * two[:, 1]).clamp(min=0).sqrt()
        keep &= d_first < max_ratio * d_second
    return torch.stack([idx0[keep], best01[keep]], 1).numpy().astype(np.int64)
