"""Stage-1 methods: a small base class and the registry of methods by name.

A method turns a sequence into a :class:`~showme.data.poses_file.PosesFile`
(``cam_from_obj`` per frame, ``None`` where it has no estimate). Each lives in
its own module and registers itself with :func:`register`; its ``Settings``
(a frozen dataclass, :mod:`showme.settings`) holds every setting with its
default, and is saved in the poses file; ``presets`` are its named variants.
"""

from __future__ import annotations

from showme.data.poses_file import PosesFile
from showme.data.sequence import Sequence
from showme.registry import Configurable, Registry


class PoseMethod(Configurable):
    """Base class: subclasses set ``name``, ``Settings``, ``presets``, ``metric_scale`` and implement :meth:`estimate`."""

    name: str = ""
    metric_scale: bool = True

    def estimate(self, seq: Sequence, work_dir) -> PosesFile:  # pragma: no cover - abstract
        raise NotImplementedError


def _load_builtin() -> None:
    from showme.poses import gt, hand, hybrid, sfm  # noqa: F401 - importing registers them


REGISTRY = Registry("pose", _load_builtin)
METHODS = REGISTRY.methods
register = REGISTRY.register
method_names = REGISTRY.names


def get_method(name: str, conf: dict | None = None, preset: str | None = None) -> PoseMethod:
    """The method ``name`` (or ``<method>-<preset>``) with ``preset``'s and then ``conf``'s overrides."""
    return REGISTRY.get(name, conf, preset)
