"""From one fused hand-object mesh to the object alone, the parametric hand and their contacts
(``showme decompose``; :func:`showme.decompose.pipeline.decompose`)."""

from showme.decompose.pipeline import DecomposeSettings, decompose

__all__ = ["DecomposeSettings", "decompose"]
