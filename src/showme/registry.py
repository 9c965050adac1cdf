"""Methods registered by name, each with a ``default_conf`` of every setting (stage 1 and stage 2 use it)."""

from __future__ import annotations

from collections.abc import Callable

from showme.errors import ShowmeError


class Configurable:
    """A method with a name and settings: ``conf`` is ``default_conf`` updated by the caller's overrides."""

    name: str = ""
    default_conf: dict = {}

    def __init__(self, conf: dict | None = None):
        unknown = set(conf or {}) - set(self.default_conf)
        if unknown:
            raise ShowmeError(f"unknown setting(s) {sorted(unknown)} for method '{self.name}'", None,
                              f"use some of {sorted(self.default_conf)}")
        self.conf = {**self.default_conf, **(conf or {})}


class Registry:
    """Classes by ``name``; ``load`` imports the built-in modules (which register themselves) on first use."""

    def __init__(self, kind: str, load: Callable[[], None]):
        self.kind = kind
        self.methods: dict[str, type] = {}
        self._load = load

    def register(self, cls: type) -> type:
        self.methods[cls.name] = cls
        return cls

    def names(self) -> list[str]:
        self._load()
        return sorted(self.methods)

    def get(self, name: str, conf: dict | None = None):
        self._load()
        if name not in self.methods:
            raise ShowmeError(f"unknown {self.kind} method '{name}'", None,
                              f"use one of: {', '.join(sorted(self.methods))}")
        return self.methods[name](conf)
