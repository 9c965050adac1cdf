"""Stage-2 methods: base class, result type and the registry of methods by name.

A method turns a :class:`~showme.recon.views.ViewSet` (posed frames with
masks, RGB when ``needs_rgb``) into a mesh in the frame of the poses. Each
lives in its own module and registers itself; its ``Settings`` (a frozen
dataclass, :mod:`showme.settings`) holds every setting, saved beside the
mesh; ``presets`` are its named variants.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import trimesh

from showme.registry import Configurable, Registry
from showme.recon.views import ViewSet


@dataclass
class ReconResult:
    """A reconstructed surface (units and frame of the input poses) and what the method reports.

    ``refined_poses``: ``fid -> 4x4`` cam_from_obj for methods that refine the
    cameras (else ``None``); ``interrupted``: stopped early by Ctrl-C.
    """

    mesh: trimesh.Trimesh
    info: dict = field(default_factory=dict)
    refined_poses: dict | None = None
    interrupted: bool = False


class ReconMethod(Configurable):
    """Base class: subclasses set ``name``, ``Settings``, ``presets``, ``needs_rgb`` and implement :meth:`reconstruct`."""

    name: str = ""
    needs_rgb: bool = False

    def reconstruct(self, views: ViewSet, work_dir) -> ReconResult:  # pragma: no cover - abstract
        raise NotImplementedError


def _load_builtin() -> None:
    from showme.recon import fdr, sdf, vh  # noqa: F401 - importing registers them


REGISTRY = Registry("reconstruction", _load_builtin)
METHODS = REGISTRY.methods
register = REGISTRY.register
method_names = REGISTRY.names


def get_method(name: str, conf: dict | None = None, preset: str | None = None) -> ReconMethod:
    """The method ``name`` (or ``<method>-<preset>``) with ``preset``'s and then ``conf``'s overrides."""
    return REGISTRY.get(name, conf, preset)
