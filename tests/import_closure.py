"""The project files a script can import: the closure of its ``stackguide`` imports, read from
the source (every import statement counts, at module level or inside a function)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def module_file(name: str) -> Path | None:
    """src/<name as path>.py or its package's __init__.py, or None if not a project module."""
    base = SRC.joinpath(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imported(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}  # submodules
    found = set()
    for name in names:
        if name.split(".")[0] != "stackguide":
            continue
        parts = name.split(".")
        found |= {".".join(parts[:k]) for k in range(1, len(parts) + 1)}  # parent packages run
    return {n for n in found if module_file(n) is not None}


def direct_imports(path: Path) -> set[Path]:
    """The project source files ``path`` imports itself (parent packages included)."""
    return {module_file(name) for name in _imported(path)}


def closure(script: Path) -> set[Path]:
    """Every project source file that running ``script`` can import, relative to the repo."""
    seen: set[Path] = set()
    todo = [script.resolve()]
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        todo += list(direct_imports(path))
    return {p.relative_to(ROOT) if p.is_relative_to(ROOT) else p for p in seen}
