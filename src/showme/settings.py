"""Typed settings: one frozen dataclass per method, checked once when it is made.

A method's settings class derives from :class:`Settings` and declares each setting as a field with
:func:`setting` (its default and one line of help). Choices are ``Literal[...]``; units are in the
field name (``_px``, ``_m``, ``_deg``, ``_s``) or its help. Making an instance checks every value
against its annotation and runs the class's own :meth:`Settings.check` (relations between
settings); a wrong one is a :class:`~showme.errors.ShowmeError` whose one line names the method,
the key and what it may be.

Overrides are plain dicts (the CLI's ``--set``, a bench configuration, a preset):
``Settings.from_dict(overrides)`` starts from the defaults. A key may be a dotted path into a
dict-valued setting (``"sfm.features": "xfeat"`` on ``hybrid``, ``"pose_pass.fine_samples": 8`` on
``sdf``): it sets that one entry and keeps the others, where a plain key replaces the whole value.
``to_dict()`` is what is saved beside results (and hashed to decide reuse).
"""

from __future__ import annotations

import copy
import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal, TypeVar, Union

from showme.errors import ShowmeError

S = TypeVar("S", bound="Settings")


def setting(default: Any, doc: str = "") -> Any:
    """A settings field with its ``default`` (copied per instance when it is a list or a dict) and its help."""
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda d=default: copy.deepcopy(d), metadata={"doc": doc})
    return dataclasses.field(default=default, metadata={"doc": doc})


def redefault(base: type, name: str, default: Any, doc: str | None = None) -> Any:
    """The field ``name`` of the settings class ``base`` with another ``default`` and, unless ``doc`` is
    given, the same help: what a subclass that changes a default declares the field with."""
    return setting(default, base.__dataclass_fields__[name].metadata["doc"] if doc is None else doc)


