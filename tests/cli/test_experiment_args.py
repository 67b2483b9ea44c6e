"""Issue 31: every `arte experiment` command checks every argument before its first run and
before anything is written: an empty list, a seed that is not one, a rate that is not finite,
an unknown environment or route is one line on stderr and exit status 2, and neither `--out`
nor `--cache` is created. Run through the `arte` executable's own entry point (`cli()`)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from arte.cli.main import cli

CACHED = {"adaptation", "terrain-ocl", "table2"}
"""The commands with a `--cache` (it must not be created either)."""

CASES = [
    # empty lists
    (["adaptation", "--envs", ""], "--envs"),
    (["adaptation", "--seeds", " , "], "--seeds"),
    (["adaptation", "--methods", ""], "--methods"),
    (["adaptation", "--counts", ""], "--counts"),
    (["adaptation", "--eru-lambda", ""], "--eru-lambda"),
    (["terrain-ocl", "--methods", ""], "--methods"),
    (["terrain-ocl", "--inits", ""], "--inits"),
    (["constraint-map", "--envs", ""], "--envs"),
    (["constraint-map", "--seeds", ""], "--seeds"),
    (["constraint-map", "--routes", ","], "--routes"),
    (["table2", "--envs", ""], "--envs"),
    (["table2", "--methods", ""], "--methods"),
    (["table2", "--seeds", ""], "--seeds"),
    (["eru-search", "--taus", ""], "--taus"),
    # values that are not what they name, caught before any run
    (["adaptation", "--seeds", "1e20"], "--seeds"),
    (["adaptation", "--seeds", str(2**70)], "seed"),
    (["adaptation", "--seeds", "0,0"], "twice"),
    (["adaptation", "--lr", "inf"], "lr"),
    (["adaptation", "--eru-tau", "nan"], "--eru-tau"),
    (["adaptation", "--envs", "env1,env9"], "env9"),
    (["adaptation", "--methods", "ft,magic"], "magic"),
    (["terrain-ocl", "--lr", "inf"], "lr"),
    (["terrain-ocl", "--eru-lambda", "nan"], "--eru-lambda"),
    (["constraint-map", "--seeds", "1e20"], "--seeds"),
    (["constraint-map", "--seeds", str(2**70)], "seed"),
    (["constraint-map", "--envs", "env1,env9"], "env9"),
    (["constraint-map", "--routes", "direct,nowhere"], "nowhere"),
    (["constraint-map", "--rule", "magic"], "constraint"),
    (["table2", "--envs", "env9"], "env9"),
]


def _arte(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *args: str):
    monkeypatch.setattr(sys, "argv", ["arte", *args])
    with pytest.raises(SystemExit) as exc:
        cli()
    captured = capsys.readouterr()
    return exc.value.code, captured.out, captured.err


@pytest.mark.parametrize(("args", "match"), CASES, ids=[" ".join(a) for a, _ in CASES])
def test_a_bad_argument_is_one_line_exit_2_and_nothing_written(
    args: list[str], match: str, tmp_path: Path, monkeypatch, capsys
) -> None:
    out, cache = tmp_path / "out", tmp_path / "cache"
    paths = ["--out", str(out)] + (["--cache", str(cache)] if args[0] in CACHED else [])
    code, stdout, stderr = _arte(monkeypatch, capsys, "experiment", *args, *paths)
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert code == 2, (stdout, stderr)
    assert len(lines) == 1 and lines[0].startswith("error:"), stderr
    assert match in lines[0] and "Traceback" not in stderr, stderr
    assert not out.exists() and not cache.exists()  # nothing written, nothing collected
    assert "runs finished" not in stdout
