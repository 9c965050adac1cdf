"""The package layering drawn in the README holds: a package imports only from its own layer or the
ones below it (function-level imports included), so there is no import cycle between packages."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "showme"


def readme_layers() -> list[set[str]]:
    """The layers of the README's "Layers" line, lowest first."""
    line = next(x for x in (ROOT / "README.md").read_text().splitlines() if x.startswith("Layers, lowest first"))
    groups = line.split(":", 1)[1].split("->")
    return [set(re.findall(r"[a-z_]+", g.replace("`", " "))) for g in groups]


def package_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def imports(path: Path) -> set[str]:
    """The ``showme`` packages that ``path`` imports, at any depth of the file."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "showme":
            out.add(package_of(node.module))
        elif isinstance(node, ast.Import):
            out |= {package_of(a.name) for a in node.names if a.name.split(".")[0] == "showme"}
    return out


def test_the_readme_names_every_package_once():
    layers = readme_layers()
    named = [p for layer in layers for p in layer]
    assert len(named) == len(set(named)), "a package in two layers"
    present = {p.stem if p.is_file() else p.name for p in SRC.iterdir()
               if (p.suffix == ".py" and p.stem not in ("__init__", "__main__")) or (p.is_dir() and any(p.glob("*.py")))}
    assert present == set(named), (present - set(named), set(named) - present)


def test_no_package_imports_a_higher_layer():
    rank = {p: i for i, layer in enumerate(readme_layers()) for p in layer}
    rank["__init__"] = rank["__main__"] = len(rank)
    wrong = []
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC)
        me = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        for target in imports(path) - {me}:
            if rank.get(target, -1) > rank.get(me, len(rank)):
                wrong.append(f"{rel} ({me}) imports {target}")
    assert not wrong, wrong


def test_the_check_sees_an_upward_import(tmp_path):
    """The rule can fail: a lower-layer file that imports a higher one is found."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from showme.poses.base import get_method\n")
    assert imports(bad) == {"poses"}
    rank = {p: i for i, layer in enumerate(readme_layers()) for p in layer}
    assert rank["poses"] > rank["data"] and rank["masks"] < rank["poses"] and rank["geometry"] < rank["data"]