@dataclasses.dataclass(frozen=True)
class Settings:
    """Base of every method's settings (subclasses are ``@dataclass(frozen=True)``).

    ``owner`` (a class attribute) names the method in error messages.
    """

    owner: typing.ClassVar[str] = ""
    key_prefix: typing.ClassVar[str] = ""  # how the keys are written on the command line (settings nested in a method's)

    def __post_init__(self) -> None:
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            tp = hints[f.name]
            if not _matches(value, tp):
                key = self.key_prefix + f.name
                raise ShowmeError(f"{self.owner or type(self).__name__}: setting '{key}' must be {describe_type(tp)}, "
                                  f"not {value!r}", None, f"e.g. --set {key}={_example(f, tp)}")
        self.check()

    def check(self) -> None:
        """Hook: relations between settings, or ranges; raise :class:`ShowmeError` naming the key."""

    def fail(self, key: str, must: str, fix: str | None = None) -> None:
        """Raise the one-line error of a wrong ``key``: ``<owner>: setting '<key>' must be <must>``."""
        raise ShowmeError(f"{self.owner or type(self).__name__}: setting '{self.key_prefix}{key}' must be {must}, "
                          f"not {getattr(self, key)!r}", None, fix or f"change --set {self.key_prefix}{key}=...")

    def check_config(self, key: str, config: type) -> None:
        """The dict setting ``key`` must be keyword arguments that the dataclass ``config`` (a plain
        configuration, such as :class:`~showme.poses.silhouette.SilhouetteConfig`) knows and accepts."""
        known = {f.name for f in dataclasses.fields(config)}
        unknown = sorted(set(getattr(self, key)) - known)
        if unknown:
            self.fail(key, f"a dict of {config.__name__} settings ({', '.join(unknown)} is not one)",
                      f"use some of {', '.join(sorted(known))}")
        try:
            config(**getattr(self, key))
        except ValueError as e:
            self.fail(key, f"a dict of {config.__name__} settings ({e})", f"change --set {key}.KEY=...")

    def check_overrides(self, key: str, overrides: dict, exclude: tuple[str, ...] = ()) -> None:
        """``overrides`` (the dict setting ``key``: settings of a stage or a pass) must name settings of
        this class other than ``exclude``, each of its type."""
        hints = _hints(type(self))
        names = {f.name for f in dataclasses.fields(self)} - set(exclude)
        for k, v in overrides.items():
            if k not in names:
                self.fail(key, f"overrides of this method's settings ('{k}' is not one)",
                          f"use some of {', '.join(sorted(names))}")
            if not _matches(v, hints[k]):
                self.fail(key, f"overrides of this method's settings ('{k}' must be {describe_type(hints[k])})",
                          f"e.g. --set {key}.{k}=...")

    # ------------------------------------------------------------------ making and saving
    @classmethod
    def from_dict(cls: type[S], overrides: Mapping | None = None, base: S | None = None) -> S:
        """The defaults (or ``base``) with ``overrides`` applied; dotted keys set one entry of a dict setting."""
        start = base if base is not None else cls()
        if not overrides:
            return start
        values = start.to_dict()
        names = {f.name for f in dataclasses.fields(cls)}
        for key, value in overrides.items():
            head, _, rest = str(key).partition(".")
            if head not in names:
                raise ShowmeError(f"{cls.owner or cls.__name__}: unknown setting '{cls.key_prefix}{key}'", None,
                                  f"use one of {', '.join(sorted(names))} (`showme methods {cls.owner}` lists them)")
            if not rest:
                values[head] = copy.deepcopy(value)
                continue
            if not isinstance(values[head], dict):
                raise ShowmeError(f"{cls.owner or cls.__name__}: setting '{head}' is not a dict, so '{key}' names "
                                  "nothing", None, f"write --set {head}=VALUE")
            _set_path(values[head], rest.split("."), copy.deepcopy(value))
        return cls(**values)

    def replace(self: S, overrides: Mapping | None = None, **changes) -> S:
        """A new instance with ``overrides`` (a dict, dotted keys allowed) and ``changes`` applied, checked."""
        return type(self).from_dict({**(overrides or {}), **changes}, base=self)

    def to_dict(self) -> dict:
        """Every setting by name (a deep copy: lists and dicts are the caller's to change)."""
        return {f.name: copy.deepcopy(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def describe(cls) -> list[dict]:
        """Each setting's ``name``, ``type`` (as text), ``default`` and ``doc``, in declaration order."""
        hints = _hints(cls)
        defaults = cls()
        return [{"name": f.name, "type": describe_type(hints[f.name]), "default": getattr(defaults, f.name),
                 "doc": f.metadata.get("doc", "")} for f in dataclasses.fields(cls)]


def _set_path(d: dict, path: list[str], value) -> None:
    for k in path[:-1]:
        d = d.setdefault(k, {})
        if not isinstance(d, dict):
            raise ShowmeError(f"'{k}' is not a dict, so a setting below it names nothing", None,
                              "write the whole value instead")
    d[path[-1]] = value


def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _matches(value, tp) -> bool:
    """Whether ``value`` fits the annotation ``tp`` (bool is not an int; an int is a float)."""
    if tp is Any:
        return True
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        return any(_matches(value, a) for a in typing.get_args(tp))
    if origin is Literal:
        return any(type(value) is type(a) and value == a for a in typing.get_args(tp))
    if tp is type(None):
        return value is None
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is str:
        return isinstance(value, str)
    if tp is list or origin is list:
        args = typing.get_args(tp)
        return isinstance(value, list) and (not args or all(_matches(v, args[0]) for v in value))
    if tp is dict or origin is dict:
        return isinstance(value, dict)
    return isinstance(value, tp)


def describe_type(tp) -> str:
    """The annotation as a user reads it: ``one of auto, on, off``, ``a number``, ``a list``..."""
    origin = typing.get_origin(tp)
    if origin is Literal:
        args = typing.get_args(tp)
        return (_literal_text(args[0]) if len(args) == 1 else
                "one of " + ", ".join(_literal_text(a) for a in args))
    if origin in (Union, types.UnionType):
        parts = [describe_type(a) for a in typing.get_args(tp)]
        return " or ".join(parts)
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a text", type(None): "null",
             list: "a list", dict: "a dict (JSON object)", Any: "any value"}
    if origin is list:
        return "a list"
    if origin is dict:
        return "a dict (JSON object)"
    return names.get(tp, getattr(tp, "__name__", str(tp)))


def _literal_text(a) -> str:
    if isinstance(a, bool):
        return "true" if a else "false"
    return str(a)


def _example(f: dataclasses.Field, tp) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return _literal_text(typing.get_args(tp)[0])
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    import json

    return json.dumps(default)
