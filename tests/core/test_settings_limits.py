"""Settings files are bounded (issue 31): alias expansion, duplicate keys, the file's size, and
the values an error message prints. Each refusal is one ConfigError line naming the file and,
where YAML has one, the line."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from arte.cli.main import app
from arte.cli.ros import load_yaml
from arte.core.errors import ConfigError, short_repr
from arte.core.settings import (
    MAX_ALIAS_NODES,
    MAX_ALIASES,
    MAX_SETTINGS_BYTES,
    from_mapping,
    load_settings_file,
    parse_settings,
)
from arte.pipeline import ArteConfig
from arte.ros.node import NodeSettings


def bomb(levels: int, width: int = 9) -> str:
    """A "billion laughs" list of `width ** (levels + 1)` strings in a few hundred bytes: each
    level is a list of one anchored list of the level below and `width - 1` aliases of it."""
    text = "&l0 [" + ", ".join(['"x"'] * width) + "]"
    for n in range(1, levels + 1):
        text = f"&l{n} [{text}" + f", *l{n - 1}" * (width - 1) + "]"
    return text


def bomb_file(tmp_path: Path, levels: int) -> Path:
    path = tmp_path / "bomb.yaml"
    path.write_text(f"arte:\n  seed: {bomb(levels)}\n")
    return path


def _one_line(msg: str, path: Path) -> None:
    assert "\n" not in msg and str(path) in msg and len(msg) < 400, msg


# -- aliases ---------------------------------------------------------------------------------


def test_a_small_alias_bomb_is_refused_naming_the_line(tmp_path):
    path = bomb_file(tmp_path, 4)  # 9**5 = 59,049 strings once expanded
    with pytest.raises(ConfigError) as err:
        from_mapping(NodeSettings, load_yaml(path))
    msg = str(err.value)
    _one_line(msg, path)
    assert "alias" in msg and "line 2" in msg and f"{MAX_ALIAS_NODES:,}" in msg


def test_the_billion_laughs_bomb_ends_at_once(tmp_path):
    path = bomb_file(tmp_path, 8)  # 9**9 = 387 million strings once expanded
    assert path.stat().st_size < 500
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"alias.* line 2") as err:
        load_settings_file(path)
    assert time.perf_counter() - t0 < 1.0
    _one_line(str(err.value), path)


def test_the_cli_reports_the_bomb_in_one_line(tmp_path):
    path = bomb_file(tmp_path, 8)
    args = ["bag", "process", str(tmp_path / "no.bag"), "--config", str(path)]
    res = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "alias" in lines[0]
    assert "Traceback" not in res.output and "x', 'x" not in res.output


def test_too_many_alias_uses_are_refused():
    text = "a: &a 1\nb: [" + ", ".join(["*a"] * (MAX_ALIASES + 1)) + "]\n"
    with pytest.raises(ConfigError, match=rf"more than {MAX_ALIASES} aliases .*line 2"):
        parse_settings(text)
    ok = "a: &a 1\nb: [" + ", ".join(["*a"] * MAX_ALIASES) + "]\n"
    assert parse_settings(ok)["b"] == [1] * MAX_ALIASES


def test_a_recursive_alias_is_refused():
    with pytest.raises(ConfigError, match=r"recursive alias \*r .*line 1"):
        parse_settings("robot: &r {lidar_xyz_m: *r}\n")


def test_ordinary_aliases_and_merge_keys_still_load():
    text = (
        "base: &base {seed: 3, method: er}\n"
        "arte:\n  <<: *base\n  method: mir\n"
        "xyz: &xyz [0.2, 0, 0.5]\nother: *xyz\n"
    )
    data = parse_settings(text)
    assert data["arte"] == {"seed": 3, "method": "mir"} and data["other"] == [0.2, 0, 0.5]


# -- duplicate keys --------------------------------------------------------------------------


def test_a_duplicate_key_is_refused_at_its_second_line(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("arte:\n  seed: 1\n  method: er\n  seed: 2\n")
    with pytest.raises(ConfigError) as err:
        load_settings_file(path)
    msg = str(err.value)
    _one_line(msg, path)
    assert "duplicate key 'seed'" in msg and "line 4" in msg and "first at line 2" in msg


def test_duplicate_keys_are_refused_at_the_top_and_in_flow_mappings():
    with pytest.raises(ConfigError, match=r"duplicate key 'arte' at line 3"):
        parse_settings("arte: {}\nname: x\narte: {seed: 1}\n")
    with pytest.raises(ConfigError, match=r"duplicate key 1 at line 1"):
        parse_settings("a: {1: x, 1: y}\n")
    assert parse_settings("a: {1: x, '1': y}\n") == {"a": {1: "x", "1": "y"}}


# -- size ------------------------------------------------------------------------------------


def test_a_file_over_the_size_limit_is_refused(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"# " + b"x" * (MAX_SETTINGS_BYTES - 3) + b"\n")  # exactly the limit
    assert load_settings_file(path) == {}
    path.write_bytes(b"# " + b"x" * (MAX_SETTINGS_BYTES - 2) + b"\n")  # one byte more
    with pytest.raises(ConfigError) as err:
        load_settings_file(path)
    msg = str(err.value)
    _one_line(msg, path)
    assert "larger than 1 MiB" in msg


def test_dev_zero_ends_quickly():
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"/dev/zero: the file is larger than 1 MiB"):
        load_settings_file("/dev/zero")
    assert time.perf_counter() - t0 < 5.0


def test_an_endless_fifo_ends_quickly(tmp_path):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)

    def feed() -> None:
        try:
            with open(fifo, "wb") as fh:
                for _ in range(64):  # 64 MiB at most; the reader stops after 1 MiB
                    fh.write(b"#" * 2**20)
        except BrokenPipeError:
            pass

    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    with pytest.raises(ConfigError, match="larger than 1 MiB"):
        load_settings_file(fifo)
    writer.join(timeout=10)
    assert not writer.is_alive()


def test_text_over_the_size_limit_is_refused():
    with pytest.raises(ConfigError, match="larger than 1 MiB"):
        parse_settings("#" * (MAX_SETTINGS_BYTES + 1))


# -- values in errors ------------------------------------------------------------------------


def test_an_error_prints_a_long_value_cut_short():
    long = "z" * 5000
    for text in (f"arte:\n  seed: {long}\n", f"arte:\n  seed: [{', '.join(['1'] * 5000)}]\n"):
        with pytest.raises(ConfigError) as err:
            from_mapping(NodeSettings, parse_settings(text))
        msg = str(err.value)
        assert "expected an integer" in msg and len(msg) < 200, msg
        assert "…" in msg or "..." in msg  # a string cut, a list's further items left out


def test_a_long_string_in_a_dataclass_check_is_cut_short():
    with pytest.raises(ConfigError) as err:
        from_mapping(ArteConfig, parse_settings(f"method: {'q' * 5000}\n"))
    assert "…" in str(err.value) and len(str(err.value)) < 600


def test_a_huge_integer_is_one_error_line_not_a_traceback():
    with pytest.raises(ConfigError, match=r"integer of 5000 digits .*line 1"):
        parse_settings("seed: " + "1" * 5000 + "\n")
    with pytest.raises(ConfigError) as err:
        from_mapping(ArteConfig, parse_settings("seed: " + "9" * 4000 + "\n"))
    assert len(str(err.value)) < 200 and "…" in str(err.value)


@pytest.mark.parametrize(
    ("value", "shown"),
    [
        ("abc", "'abc'"),
        (12, "12"),
        ([1, 2], "[1, 2]"),
        (None, "None"),
    ],
)
def test_short_repr_keeps_a_short_value_whole(value, shown):
    assert short_repr(value) == shown


def test_short_repr_cuts_long_values_and_never_expands_them():
    shared: list = ["x"] * 9
    for _ in range(12):  # 9**13 strings if it were walked
        shared = [shared] * 9
    t0 = time.perf_counter()
    for value in (shared, "y" * 10**6, 10**5000, {str(i): i for i in range(10**4)}):
        s = short_repr(value)
        assert len(s) <= 80 and "…" in s
    assert time.perf_counter() - t0 < 1.0
    assert short_repr(10**5000).startswith("1000")
