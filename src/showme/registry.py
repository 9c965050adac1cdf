"""Methods registered by name, each with a typed settings class and named presets (stage 1 and stage 2 use it).

A method class sets ``name``, ``Settings`` (a :class:`~showme.settings.Settings` dataclass of every
setting with its default) and ``presets`` (``{preset: overrides}``: the named variants behind
published figures). A preset is also a name of the registry, ``<method>-<preset>``
(``hybrid-depthmasks``), so that every command that takes a method name takes it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from showme.errors import ShowmeError
from showme.settings import Settings


class Configurable:
    """A method with a name, a one-line ``summary`` and settings: ``conf`` is its ``Settings`` from the
    preset's and the caller's overrides.

    ``preset``: the preset applied (``None``: the defaults); ``label``: the name it was asked by
    (``hybrid`` or ``hybrid-depthmasks``).
    """

    name: str = ""
    summary: str = ""
    Settings: type[Settings] = Settings
    presets: dict[str, dict] = {}

    def __init__(self, conf: Mapping | Settings | None = None, preset: str | None = None):
        if preset is not None and preset not in self.presets:
            raise ShowmeError(f"method '{self.name}' has no preset '{preset}'", None,
                              f"use one of: {', '.join(sorted(self.presets)) or '(none)'}")
        self.preset = preset
        self.label = self.name if preset is None else f"{self.name}-{preset}"
        if isinstance(conf, Settings):
            self.conf = conf
        else:
            base = self.Settings.from_dict(self.presets[preset]) if preset is not None else None
            self.conf = self.Settings.from_dict(conf or {}, base=base)

    @classmethod
    def defaults(cls) -> dict:
        """Every setting's default value by name."""
        return cls.Settings().to_dict()


class Registry:
    """Classes by ``name`` and their presets by ``<name>-<preset>``; ``load`` imports the built-in modules
    (which register themselves) on first use."""

    def __init__(self, kind: str, load: Callable[[], None]):
        self.kind = kind
        self.methods: dict[str, type] = {}
        self.variants: dict[str, tuple[str, str]] = {}
        self._load = load

    def register(self, cls: type) -> type:
        for preset in cls.presets:
            full = f"{cls.name}-{preset}"
            if full in self.methods or full in self.variants:
                raise ValueError(f"preset name {full} is taken")
            self.variants[full] = (cls.name, preset)
        if cls.name in self.variants:
            raise ValueError(f"method name {cls.name} is taken by a preset")
        self.methods[cls.name] = cls
        return cls

    def names(self, presets: bool = False) -> list[str]:
        """Method names; with ``presets``, also every ``<method>-<preset>`` name."""
        self._load()
        return sorted(self.methods) + (sorted(self.variants) if presets else [])

    def resolve(self, name: str, preset: str | None = None) -> tuple[type, str | None]:
        """The class and preset that ``name`` (a method or a ``<method>-<preset>`` name) stands for."""
        self._load()
        if name in self.variants:
            method, own = self.variants[name]
            if preset is not None and preset != own:
                raise ShowmeError(f"'{name}' is already preset '{own}' of {method}; --preset {preset} contradicts it",
                                  None, f"write --method {method} --preset {preset}")
            return self.methods[method], own
        if name not in self.methods:
            raise ShowmeError(f"unknown {self.kind} method '{name}'", None,
                              f"use one of: {', '.join(self.names(presets=True))} (`showme methods` lists them)")
        return self.methods[name], preset

    def get(self, name: str, conf: Mapping | None = None, preset: str | None = None):
        cls, preset = self.resolve(name, preset)
        return cls(conf, preset=preset)
