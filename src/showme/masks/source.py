"""Mask sources by name, and the chain ``auto`` follows: :class:`MaskSource`.

Each source is a small class registered under its name (:data:`SOURCES`): ``sequence``, ``depth``,
``background``, ``gt``, ``none``; ``auto`` is the first of :data:`AUTO_CHAIN` whose ``available``
says yes for the sequence.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Literal, get_args

import numpy as np

from showme.data.layout import LABEL_HAND, LABEL_OBJECT
from showme.data.sequence import Sequence
from showme.errors import ShowmeError
from showme.log import logger
from showme.settings import Settings, setting

#: a mask setting: ``auto`` (the sequence's own masks, else its depth segmentation, else the
#: static-background model) or one source by name
MaskName = Literal["auto", "sequence", "depth", "background", "gt", "none"]
MASK_SOURCES = get_args(MaskName)


@dataclass(frozen=True)
class MaskSettings(Settings):
    """The settings of every method that reads hand-object masks: the source, and the sleeve colour that
    the estimated ones remove."""

    masks: MaskName = setting("auto", "hand-object masks: auto (the sequence's own, else its depth segmentation, "
                                      "else the static-background model; for sfm, none on a static "
                                      "multi-camera scene) or one source by name")
    sleeve_rgb: list[float] | None = setting(None, "sleeve colour R,G,B 0-255 removed from estimated masks "
                                                   "(null: estimated)")
    sleeve_shades: bool = setting(False, "the background model's masks also drop the sleeve's shades (its "
                                         "chromaticity at 0.3-1.6 times its brightness; off: the RGB distance "
                                         "to its colour alone)")

    def mask_settings(self) -> dict:
        """These settings' mask part (every field of :class:`MaskSettings`), as a method run inside another
        one (the hand inside ``hybrid`` or ``sfm``, the detector inside ``decompose``) takes it."""
        return {f.name: getattr(self, f.name) for f in fields(MaskSettings)}

    def mask_source(self, seq: Sequence, source: str | None = None) -> "MaskSource":
        """The masks these settings give on ``seq`` (from ``source`` instead of ``masks`` when given)."""
        return MaskSource(seq, source or self.masks, self.sleeve_rgb, self.sleeve_shades)


def sleeve_shades_key(on: bool) -> dict:
    """The part of a cache key that ``sleeve_shades`` adds: nothing when off, so that the keys (and the caches)
    made before the setting stay valid."""
    return {"sleeve_shades": True} if on else {}


class Source:
    """One way to get a sequence's hand-object masks: ``name``, whether a sequence has what it needs
    (:meth:`available`; when not, :attr:`missing` says what and :attr:`fix` what to do), and the mask
    of a frame."""

    name = ""
    missing = ""
    fix = ""

    def __init__(self, seq: Sequence, sleeve_rgb=None, sleeve_shades: bool = False):
        self.seq = seq

    @staticmethod
    def available(seq: Sequence) -> bool:
        return True

    def __call__(self, fid: str) -> np.ndarray | None:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def sleeve_rgb(self) -> list[float] | None:
        """The sleeve colour (R, G, B) the source removed, when it has one."""
        return None


SOURCES: dict[str, type[Source]] = {}
AUTO_CHAIN = ("sequence", "depth", "background")


def register(cls: type[Source]) -> type[Source]:
    SOURCES[cls.name] = cls
    return cls


@register
class SequenceMasks(Source):
    """The sequence's own label masks (hand 1 + object 2; the arm is left out)."""

    name = "sequence"
    missing, fix = "the sequence has no masks/ folder", "use --masks background or gt"

    @staticmethod
    def available(seq: Sequence) -> bool:
        return seq.has_masks

    def __call__(self, fid):
        m = self.seq.mask(fid)
        return None if m is None else np.isin(m, (LABEL_HAND, LABEL_OBJECT))


