"""A property test over the whole `arte` tree: every command's numeric and list options, fed
random bad values, give one line on stderr, exit status 2 and nothing written (issue 31).

The commands run in this process through `arte.cli.main.cli`, the executable's own entry
(its one-line errors, its removal of the output folders a refused command had checked), in an
empty working folder that must stay empty. A value that slips through starts the command's
work: an alarm ends it after `LIMIT_S` and the example fails, so a missing check shows as a
failure, never as a hang."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import sys
from typing import Any

import pytest
import typer.main
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arte.cli.main import app, cli

LIMIT_S = 30
# the str options that hold comma-separated lists (names or integers)
LISTS = {
    "seeds", "selection_seeds", "confirm_seeds", "tour_seeds", "counts", "lambdas", "taus",
    "inits", "references", "routes", "memory", "confirm_memory", "envs", "env", "methods",
    "corruption", "corruptions",
}  # fmt: skip


def _leaves(cmd: Any, path: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], Any]]:
    if hasattr(cmd, "commands"):
        return [leaf for name, sub in cmd.commands.items() for leaf in _leaves(sub, (*path, name))]
    return [(path, cmd)]


def _kind(param: Any) -> str | None:
    kind = str(param.bare_type())
    if kind in ("int", "float"):
        return kind
    return "list" if kind == "str" and param.name in LISTS else None


CASES = [
    (path, cmd, p)
    for path, cmd in _leaves(typer.main.get_command(app))
    for p in cmd.params
    if p.opts[0].startswith("--") and _kind(p) is not None
]


@st.composite
def bad_values(draw: st.DrawFn, param: Any) -> str:
    """A value the option must refuse: not a number, out of its range, non-finite, or (a
    list) empty, not an integer where integers go, negative where seeds go."""
    kind = _kind(param)
    text = st.text(st.characters(codec="ascii", exclude_characters="0123456789,\x00"), min_size=1)
    text = text.filter(lambda s: s.strip() and not _is_float(s))
    if kind == "int":
        options = [text, st.sampled_from(["1.5", "1e3", "0x10", "nan"])]
        if param.min is not None:
            options.append(st.integers(max_value=int(param.min) - 1).map(str))
        if param.max is not None:
            options.append(st.integers(min_value=int(param.max) + 1).map(str))
    elif kind == "float":
        options = [text, st.sampled_from(["nan", "inf", "-inf", "1e400", "-1e400"])]
        if param.min is not None:
            lo = float(param.min)
            options.append(st.floats(max_value=lo, exclude_max=True, allow_nan=False,
                                     allow_infinity=False).map(repr))  # fmt: skip
        if param.max is not None:
            hi = float(param.max)
            options.append(st.floats(min_value=hi, exclude_min=True, allow_nan=False,
                                     allow_infinity=False).map(repr))  # fmt: skip
    else:
        options = [st.sampled_from(["", ",", " , ,"]), st.builds("{},{}".format, text, text)]
        if "seed" in param.name or param.name in ("counts", "memory", "confirm_memory"):
            numbers = st.sampled_from(["-1", "1e20", "1.5", "nan", "99999999999999999999999"])
            options.append(numbers)
    return draw(st.one_of(*options))


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


class _Alarm(BaseException):
    pass


def _run(args: list[str]) -> tuple[Any, str, str]:
    """`arte ARGS` in this process: (exit code or what it raised, stdout, stderr)."""

    def ring(*_: Any) -> None:
        raise _Alarm

    old_handler = signal.signal(signal.SIGALRM, ring)
    old_argv = sys.argv
    out, err = io.StringIO(), io.StringIO()
    code: Any = None
    sys.argv = ["arte", *args]
    signal.alarm(LIMIT_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            cli()
    except SystemExit as exc:
        code = exc.code
    except _Alarm:
        code = f"still running after {LIMIT_S} s"
    except Exception as exc:
        code = f"{type(exc).__name__}: {exc}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old_handler)
        sys.argv = old_argv
    return code, out.getvalue(), err.getvalue()


def test_the_tree_has_the_options_the_property_covers() -> None:
    names = {(" ".join(path), p.opts[0]) for path, _, p in CASES}
    for case in [("navigate", "--seed"), ("soak", "--minutes"), ("sim check", "--seconds"),
                 ("bench ocl", "--memory"), ("experiment table2", "--seeds"),
                 ("experiment adaptation", "--lr"), ("evaluate", "--methods")]:  # fmt: skip
        assert case in names, case
    assert len(CASES) > 100


@settings(
    max_examples=300,
    deadline=None,
    derandomize=True,  # the same examples on every machine and run
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_a_bad_value_is_one_line_exit_2_and_nothing_written(
    data: st.DataObject, tmp_path_factory: pytest.TempPathFactory
) -> None:
    path, cmd, param = data.draw(st.sampled_from(CASES), label="option")
    value = data.draw(bad_values(param), label="value")
    work = tmp_path_factory.mktemp("cwd")
    args = [*path]
    for q in cmd.params:  # required arguments: paths in the (empty) working folder
        if q.required and q is not param:
            if q.opts[0].startswith("--"):
                args += [q.opts[0], str(work / f"given_{q.name}")]
            else:
                args.append(str(work / "given.bag"))
    args += [param.opts[0], value]
    here = os.getcwd()
    os.chdir(work)
    try:
        code, _out, err = _run(args)
    finally:
        os.chdir(here)
    lines = [line for line in err.splitlines() if line.strip()]
    written = sorted(str(p.relative_to(work)) for p in work.rglob("*"))
    what = f"arte {' '.join(args)!r}: exit {code!r}, stderr {lines[:3]!r}, wrote {written[:4]}"
    assert code == 2, what
    assert len(lines) == 1 and lines[0].startswith("error:"), what
    assert "Traceback" not in err, what
    assert written == [], what
