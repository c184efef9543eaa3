"""Every import a Python source file makes, module level and inside functions, read from its
syntax tree (the layer test and the extras test both need them). A module of its own, not
conftest.py, so that test modules can import it."""

from __future__ import annotations

import ast
from pathlib import Path


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of each import in ``path``, in line order; relative
    imports (none in this project) are left out."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
    return sorted(out)