@register
class DepthMasks(Source):
    """The depth segmentation (:mod:`showme.masks.depth`): ``seg/`` when ``showme annotate segment`` wrote
    it, else per frame from the depth."""

    name = "depth"
    missing = "the sequence has no depth and no seg/ folder"
    fix = "give the depth (or --depth-root), or use --masks background"

    @staticmethod
    def available(seq: Sequence) -> bool:
        return seq.has_depth or (seq.path / "seg").is_dir()

    def __init__(self, seq, sleeve_rgb=None, sleeve_shades: bool = False):
        from showme.masks.depth import SegmentConfig, SleeveModel, estimate_sleeve_from_depth

        super().__init__(seq)
        self.cfg, self.sleeve = SegmentConfig(), None
        if not (seq.path / "seg").is_dir():
            self.sleeve = SleeveModel.from_rgb(sleeve_rgb) if sleeve_rgb is not None else \
                estimate_sleeve_from_depth(seq, seq.frame_ids, self.cfg)

    def __call__(self, fid):
        from showme.masks.depth import SEG_HAND_OBJECT, read_segmentation, segment_frame

        if (self.seq.path / "seg").is_dir():
            return read_segmentation(self.seq.path, fid)
        depth = self.seq.depth(fid)
        if depth is None:
            return None
        labels, _, _ = segment_frame(self.seq.rgb(fid), depth, self.cfg, self.sleeve)
        return labels == SEG_HAND_OBJECT

    @property
    def sleeve_rgb(self):
        return None if self.sleeve is None else [float(x) for x in self.sleeve.rgb]


@register
class BackgroundMasks(Source):
    """The static-background model (:mod:`showme.masks.background`)."""

    name = "background"

    def __init__(self, seq, sleeve_rgb=None, sleeve_shades: bool = False):
        from showme.masks.background import fit_background

        super().__init__(seq)
        self.model = fit_background(seq, sleeve_rgb=sleeve_rgb, sleeve_shades=sleeve_shades)

    def __call__(self, fid):
        return self.model.mask(self.seq.rgb(fid))

    @property
    def sleeve_rgb(self):
        s = self.model.sleeve_rgb
        return None if s is None else [float(x) for x in s]


@register
class GtMasks(Source):
    """Rendered from the GT scan with the GT poses (only when asked: a real user has no scan)."""

    name = "gt"

    def __init__(self, seq, sleeve_rgb=None, sleeve_shades: bool = False):
        super().__init__(seq)
        self.meshes = (seq.ho_mesh().mesh, seq.obj_mesh().mesh if seq.has_mesh("obj") else None)

    def __call__(self, fid):
        from showme.data.masks import render_frame_labels

        if self.seq.gt_pose(fid) is None:
            return None
        return render_frame_labels(self.seq, fid, *self.meshes) > 0


@register
class NoMasks(Source):
    """Every pixel (a static multi-camera scene, where nothing moves): no mask for any frame."""

    name = "none"

    def __call__(self, fid):
        return None


class MaskSource:
    """Hand-object masks of one sequence from the chosen source (``auto``: the first of
    :data:`AUTO_CHAIN` that applies); ``source`` is the name of the one used."""

    def __init__(self, seq: Sequence, source: str = "auto", sleeve_rgb=None, sleeve_shades: bool = False):
        if source not in MASK_SOURCES:
            raise ShowmeError(f"unknown mask source '{source}'", None, f"use one of {', '.join(MASK_SOURCES)}")
        if source == "auto":
            source = next(name for name in AUTO_CHAIN if SOURCES[name].available(seq))
        cls = SOURCES[source]
        if not cls.available(seq):
            raise ShowmeError(cls.missing, seq.path, cls.fix)
        self.seq, self.source = seq, source
        self.impl = cls(seq, sleeve_rgb, sleeve_shades)
        logger.info("%s: hand-object masks from %s", seq.seq_id, source)

    def __call__(self, fid: str) -> np.ndarray | None:
        """``HxW`` bool hand-object mask of frame ``fid`` (``None`` when the source has none for it)."""
        return self.impl(fid)

    @property
    def sleeve_rgb(self) -> list[float] | None:
        """The sleeve colour the source removed (estimated or given), when it has one."""
        return self.impl.sleeve_rgb
