"""Settings files at the CLI boundary: UTF-8 only (one clear line otherwise), and numbers as
YAML 1.2 reads them (`1e6` is a float, not the string PyYAML's YAML 1.1 rules make of it)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from arte.cli.main import app
from arte.cli.ros import load_yaml
from arte.core.errors import ConfigError
from arte.core.settings import from_mapping, load_settings_file, parse_settings
from arte.pipeline import ArteConfig

TEXT = "arte:\n  seed: 3\n  map:\n    size_m: 20.0\n"


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("1e6", 1e6),
        ("1e-3", 1e-3),
        ("-2E+5", -2e5),
        ("+3e2", 300.0),
        ("1.5e3", 1500.0),
        (".5e1", 5.0),
        ("1_000e1", 10000.0),
        ("12", 12),
        ("1.0", 1.0),
        ("0x10", 16),
        (".inf", float("inf")),
    ],
)
def test_yaml_numbers_are_read_as_numbers(text, value):
    got = parse_settings(f"x: {text}\n")["x"]
    assert got == value and type(got) is type(value)
    assert yaml.safe_load(f"x: {text}")["x"] in (value, text)  # PyYAML alone: maybe a string


@pytest.mark.parametrize("text", ["1e", "e5", "1e6e", "1e6.0", "1.2.3e4", "'1e6'", "1e 6"])
def test_what_is_not_a_number_stays_a_string(text):
    got = parse_settings(f"x: {text}\n")["x"]
    assert isinstance(got, str)


def test_plain_safe_loader_is_not_changed():
    parse_settings("x: 1e6\n")
    assert yaml.safe_load("x: 1e6") == {"x": "1e6"}  # the project's loader is a subclass


@settings(max_examples=200, deadline=None)
@given(
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.sampled_from(["{:e}", "{:E}", "{:.3e}", "{!r}", "{:g}"]),
)
def test_any_float_written_with_an_exponent_reads_back(x, fmt):
    text = fmt.format(x)
    got = parse_settings(f"x: {text}\n")["x"]
    assert isinstance(got, int | float) and got == pytest.approx(float(text), rel=1e-12)


def test_1e6_reaches_the_config_as_a_number(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("map:\n  resolution_m: 5e-2\n  size_m: 4e1\nmax_pose_jump_m: 2e0\n")
    cfg = from_mapping(ArteConfig, load_settings_file(path))
    assert cfg.map.resolution_m == 0.05 and cfg.map.size_m == 40.0 and cfg.max_pose_jump_m == 2.0
    path.write_text("map:\n  size_m: 1e6\n")
    with pytest.raises(ConfigError, match=r"size_m=1e\+06 would need .*PiB.*at most 4 GiB"):
        from_mapping(ArteConfig, load_settings_file(path))


def _bad_files(tmp: Path) -> dict[str, tuple[Path, str]]:
    """name -> (file, a phrase its error must hold)."""
    out = {}
    for name, data, phrase in [
        ("utf16-bom", TEXT.encode("utf-16"), "UTF-16"),
        ("utf16-be-bom", b"\xfe\xff" + TEXT.encode("utf-16-be"), "UTF-16"),
        ("utf16-le", TEXT.encode("utf-16-le"), "UTF-16 without a byte-order mark"),
        ("utf16-be", TEXT.encode("utf-16-be"), "UTF-16 without a byte-order mark"),
        ("utf32", TEXT.encode("utf-32"), "UTF-32"),
        ("latin1", "arte:\n  # café, Größe\n  seed: 3\n".encode("latin-1"), "0xe9"),
        ("not-yaml", b"arte: [1, 2\n", "not YAML at line"),
        ("a-list", b"- 1\n- 2\n", "expected a mapping"),
    ]:
        p = tmp / f"{name}.yaml"
        p.write_bytes(data)
        out[name] = (p, phrase)
    return out


BAD = [
    "utf16-bom", "utf16-be-bom", "utf16-le", "utf16-be", "utf32", "latin1", "not-yaml", "a-list"
]  # fmt: skip


@pytest.mark.parametrize("name", BAD)
def test_a_bad_settings_file_is_one_config_error_line(tmp_path, name):
    path, phrase = _bad_files(tmp_path)[name]
    for load in (load_settings_file, load_yaml):
        with pytest.raises(ConfigError) as err:
            load(path)
        msg = str(err.value)
        assert "\n" not in msg and phrase in msg and str(path) in msg
        assert msg.startswith("--config ")


def test_utf8_with_or_without_bom_and_empty_files_load(tmp_path):
    a, b, c = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "c.yaml"
    a.write_text(TEXT, encoding="utf-8")
    b.write_bytes(b"\xef\xbb\xbf" + TEXT.encode())
    c.write_bytes(b"")
    assert load_settings_file(a) == load_settings_file(b) == yaml.safe_load(TEXT)
    assert load_settings_file(c) == {}
    (tmp_path / "d.yaml").write_text("arte:\n  # Größe: unicode comments are fine\n  seed: 1\n")
    assert load_settings_file(tmp_path / "d.yaml") == {"arte": {"seed": 1}}
    with pytest.raises(ConfigError, match="cannot read"):
        load_settings_file(tmp_path / "missing.yaml")


@pytest.mark.parametrize("name", ["utf16-bom", "latin1", "utf16-le"])
def test_the_cli_prints_one_line_and_exits_2(tmp_path, name):
    path, phrase = _bad_files(tmp_path)[name]
    args = ["bag", "process", str(tmp_path / "no.bag"), "--config", str(path)]
    res = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and phrase in lines[0]
    assert "Traceback" not in res.output


def test_the_arte_executable_reports_a_utf16_config_and_1e6_in_one_line(tmp_path):
    exe = Path(sys.executable).with_name("arte")
    if not exe.exists():
        pytest.skip("the arte script is not installed in this environment")
    files = _bad_files(tmp_path)
    big = tmp_path / "big.yaml"
    big.write_text("arte:\n  map:\n    size_m: 1e6\n")
    for path, phrase in [files["utf16-bom"], (big, "would need")]:
        run = subprocess.run(
            [str(exe), "bag", "process", str(tmp_path / "no.bag"), "--config", str(path),
             "--out", str(tmp_path / "out")],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert run.returncode == 2, run.stderr
        lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and phrase in lines[0] and "Traceback" not in run.stderr
    assert "size_m=1e+06" in lines[0] and "at most 4 GiB" in lines[0]
