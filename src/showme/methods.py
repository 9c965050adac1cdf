"""What ``showme methods`` prints and the commands' ``--help`` lists: every registered method, its
presets and its settings with their defaults, read from the two registries (stage 1 and stage 2)."""

from __future__ import annotations

import json

from showme.errors import ShowmeError

STAGES = {"poses": "stage 1 (showme poses)", "recon": "stage 2 (showme reconstruct)"}


def _registry(stage: str):
    if stage == "poses":
        from showme.poses.base import REGISTRY
    else:
        from showme.recon.base import REGISTRY
    return REGISTRY


def describe_methods(name: str | None = None) -> list[dict]:
    """Per method (``name``: one method or ``<method>-<preset>``; ``None``: all): ``stage``, ``name``, ``doc``
    (its one-line summary), ``presets`` (``{preset: overrides}``) and ``settings``
    (:meth:`showme.settings.Settings.describe`)."""
    out = []
    for stage in STAGES:
        reg = _registry(stage)
        for method in reg.names():
            cls = reg.methods[method]
            if name is not None and name != method and name not in (f"{method}-{p}" for p in cls.presets):
                continue
            out.append({"stage": stage, "name": method, "doc": cls.summary, "presets": dict(cls.presets),
                        "settings": cls.Settings.describe()})
    if name is not None and not out:
        known = [n for s in STAGES for n in _registry(s).names(presets=True)]
        raise ShowmeError(f"unknown method '{name}'", None, f"use one of: {', '.join(known)}")
    return out


def _value(v) -> str:
    return json.dumps(v, default=str)


def format_methods(methods: list[dict], settings: bool = True) -> str:
    """``describe_methods``'s list as text: a heading per stage, a block per method."""
    lines, stage = [], None
    for m in methods:
        if m["stage"] != stage:
            stage = m["stage"]
            if lines:
                lines.append("")
            lines.append(f"{STAGES[stage]}:")
        lines.append(f"  {m['name']}: {m['doc']}")
        for preset, overrides in m["presets"].items():
            lines.append(f"    preset {m['name']}-{preset}: "
                         + ", ".join(f"{k}={_value(v)}" for k, v in overrides.items()))
        if settings:
            for s in m["settings"]:
                lines.append(f"    {s['name']} = {_value(s['default'])}  ({s['type']}) {s['doc']}".rstrip())
    return "\n".join(lines)


def help_epilog(stage: str) -> str:
    """The ``--help`` epilog of a command that takes ``stage``'s methods: names, presets and settings with
    their defaults (paragraphs, as the help's formatter reflows them)."""
    blocks = [f"Methods of {STAGES[stage]}, their presets and settings (defaults); `showme methods NAME` "
              "explains each setting."]
    for m in describe_methods():
        if m["stage"] != stage:
            continue
        presets = ", ".join(f"{m['name']}-{p}" for p in m["presets"])
        settings = ", ".join(f"{s['name']}={_value(s['default'])}" for s in m["settings"]) or "(none)"
        blocks.append(f"{m['name']}" + (f" (presets: {presets})" if presets else "") + f": {settings}")
    return "\n\n".join(blocks)
