"""Every module of laserbench.sim and laserbench.algorithms says what is public: an ``__all__``
whose names exist, and every function or class it defines without a leading underscore listed
there (the rest is private by name)."""
from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _modules():
    for src, pkg in (("algorithms", "laserbench.algorithms"), ("sim", "laserbench.sim")):
        for path in sorted((ROOT / src).rglob("*.py")):
            rel = path.relative_to(ROOT / src).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            yield ".".join([pkg, *parts]), path


MODULES = list(_modules())


@pytest.mark.parametrize("name,path", MODULES, ids=[m for m, _ in MODULES])
def test_module_declares_its_public_names(name, path):
    tree = ast.parse(path.read_text())
    defined = [n.name for n in tree.body
               if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
    public = [n for n in defined if not n.startswith("_")]
    if name == "laserbench.sim.render.integrator":  # defined under a Mitsuba variant
        importlib.import_module("laserbench.sim.render.backend").select_variant()
    module = importlib.import_module(name)
    if not hasattr(module, "__all__"):
        assert path.name == "__init__.py" and not public, f"{path}: no __all__"
        return
    missing = [n for n in module.__all__ if not hasattr(module, n)]
    assert not missing, f"{path}: __all__ names {missing} that do not exist"
    unlisted = sorted(set(public) - set(module.__all__))
    assert not unlisted, (f"{path}: public {unlisted} not in __all__ (list them, or make them "
                          "private with a leading underscore)")
    assert len(set(module.__all__)) == len(module.__all__)
