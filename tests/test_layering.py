"""The layering of docs/design.md: every package sits on a declared floor, and imports point to
lower floors only.

An allow-list: a package (or top-level module) of `arte` that is not in `FLOORS` fails until its
floor is declared here, so a new package is checked from its first commit. Two packages on one
floor never import each other (`planning` reads `core.Costmap`, never `costmap`'s builders; `sim`
produces what `io` produces without importing it).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "arte"

FLOORS: dict[str, int] = {
    # the types, errors and helpers everything shares
    "core": 0,
    # the components: each needs only core
    "mapping": 1,
    "supervision": 1,
    "learning": 1,
    "metrics": 1,
    "sim": 1,
    "io": 1,
    "viz": 1,
    # the sweep engine the studies run on (result store, resume, run locks, Ray)
    "sweep": 1,
    # dense inference of Π_θ (reads supervision's patch layout) and the planner/tracker
    "costmap": 2,
    "planning": 2,
    # the ARTE loop (Algorithm 1) assembled from the components
    "pipeline": 3,
    # the loops that run it: the costmap joined to the planner (Drive), the episode, the bag
    # runner, the scripted tours, the recorder, the soak, the sample cache; the speed benchmarks
    "runners": 4,
    "bench": 4,
    # the applications: the ROS node, the studies
    "ros": 5,
    "experiments": 5,
    # thin commands on top
    "cli": 6,
}
"""Each package's floor: it may import packages of lower floors only."""


def _packages() -> set[str]:
    out = {p.name for p in SRC.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    out |= {p.stem for p in SRC.glob("*.py") if p.stem != "__init__"}
    return out


def _files(package: str) -> list[Path]:
    root = SRC / package
    return sorted(root.rglob("*.py")) if root.is_dir() else [SRC / f"{package}.py"]


def _module_of(path: Path) -> list[str]:
    """The dotted module path of a file under `SRC` (["arte", "runners", "bag"]); a file
    elsewhere (a test's) is taken as a module of the package `arte.<its folder>`."""
    try:
        rel = path.resolve().relative_to(SRC)
        parts = ["arte", *rel.with_suffix("").parts]
    except ValueError:
        parts = ["arte", path.parent.name, path.stem]
    return parts[:-1] if parts[-1] == "__init__" else parts


def _absolute(node: ast.ImportFrom, path: Path) -> list[str]:
    """The modules an ImportFrom names, made absolute: `from ..pipeline import x` in
    arte/runners/bag.py is arte.pipeline, `from . import x` arte.runners.x."""
    if not node.level:
        return [node.module] if node.module else []
    here = _module_of(path)
    package = here if path.name == "__init__.py" else here[:-1]
    base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
    if node.module:
        return [".".join([*base, node.module])]
    return [".".join([*base, a.name]) for a in node.names]


def _arte_imports(path: Path) -> set[str]:
    """The packages of `arte` a file imports (absolute or relative, at any depth)."""
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            names = _absolute(node, path)
        else:
            continue
        for n in names:
            parts = n.split(".")
            if parts[0] == "arte" and len(parts) > 1:
                out.add(parts[1])
    return out


def test_every_package_has_a_floor() -> None:
    undeclared = _packages() - set(FLOORS)
    assert not undeclared, f"declare the floor of {sorted(undeclared)} in FLOORS"
    assert not set(FLOORS) - _packages(), "FLOORS names a package that is gone"


def _upward(imports: set[str], package: str) -> set[str]:
    """The imported packages that are not on a lower floor than `package` (undeclared ones
    included)."""
    floor = FLOORS[package]
    return {p for p in imports - {package} if FLOORS.get(p, floor) >= floor}


@pytest.mark.parametrize("package", sorted(FLOORS))
def test_imports_point_down(package: str) -> None:
    for py in _files(package):
        up = _upward(_arte_imports(py), package)
        assert not up, f"{py.relative_to(SRC)} (floor {FLOORS[package]}) imports arte.{sorted(up)}"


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
    """`arte.sweep` knows no study: its modules import only `arte.core` and each other, and
    importing it loads neither torch nor Ray (Ray is imported when a sweep needs it)."""
    import subprocess
    import sys

    for py in (SRC / "sweep").glob("*.py"):
        assert _arte_imports(py) <= {"core", "sweep"}, py
    code = "import sys, arte.sweep; print('torch' in sys.modules, 'ray' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False False"


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    """The rule itself: an import of a higher floor, a same-floor neighbour or an undeclared
    package is caught, inside a function too; an import of a lower floor is not."""
    py = tmp_path / "m.py"
    py.write_text(
        "import arte.core.errors\n"
        "def f():\n    from arte.pipeline import Arte\n    import arte.sim.world\n"
        "    from arte.newpkg import x\n"
    )
    found = _arte_imports(py)
    assert found == {"core", "pipeline", "sim", "newpkg"}
    assert _upward(found, "mapping") == {"pipeline", "sim", "newpkg"}


def test_the_check_sees_a_relative_import(tmp_path: Path) -> None:
    """A relative import counts as what it names: `from ..experiments import x` in a runner is
    an upward import; `from . import y` and `from .z import w` stay in the package."""
    pkg = SRC / "runners"
    up = _absolute(ast.parse("from ..experiments.sweep import x").body[0], pkg / "bag.py")  # type: ignore[arg-type]
    assert up == ["arte.experiments.sweep"]
    assert _absolute(ast.parse("from . import tour").body[0], pkg / "bag.py") == [  # type: ignore[arg-type]
        "arte.runners.tour"
    ]
    assert _absolute(ast.parse("from .bag import y").body[0], pkg / "__init__.py") == [  # type: ignore[arg-type]
        "arte.runners.bag"
    ]
    assert _absolute(
        ast.parse("from ...core import z").body[0], SRC / "experiments" / "data" / "truth.py"
    ) == [  # type: ignore[arg-type]
        "arte.core"
    ]
    py = tmp_path / "runners" / "m.py"
    py.parent.mkdir()
    py.write_text(
        "from ..experiments import sweep\nfrom . import tour\nfrom ..core import errors\n"
    )
    packages = _arte_imports(py)
    assert packages == {"experiments", "runners", "core"}
    assert _upward(packages, "runners") == {"experiments"}


def test_the_studies_data_layer_imports_no_study() -> None:
    """`experiments/data/` (probe truth, records, statistics, costmap files) is what the
    studies share: of `arte.experiments` it may import only itself, never a study (the drives
    that collect its data and the sample-set cache are `arte.runners`', a floor below)."""
    allowed = {"data"}
    for py in (SRC / "experiments" / "data").rglob("*.py"):
        tree = ast.parse(py.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for parts in (n.split(".") for n in names):
                if parts[:2] == ["arte", "experiments"] and len(parts) > 2:
                    assert parts[2] in allowed, f"{py.relative_to(SRC)} imports {'.'.join(parts)}"
