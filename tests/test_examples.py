"""The newcomer's example (`examples/scan_to_command.py`) runs the whole chain through the
library alone, scan -> map -> sample -> learner -> costmap -> plan -> command, and stays true."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scan_to_command.py"


def test_the_example_imports_nothing_of_the_studies() -> None:
    tree = ast.parse(EXAMPLE.read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert any(m.startswith("arte.") for m in names)
    assert not [m for m in names if m.startswith("arte.experiments")]


@pytest.mark.timeout(300)
def test_scan_to_command_learns_plans_and_drives() -> None:
    pytest.importorskip("mujoco")
    spec = importlib.util.spec_from_file_location("scan_to_command", EXAMPLE)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.main(["--warmup", "12", "--seconds", "10"])
    assert res["samples"] >= 10  # the Mean drive paired patches with felt costs
    assert res["learned_samples"] > 0 and res["steps"] > 0  # ERU learned online
    assert res["fused"] > 0 and res["path_points"] >= 2  # costmaps reached the planner
    assert res["moved_m"] > 1.0  # and the tracker's commands moved the robot
