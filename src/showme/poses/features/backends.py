"""The feature backends of ``sfm`` by name: one extractor and one matcher each.

``sift`` is COLMAP's own extraction and matching (pycolmap, on the CPU); every other backend extracts
and matches in Python (:mod:`showme.poses.features.learned`) and writes the keypoints and matches into
COLMAP's database (:mod:`showme.poses.features.colmap_db`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from showme.errors import ShowmeError


@dataclass(frozen=True)
class Backend:
    """A named pair of an extractor and a matcher, with the settings that differ from their defaults."""

    name: str
    extractor: str
    matcher: str
    extractor_settings: dict = field(default_factory=dict)
    matcher_settings: dict = field(default_factory=dict)
    description: str = ""


BACKENDS: dict[str, Backend] = {b.name: b for b in (
    Backend("sift", "sift", "sift", description="COLMAP's SIFT and its matcher (pycolmap, CPU)"),
    Backend("xfeat", "xfeat", "mnn", description="XFeat keypoints, mutual nearest neighbours"),
    Backend("xfeat-dense", "xfeat-dense", "mnn", matcher_settings={"min_similarity": 0.82},
            description="XFeat's semi-dense coarse features, mutual nearest neighbours"),
    Backend("xfeat+lighterglue", "xfeat", "lighterglue", description="XFeat keypoints, LighterGlue"),
    # at most 2048 keypoints: LightGlue's attention grows with the square of their number (its time and the
    # real scenes it registers at that count: docs/benchmarks.md)
    Backend("aliked+lightglue", "aliked", "lightglue", extractor_settings={"max_keypoints": 2048},
            description="ALIKED keypoints (2048 at most), LightGlue"),
    Backend("disk+lightglue", "disk", "lightglue", description="DISK keypoints, LightGlue"),
)}


def get_backend(name: str) -> Backend:
    if name not in BACKENDS:
        raise ShowmeError(f"unknown feature backend '{name}'", None, f"use one of: {', '.join(BACKENDS)}")
    return BACKENDS[name]


def build(backend: Backend, extractor_settings: dict | None = None, matcher_settings: dict | None = None):
    """The extractor and matcher of ``backend`` (not ``sift``), with the given settings over its own."""
    from showme.poses.features import learned  # noqa: F401 - registers the learned components
    from showme.poses.features.base import EXTRACTORS, MATCHERS

    if backend.extractor not in EXTRACTORS or backend.matcher not in MATCHERS:  # pragma: no cover - internal
        raise ShowmeError(f"feature backend '{backend.name}' runs inside COLMAP", None, "use it through sfm")
    ex = EXTRACTORS[backend.extractor]({**backend.extractor_settings, **(extractor_settings or {})})
    mt = MATCHERS[backend.matcher]({**backend.matcher_settings, **(matcher_settings or {})})
    if hasattr(mt, "for_extractor"):  # one matcher, weights per extractor
        mt.for_extractor(backend.extractor)
    return ex, mt
