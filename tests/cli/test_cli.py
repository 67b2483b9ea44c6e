from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from arte.cli.main import app

runner = CliRunner()


def _command_paths() -> list[list[str]]:
    """Every command of the `arte` tree, as argument lists."""
    import typer.main

    out: list[list[str]] = []

    def walk(cmd: object, path: list[str]) -> None:
        out.append(path)
        if hasattr(cmd, "commands"):  # a group (typer may vendor its own click)
            for name, sub in cmd.commands.items():  # type: ignore[attr-defined]
                walk(sub, [*path, name])

    walk(typer.main.get_command(app), [])
    return out


def test_every_command_has_help() -> None:
    paths = _command_paths()
    assert ["demo"] in paths and ["bench", "cycle"] in paths and ["sim", "check"] in paths
    for args in paths:
        res = runner.invoke(app, [*args, "--help"])
        assert res.exit_code == 0, (args, res.output)
        assert "Usage" in res.output, args


def test_version() -> None:
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.startswith("arte ")


def test_demo_writes_layer_images(tmp_path: Path) -> None:
    res = runner.invoke(app, ["demo", "--mapping-only", "--out", str(tmp_path), "--scans", "2"])
    assert res.exit_code == 0, res.output
    for name in ("elevation", "slope", "roughness", "height", "nature_cost", "costmap_mean"):
        png = tmp_path / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["scans"] == 2 and summary["points_inserted"] > 5000
    assert 0 < summary["known_fraction"] < 1


def test_bench_mapping_json() -> None:
    res = runner.invoke(app, ["bench", "mapping", "--points", "20000", "--runs", "2", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    for key in (
        "points_per_s", "reference_points_per_s", "ratio", "layers_ms", "scan_insert_ms",
        "scan_insert_height_ms",
    ):  # fmt: skip
        assert out[key] > 0, key
    assert out["ratio"] == out["points_per_s"] / out["reference_points_per_s"]


def test_bad_option_is_a_clear_error() -> None:
    res = runner.invoke(app, ["demo", "--scans", "0"])
    assert res.exit_code != 0
    assert "--scans" in res.output and "greater than or equal to 1" in res.output


def test_bench_cycle_json_reports_every_stage() -> None:
    res = runner.invoke(app, ["bench", "cycle", "--cycles", "5", "--no-sweep", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["cycle_p95_ms"] >= out["cycle_p50_ms"] > 0
    for stage in ("map_insert", "map_layers", "supervision", "costmap"):
        assert out[f"{stage}_p95_ms"] > 0, stage
    assert out["stage_runs"]["map_insert"] == 5
    assert out["costmap_ratio"] > 0
    # the whole-recompute loop beside it (issue 32): the same costmap, its own timings
    assert out["costmap_max_abs_diff"] < 1e-5
    assert out["full_cycle_p95_ms"] >= out["full_cycle_p50_ms"] > 0
    assert out["full_stage_p50_ms"]["costmap"] > 0 and out["costmap_speedup_p50"] > 0
    assert out["costmap_passes"]["full"] + out["costmap_passes"]["partial"] == 5
    # the work a cycle and its floor on the loop's cores; the default configuration's drive
    assert out["cycle_cpu_p95_ms"] >= out["cycle_cpu_p50_ms"] > 0
    assert out["cycle_floor_p50_ms"] == out["cycle_cpu_p50_ms"] / out["cores"]
    assert out["default_min_online_batch"] == 10
    assert out["default_cycle_p95_ms"] >= out["default_cycle_p50_ms"] > 0
    assert 0 <= out["default_learning_cycles"] <= 5


def test_arte_errors_are_one_clean_line(tmp_path: Path) -> None:
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-m", "arte.cli.main", "run", "--offline", str(tmp_path / "nope.pt")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2
    assert "error:" in res.stderr and "no such Off model file" in res.stderr
    assert "Traceback" not in res.stderr


_MANY = r"""
import contextlib, io, json, sys
from arte.cli.main import cli
out = []
for args in json.loads(sys.argv[1]):
    o, e = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        sys.argv = ["arte", *args]
        try:
            cli()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    out.append([code, o.getvalue(), e.getvalue()])
sys.__stdout__.write(json.dumps(out))
"""


def _arte_many(cases: list[list[str]]) -> list[tuple[int, str, str]]:
    """`arte <args>` for each case, through the executable's entry point (`cli`: exit status,
    stdout, stderr as a user sees them), all in one fresh interpreter: a subprocess each cost
    5 s of imports (68 s for the cases below, 6 s in one)."""
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-c", _MANY, json.dumps(cases)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return [(int(c), o, e) for c, o, e in json.loads(res.stdout)]


def test_unwritable_outputs_fail_first_in_one_line(tmp_path: Path) -> None:
    """A path that cannot be written is refused before any driving (no progress bar, no
    samples), as one line with exit status 2."""
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    cases = [
        (["offline", "--out", str(blocker / "off.pt"), "--samples", "20"], "--out"),
        (
            ["run", "--offline", str(tmp_path / "nope.pt"), "--state", str(blocker / "s.pt")],
            "--state",
        ),
        (["evaluate", "--env", "env1", "--seeds", "0", "--out", str(blocker / "ev")], "--out"),
        (["demo", "--out", str(blocker)], "not a folder"),
        (["sim", "learnability", "--out", str(blocker / "x"), "--seeds", "0,1"], "--out"),
        (["bench", "ocl", "--out", str(blocker / "x")], "--out"),
        (["navigate", "--out", str(blocker / "nav")], "--out"),
        (["navigate", "--offline", str(tmp_path / "nope.pt"), "--out", str(tmp_path)], "no such"),
        (["navigate", "--env", "env9", "--out", str(tmp_path)], "unknown environment"),
        (["navigate", "--rerun", str(blocker / "n.rrd"), "--out", str(tmp_path)], "--rerun"),
        (["navigate", "--rerun", str(tmp_path / "n.txt"), "--out", str(tmp_path)], ".rrd"),
        (
            ["navigate", "--prior", str(tmp_path / "none.npz"), "--out", str(tmp_path)],
            "--prior: prior map",
        ),
        (["navigate", "--prior", str(blocker), "--out", str(tmp_path)], "not a prior map"),
    ]
    results = _arte_many([args for args, _ in cases])
    assert len(results) == len(cases)
    for (args, match), (code, out, err) in zip(cases, results, strict=True):
        assert code == 2, (args, out, err)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and match in lines[0] and "Traceback" not in err, (args, err)
        assert "samples" not in out, args  # nothing ran


def test_help_and_the_learning_config_load_without_torch() -> None:
    """`arte --help` and `arte.learning.config` do not import torch (`arte.learning` loads its
    names on first use), and the package's names still resolve when asked for."""
    import subprocess
    import sys

    code = (
        "import sys, io, contextlib\n"
        "import arte.learning.config\n"
        "from arte.cli.main import cli\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        "        sys.argv = ['arte', '--help']\n"
        "        cli()\n"
        "    except SystemExit:\n"
        "        pass\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
        "from arte.learning import ERU, OCLConfig, mir_scores\n"
        "assert 'torch' in sys.modules and ERU.name == 'eru'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
