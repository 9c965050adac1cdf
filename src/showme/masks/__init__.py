"""Hand-object masks, shared by stage 1, stage 2, ``showme run`` and ``showme annotate``: each source
registered by name (:mod:`showme.masks.source`), ``auto`` the first that applies:

1. ``sequence``: the sequence's own label masks (hand 1 + object 2; the arm is left out);
2. ``depth``: the annotation pipeline's segmentation (:mod:`showme.masks.depth`), read from the
   sequence's ``seg/`` folder when ``showme annotate segment`` wrote one, else computed per frame from
   the depth (the release's ``SHOWMe_depth`` tree included);
3. ``background``: a static-background model: the camera does not move, so the per-pixel median of a
   subset of frames is the background, repaired where the hand-object covers a pixel in many of them
   (:mod:`showme.masks.static_background`), minus the sleeve colour, refined by GrabCut
   (:mod:`showme.masks.background`). Mean IoU against the GT masks of the 12 bench sequences:
   docs/benchmarks.md (``benchmarks/bench_masks.py``);
``gt`` (only when asked): rendered from the GT scan with the GT poses (a real user has no scan);
``none`` (only when asked) uses every pixel (a static multi-camera scene, where nothing moves).

:mod:`showme.masks.moving` keeps the static pixels of an estimated mask out of SfM's features.
"""

from showme.masks.components import largest_component
from showme.masks.source import MASK_SOURCES, SOURCES, MaskName, MaskSettings, MaskSource, sleeve_shades_key

__all__ = ["MASK_SOURCES", "SOURCES", "MaskName", "MaskSettings", "MaskSource", "largest_component",
           "sleeve_shades_key"]
