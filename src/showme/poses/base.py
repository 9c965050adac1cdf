"""Stage-1 methods: a small base class and the registry of methods by name.

A method turns a sequence into a :class:`~showme.data.poses_file.PosesFile`
(``cam_from_obj`` per frame, ``None`` where it has no estimate). Each lives in
its own module and registers itself with :func:`register`; its
``default_conf`` is a dict of settings that the caller may override and that
is saved in the poses file.
"""

from __future__ import annotations


from showme.data.poses_file import PosesFile
from showme.data.sequence import Sequence
from showme.errors import ShowmeError


class PoseMethod:
    """Base class: subclasses set ``name``, ``default_conf``, ``metric_scale`` and implement :meth:`estimate`."""

    name: str = ""
    default_conf: dict = {}
    metric_scale: bool = True

    def __init__(self, conf: dict | None = None):
        unknown = set(conf or {}) - set(self.default_conf)
        if unknown:
            raise ShowmeError(f"unknown setting(s) {sorted(unknown)} for method '{self.name}'", None,
                              f"use some of {sorted(self.default_conf)}")
        self.conf = {**self.default_conf, **(conf or {})}

    def estimate(self, seq: Sequence, work_dir) -> PosesFile:  # pragma: no cover - abstract
        raise NotImplementedError


METHODS: dict[str, type[PoseMethod]] = {}


def register(cls: type[PoseMethod]) -> type[PoseMethod]:
    METHODS[cls.name] = cls
    return cls


def _load_builtin() -> None:
    from showme.poses import gt, hand, hybrid, sfm  # noqa: F401 - importing registers them


def method_names() -> list[str]:
    _load_builtin()
    return sorted(METHODS)


def get_method(name: str, conf: dict | None = None) -> PoseMethod:
    _load_builtin()
    if name not in METHODS:
        raise ShowmeError(f"unknown pose method '{name}'", None, f"use one of: {', '.join(sorted(METHODS))}")
    return METHODS[name](conf)
