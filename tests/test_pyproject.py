"""The package metadata tells the truth about the code: its Python and its dependencies."""

from __future__ import annotations

import ast
import re
import subprocess
import tomllib
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((PROJECT_ROOT / "pyproject.toml").read_text())["project"]
NEWER_STDLIB = {"tomllib": (3, 11)}  # standard modules irmarl may use, and the Python that added them


def imported_modules() -> set[str]:
    """Top-level names of every module irmarl's code imports."""
    names = set()
    for path in (PROJECT_ROOT / "irmarl").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module.split(".")[0])
    return names


def test_requires_python_covers_the_standard_modules_used():
    low = tuple(int(v) for v in re.fullmatch(r">=\s*(\d+)\.(\d+)", PROJECT["requires-python"]).groups())
    for module, version in NEWER_STDLIB.items():
        if module in imported_modules():
            assert low >= version, f"{module} needs Python {version}, requires-python says {low}"


def test_every_declared_dependency_is_imported():
    imported = imported_modules()
    unused = [dep for dep in PROJECT["dependencies"]
              if re.match(r"[A-Za-z0-9_.-]+", dep).group().lower().replace("-", "_") not in imported]
    assert unused == []


def test_the_layer_contracts_hold():
    # The same check .ci/run makes first; here so the README's test command guards the layering too.
    contracts = tomllib.loads((PROJECT_ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    done = subprocess.run(["lint-imports"], capture_output=True, text=True, cwd=PROJECT_ROOT)
    assert done.returncode == 0, done.stdout[-2000:]
    assert f"{len(contracts)} kept, 0 broken" in done.stdout
