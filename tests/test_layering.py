"""The data flow's one-way rules, read from every import statement of the source (AST):
``algorithms/`` imports neither ``laserbench.sim`` nor Mitsuba/drjit (it runs on a vehicle's data),
and only ``sim/render/`` imports Mitsuba or drjit."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RENDERER = {"mitsuba", "drjit"}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _sources(folder: str):
    return sorted((ROOT / folder).rglob("*.py"))


@pytest.mark.parametrize("path", _sources("algorithms"), ids=lambda p: p.name)
def test_algorithms_import_neither_sim_nor_the_renderer(path):
    bad = {n for n in _imports(path)
           if n.split(".")[0] in RENDERER or n.startswith("laserbench.sim") or n == "sim"}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", [p for p in _sources("sim") if "render" not in p.parts],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_only_the_render_package_imports_mitsuba(path):
    bad = {n for n in _imports(path) if n.split(".")[0] in RENDERER}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"
