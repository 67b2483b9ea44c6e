"""The layering of DESIGN.md: imports point down only."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "arte"

# the applications on top: no library layer imports them
_APPS = {"ros", "experiments", "cli", "bench"}

# package -> arte packages it must not import
FORBIDDEN = {
    "core": {
        "mapping",
        "costmap",
        "learning",
        "supervision",
        "planning",
        "metrics",
        "sim",
        "io",
        "pipeline",
        "ros",
        "experiments",
        "cli",
        "bench",
        "viz",
    },
    "mapping": {
        "costmap",
        "learning",
        "supervision",
        "planning",
        "sim",
        "pipeline",
        "ros",
        "experiments",
        "cli",
        "bench",
        "viz",
    },
    "learning": {
        "mapping",
        "costmap",
        "supervision",
        "sim",
        "pipeline",
        "ros",
        "experiments",
        "cli",
    },
    "sim": {
        "mapping",
        "costmap",
        "learning",
        "supervision",
        "planning",
        "pipeline",
        "ros",
        "experiments",
        "cli",
        "io",
        "bench",
        "viz",
    },
    "supervision": {
        "mapping",
        "costmap",
        "learning",
        "sim",
        "pipeline",
        "ros",
        "experiments",
        "cli",
    },
    "costmap": {"pipeline", "ros", "experiments", "cli", "sim", "planning"},
    "pipeline": {"experiments", "cli", "ros", "sim", "bench"},
    # the planning layer sits beside `costmap`: it reads `core.Costmap`, never the builders
    "planning": _APPS | {"costmap", "learning", "supervision", "mapping", "sim", "pipeline"},
    # the PMI metrics read an IMU log (core types) and nothing else
    "metrics": _APPS
    | {"mapping", "costmap", "learning", "supervision", "planning", "sim", "pipeline"},
    "io": {"sim", "ros", "experiments", "cli", "bench"},
    "ros": {"sim", "experiments", "cli", "bench"},
    # speed benchmarks measure the components; the studies (Table III included) are experiments
    "bench": {"experiments", "cli", "ros"},
    "experiments": {"cli", "ros"},
}


def _arte_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module]
        else:
            continue
        for n in names:
            parts = n.split(".")
            if parts[0] == "arte" and len(parts) > 1:
                out.add(parts[1])
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_point_down(package: str) -> None:
    root = SRC / package
    if not root.exists():
        pytest.skip(f"arte.{package} does not exist yet")
    for py in root.rglob("*.py"):
        bad = _arte_imports(py) & FORBIDDEN[package]
        assert not bad, f"{py.relative_to(SRC)} imports arte.{sorted(bad)}"


def test_torch_stays_out_of_mapping_and_core() -> None:
    """No module-level torch import in core or mapping (core's torch-file reader imports it
    when called), and importing them does not load torch."""
    import subprocess
    import sys

    for package in ("core", "mapping"):
        for py in (SRC / package).rglob("*.py"):
            tree = ast.parse(py.read_text())
            for node in tree.body:
                names = (
                    [a.name for a in node.names]
                    if isinstance(node, ast.Import)
                    else [node.module or ""]
                    if isinstance(node, ast.ImportFrom)
                    else []
                )
                assert not any(n.split(".")[0] == "torch" for n in names), py
    code = "import sys, arte.core, arte.mapping; print('torch' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False"


def test_the_sweep_engine_is_generic() -> None:
    """`experiments.sweep` knows no study: it imports only `arte.core` of ARTE, and importing it
    loads neither torch nor Ray (Ray is imported when a sweep needs it)."""
    import subprocess
    import sys

    assert _arte_imports(SRC / "experiments" / "sweep.py") <= {"core"}
    code = "import sys, arte.experiments.sweep; print('torch' in sys.modules, 'ray' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False False"
